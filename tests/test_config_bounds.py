"""Configs that validate must also assemble: bounds on the keys whose edges broke the build, and the
numerical failures left over turned into ConfigError (file, key, reason) for check, run and reload."""

from __future__ import annotations

import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from minorsky.daemon import assemble, cli
from minorsky.daemon.config import ConfigError, load_config, load_vessel, parse_config, parse_vessel
from minorsky.daemon.stability import UnstableGainsError

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "config" / "default.toml"
VESSELS = REPO / "config" / "vessels"


def _config(**sections: dict) -> dict:
    data = tomllib.loads(DEFAULT.read_text())
    data["daemon"].pop("control_socket", None)
    for name, values in sections.items():
        data.setdefault(name, {}).update(values)
    return data


def _mariner(**hull: float) -> dict:
    data = tomllib.loads((VESSELS / "mariner.toml").read_text())
    rudder = {k: hull.pop(k) for k in list(hull) if k in ("rate_deg_s", "max_deg")}
    data["vessel"].update(hull)
    data["rudder"].update(rudder)
    return data


@pytest.mark.parametrize("gains", [{"m": math.nan, "n": 1.0, "p": 1.0}, {"m": 0.3, "n": math.inf, "p": 1.0},
                                   {"m": 0.3, "n": 1.0, "p": -math.inf}, {"m": 1e308, "n": 1e308, "p": 1e308}])
def test_non_finite_or_absurd_gains_are_refused_with_their_key(gains: dict) -> None:
    with pytest.raises(ConfigError) as caught:
        parse_config(_config(control={"gains": gains}), "boat.toml")
    assert caught.value.path == "boat.toml"
    assert caught.value.key is not None and caught.value.key.startswith("control.gains.")


def test_finite_explicit_gains_still_load() -> None:
    config = parse_config(_config(control={"gains": {"m": 0.3, "n": 7.5, "p": 100.0}}))
    assert config.control.gains is not None and config.control.gains.p == 100.0


def test_wave_yaw_above_the_learned_range_is_refused_with_tracking() -> None:
    with pytest.raises(ConfigError) as caught:
        parse_config(_config(estimator={"wave_yaw_deg": 25.0}), "boat.toml")
    assert caught.value.key == "estimator" and "wave_yaw_deg" in caught.value.reason
    parse_config(_config(estimator={"wave_yaw_deg": 20.0}))  # the top of the range is fine


def test_wave_yaw_above_20_without_tracking_still_builds() -> None:
    # Without wave_yaw_tracking there is no learned range, and the old range (≤ 30°) still works.
    config = parse_config(_config(estimator={"wave_yaw_deg": 25.0, "wave_yaw_tracking": False}))
    profile = parse_vessel(_mariner())
    assemble.estimator(config, profile)


@pytest.mark.parametrize("key", ["nomoto_K", "nomoto_T", "rate_deg_s"])
def test_vessel_values_too_small_to_design_for_are_refused(key: str) -> None:
    with pytest.raises(ConfigError) as caught:
        parse_vessel(_mariner(**{key: 1e-12}), "edge.toml")
    assert caught.value.key is not None and caught.value.key.endswith(key)


@pytest.mark.parametrize("vessel", sorted(p.stem for p in VESSELS.glob("*.toml")))
@pytest.mark.parametrize("key", ["nomoto_K", "nomoto_T", "rate_deg_s"])
def test_the_lowest_allowed_vessel_value_assembles(vessel: str, key: str) -> None:
    """At the lower bound the design is solvable: a ConfigError or a stability refusal is fine,
    a LinAlgError (the old crash at 1e-12) is not."""
    data = tomllib.loads((VESSELS / f"{vessel}.toml").read_text())
    lowest = {"nomoto_K": 1e-3, "nomoto_T": 0.1, "rate_deg_s": 0.1}[key]
    data["rudder" if key == "rate_deg_s" else "vessel"][key] = lowest
    profile = parse_vessel(data)
    config = parse_config(_config())
    for law in ("second", "first"):
        try:
            assemble.controller(config, profile, law)
        except UnstableGainsError:
            pass
    assemble.estimator(config, profile)
    assemble.course_reference(config, profile)


def test_a_design_without_solution_is_a_config_error_naming_both_files() -> None:
    config = load_config(DEFAULT)
    profile = load_vessel(VESSELS / "mariner.toml")
    # Past validation (as a profile built in code could be): the Riccati equation has no solution.
    broken = profile.model_copy(update={"vessel": profile.vessel.model_copy(update={"nomoto_K": 1e-12})})
    with pytest.raises(ConfigError) as caught:
        assemble.controller(config, broken, "second")
    err = caught.value
    assert err.path == str(DEFAULT) and err.key == "control.design"
    assert str(VESSELS / "mariner.toml") in err.reason and "LinAlgError" in err.reason
    assert isinstance(err.__cause__, np.linalg.LinAlgError)


def test_unflyable_explicit_gains_are_a_config_error_on_control_gains() -> None:
    config = parse_config(_config(control={"gains": {"m": 0.3, "n": 7.5, "p": 100.0}}), "boat.toml")
    broken = config.model_copy(update={"control": config.control.model_copy(
        update={"gains": config.control.gains.model_copy(update={"m": math.nan})})})
    with pytest.raises(ConfigError) as caught:
        assemble.controller(broken, parse_vessel(_mariner()), "second")
    assert (caught.value.path, caught.value.key) == ("boat.toml", "control.gains")


def test_an_estimator_settings_refusal_is_a_config_error_on_estimator() -> None:
    config = parse_config(_config(), "boat.toml")
    broken = config.model_copy(update={"estimator": config.estimator.model_copy(update={"wave_yaw_deg": 25.0})})
    with pytest.raises(ConfigError) as caught:
        assemble.estimator(broken, parse_vessel(_mariner()))
    assert (caught.value.path, caught.value.key) == ("boat.toml", "estimator")
    assert "wave_yaw_std_limits" in caught.value.reason


def test_unstable_gains_stay_unstable_gains_errors() -> None:
    # The stability refusal has its own exit code (1): the conversion must not swallow it.
    def unstable(*args: object, **kwargs: object) -> None:
        raise UnstableGainsError.__new__(UnstableGainsError)

    config, profile = parse_config(_config()), parse_vessel(_mariner())
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(assemble, "check_gains_or_raise", unstable)
        with pytest.raises(UnstableGainsError):
            assemble.controller(config, profile, "second")


@pytest.fixture
def config_dir(tmp_path: Path) -> Path:
    shutil.copytree(VESSELS, tmp_path / "vessels")
    (tmp_path / "minorsky.toml").write_text(DEFAULT.read_text().replace(
        'control_socket = "/tmp/minorsky.sock"', f'control_socket = "{tmp_path}/ctl.sock"'))
    return tmp_path


def _refusing_estimator_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    """An estimator settings check that no config key foresees (the wave_yaw_deg > 20 of old)."""
    def refuse(**kwargs: object) -> None:
        raise ValueError("EstimatorSettings.wave_yaw_std_limits must be (low, high) with 0 < low <= high")

    monkeypatch.setattr(assemble, "EstimatorSettings", refuse)


def test_check_builds_what_run_builds(config_dir: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    # Before: `check` built only the controller and said "valid" for a file `run` died on.
    _refusing_estimator_settings(monkeypatch)
    assert cli.main(["check", "--config", str(config_dir / "minorsky.toml")]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "minorsky check:" in err and "estimator" in err and "Traceback" not in err


def test_check_with_another_vessel_builds_the_estimator_too(config_dir: Path, monkeypatch: pytest.MonkeyPatch,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    _refusing_estimator_settings(monkeypatch)
    assert cli.main(["check", "--config", str(config_dir / "minorsky.toml"), "--vessel", "tanker"]) == 2
    assert "estimator" in capsys.readouterr().err


@pytest.mark.parametrize("command", [["run", "--duration", "1"], ["sim", "--duration", "5", "--no-progress"]])
def test_run_and_sim_exit_2_with_a_message(config_dir: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str], command: list[str]) -> None:
    _refusing_estimator_settings(monkeypatch)
    assert cli.main([*command, "--config", str(config_dir / "minorsky.toml")]) == cli.EXIT_BAD_INPUT
    assert f"minorsky {command[0]}: " in capsys.readouterr().err


def test_check_still_reports_an_unstable_design_as_failed(config_dir: Path) -> None:
    path = config_dir / "minorsky.toml"
    path.write_text(path.read_text() + "\n[control.gains]\nm = -0.3\nn = 7.5\np = 100.0\n")
    assert cli.main(["check", "--config", str(path)]) == cli.EXIT_FAILED
