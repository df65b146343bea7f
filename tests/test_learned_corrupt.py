"""A corrupt or implausible learned.json is left out with a warning naming the file: the daemon
always starts (before, a 400-digit integer raised OverflowError at every start)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from minorsky.daemon.persistence import STATE_FILE, load_learned, save_learned


def _learned(tmp_path: Path, text: str, caplog: pytest.LogCaptureFixture) -> dict[str, float]:
    (tmp_path / STATE_FILE).write_text(text, encoding="utf-8")
    with caplog.at_level(logging.WARNING, logger="minorsky.daemon.persistence"):
        return load_learned(tmp_path)


@pytest.mark.parametrize("value", [
    "1" + "0" * 400,     # an int no float holds: float() raised OverflowError
    "-1" + "0" * 400,
    "true",              # a bool is an int in Python: it was read as 1.0 rad/s
    "false",
    '"0.001"',
    "null",
    "[0.001]",
    "1e999",             # JSON's overflow to inf
    "NaN",
    "0.5",               # finite, but 29°/s of bias: the estimator would see a turn that is not there
    "-0.2",
])
def test_a_bad_gyro_bias_is_left_out_with_a_warning(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                                    value: str) -> None:
    text = '{"version": 1, "values": {"gyro_bias": %s, "other": 0.25}}' % value
    assert _learned(tmp_path, text, caplog) == {"other": 0.25}  # the rest of the file still counts
    assert str(tmp_path / STATE_FILE) in caplog.text and "gyro_bias" in caplog.text


@pytest.mark.parametrize("text", [
    "[" * 100_000 + "]" * 100_000,    # RecursionError in json.loads
    '{"version": 1, "values": {"gyro_bias": ' + "1" * 5000 + "}}",  # beyond int's 4300-digit limit: ValueError
    "\xff\xfe not utf-8",
    '{"version": 1, "values": ',
])
def test_an_unreadable_file_is_ignored_with_a_warning_naming_it(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                                                text: str) -> None:
    path = tmp_path / STATE_FILE
    path.write_bytes(text.encode("latin-1"))
    with caplog.at_level(logging.WARNING, logger="minorsky.daemon.persistence"):
        assert load_learned(tmp_path) == {}
    assert str(path) in caplog.text


def test_plausible_values_still_load(tmp_path: Path) -> None:
    save_learned(tmp_path, {"gyro_bias": -0.0035})
    assert load_learned(tmp_path) == {"gyro_bias": -0.0035}
    (tmp_path / STATE_FILE).write_text('{"version": 1, "values": {"gyro_bias": 0}}', encoding="utf-8")
    assert load_learned(tmp_path) == {"gyro_bias": 0.0}  # an integer 0 is a number


def test_the_daemon_starts_with_a_corrupt_learned_file(tmp_path: Path) -> None:
    from minorsky.daemon.cli import main

    from conftest import CONFIG_DIR

    state = tmp_path / "state"
    state.mkdir()
    (state / STATE_FILE).write_text('{"version": 1, "values": {"gyro_bias": 1' + "0" * 400 + "}}")
    config = tmp_path / "m.toml"
    config.write_text(f'vessel = "{CONFIG_DIR / "vessels" / "mariner.toml"}"\n'
                      f'[daemon]\nstate_dir = "{state}"\n', encoding="utf-8")
    assert main(["run", "--config", str(config), "--duration", "1"]) == 0
