"""SIGHUP reload: a config that fails while being built leaves the helm as it was, and what applies
only after a restart stays as it runs, in the assembly's config (what status, recording and
replay name). Fake-clock daemon (tests/fake_clock_rig.py)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from minorsky.daemon import runtime
from minorsky.daemon.stability import UnstableGainsError

from fake_clock_rig import Rig, write_config


def engaged(tmp_path: Path) -> Rig:
    rig = Rig(write_config(tmp_path))
    rig.step(20.0)
    rig.command(command="engage")
    rig.step(5.0)
    return rig


def test_a_config_that_fails_to_build_is_refused_and_the_helm_steers_on(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    rig = engaged(tmp_path)
    before = rig.daemon.assembly

    def failing_build(path: Path, learned: object = None, running: object = None) -> runtime.Assembly:
        raise ValueError("wave_yaw_std_limits must be (low, high)")  # what a bad section once raised

    monkeypatch.setattr(runtime, "build", failing_build)
    with caplog.at_level(logging.ERROR, logger="minorsky.daemon.runtime"):
        rig.daemon.reload()
    assert rig.daemon.assembly is before
    assert "reload refused" in caplog.text and "wave_yaw_std_limits" in caplog.text
    rig.step(5.0)
    assert rig.daemon.mode is runtime.Mode.AUTO and rig.gear.value is not None


def test_restart_only_keys_keep_their_running_values_after_a_reload(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    rig = engaged(tmp_path)
    path = rig.daemon.config_path
    text = path.read_text()
    text = text.replace("[estimator]\n", "[estimator]\nheading_noise_deg = 2.0\n")
    text += "[daemon]\nrecord_budget_mb = 5.0\nmidships_after_s = 7.0\n[alarms]\nfrozen_time_s = 30.0\noff_heading_limit_deg = 9.0\n"
    path.write_text(text)
    with caplog.at_level(logging.WARNING, logger="minorsky.daemon.runtime"):
        rig.daemon.reload()
    running = rig.daemon.assembly.config
    assert running.estimator.heading_noise_deg == 0.2           # the running estimator's tuning
    assert running.daemon.record_budget_mb == 1024.0            # the recorder built at start
    assert running.alarms.frozen_time_s == 10.0                 # source health built at start
    assert running.daemon.midships_after_s == 7.0               # these apply at once
    assert running.alarms.off_heading_limit_deg == 9.0
    for key in ("daemon.record_budget_mb", "alarms.frozen_time_s", "estimator"):
        assert key in caplog.text
    assert rig.daemon.mode is runtime.Mode.AUTO


def test_a_reload_designs_for_the_estimator_that_keeps_running(tmp_path: Path) -> None:
    """The estimator applies only after a restart, so the reloaded gains and sea-state schedule are
    designed for the running one: a file that turns σ_w learning on (the running estimator keeps
    a fixed σ_w, at the floor in any sea) must not bring in the calm-water level, and a new wave
    frequency in the file must not move the gains."""
    path = write_config(tmp_path, vessel="frigate")
    text = path.read_text()
    path.write_text(text.replace("[estimator]\n", "[estimator]\nwave_yaw_tracking = false\n"))
    rig = Rig(path)
    rig.step(20.0)
    rig.command(command="engage")
    rig.step(5.0)
    before = rig.daemon.assembly.loop.controller
    assert before.schedule.calm_below is None                        # no σ_w learning: no calm level
    path.write_text(text.replace("wave_frequency_rad_s = 0.95", "wave_frequency_rad_s = 0.6"))
    rig.daemon.reload()
    after = rig.daemon.assembly.loop.controller
    assert rig.daemon.assembly.config.estimator.wave_yaw_tracking is False
    assert after.schedule.calm_below is None and after.schedule.factors[0] == 1.0
    assert after.gains == before.gains and after.rate_filter == before.rate_filter
    rig.step(5.0)
    assert rig.daemon.mode is runtime.Mode.AUTO


def test_a_reload_refuses_a_file_the_next_start_could_not_build(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """Judged only with the running estimator, a file whose own [estimator] gives unstable gains
    was accepted, and the next restart refused to start: no autopilot. The fast boat with a 3 s
    heading lag is stable for the running wave frequency (0.15 rad/s), not for the file's 0.95."""
    path = write_config(tmp_path, vessel="fast_boat")
    on_file = path.read_text() + "[lags]\nheading_s = 3.0\n"
    path.write_text(on_file.replace("wave_frequency_rad_s = 0.95", "wave_frequency_rad_s = 0.15"))
    rig = Rig(path)
    rig.step(2.0)
    before = rig.daemon.assembly
    path.write_text(on_file)
    with pytest.raises(UnstableGainsError):
        runtime.build(path)                                          # what the next start would meet
    with caplog.at_level(logging.ERROR, logger="minorsky.daemon.runtime"):
        rig.daemon.reload()
    assert rig.daemon.assembly is before
    assert "reload refused" in caplog.text and "unstable" in caplog.text
