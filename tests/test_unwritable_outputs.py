"""Output paths that cannot be written (sim --summary/--plot, plot --out, replay --out) are said at
once, "cannot write PATH: reason", exit 2, before the run; a write that fails after it, likewise."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from minorsky.daemon import cli, simulation
from minorsky.daemon.cli import main as cli_main

from conftest import CONFIG_DIR

GONE = "/proc/nonexistent/out"


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "m.toml"
    path.write_text(f'vessel = "{CONFIG_DIR / "vessels" / "mariner.toml"}"\n', encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "sim.mcap"
    config = path.parent / "m.toml"
    config.write_text(f'vessel = "{CONFIG_DIR / "vessels" / "mariner.toml"}"\n', encoding="utf-8")
    assert cli_main(["sim", "--config", str(config), "--duration", "5", "--no-progress", "--record", str(path)]) == 0
    return path


@pytest.mark.parametrize("option", ["--summary", "--plot"])
def test_sim_refuses_an_unwritable_output_before_running(config: Path, monkeypatch: pytest.MonkeyPatch,
                                                         capsys: pytest.CaptureFixture[str], option: str) -> None:
    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the simulation ran although its output cannot be written")

    monkeypatch.setattr(simulation, "run", no_run)
    target = f"{GONE}.{'json' if option == '--summary' else 'png'}"
    assert cli_main(["sim", "--config", str(config), "--duration", "5", "--no-progress", option, target]) == 2
    err = capsys.readouterr().err
    assert f"minorsky sim: cannot write {target}: No such file or directory" in err and "Traceback" not in err


def test_a_directory_as_summary_is_named(config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["sim", "--config", str(config), "--duration", "5", "--no-progress",
                     "--summary", str(tmp_path)]) == 2
    assert f"cannot write {tmp_path}: Is a directory" in capsys.readouterr().err


def test_a_summary_write_failing_after_the_run_is_exit_2_not_a_traceback(
        config: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    summary = tmp_path / "s.json"
    real_write_text = Path.write_text

    def full_disk(self: Path, *args: object, **kwargs: object) -> int:
        if self == summary:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write_text(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Path, "write_text", full_disk)
    assert cli_main(["sim", "--config", str(config), "--duration", "5", "--no-progress",
                     "--summary", str(summary)]) == 2
    captured = capsys.readouterr()
    assert f"cannot write {summary}: No space left on device" in captured.err
    assert "RMS heading error" in captured.out  # the result is still shown


def test_the_output_check_leaves_no_file_and_keeps_an_existing_one(tmp_path: Path) -> None:
    fresh, existing = tmp_path / "new.json", tmp_path / "old.json"
    existing.write_text("kept")
    assert cli.output_problem(fresh) is None and not fresh.exists()
    assert cli.output_problem(existing) is None and existing.read_text() == "kept"


def test_plot_refuses_an_unwritable_out(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["plot", str(recording), "--out", f"{GONE}.png"]) == 2
    err = capsys.readouterr().err
    assert f"minorsky plot: cannot write {GONE}.png: No such file or directory" in err and "Traceback" not in err


def test_plot_failing_to_save_is_exit_2(recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    import minorsky.daemon.recording_plot as recording_plot

    def full_disk(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recording_plot, "plot_recording", full_disk)
    assert cli_main(["plot", str(recording), "--out", str(tmp_path / "p.png")]) == 2
    assert "No space left on device" in capsys.readouterr().err


def test_replay_refuses_an_unwritable_out_before_replaying(recording: Path, monkeypatch: pytest.MonkeyPatch,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    import minorsky.daemon.replay as replay_mod

    def no_load(*args: object, **kwargs: object) -> None:
        raise AssertionError("loaded and replayed although --out cannot be written")

    monkeypatch.setattr(replay_mod, "load_recording", no_load)
    assert cli_main(["replay", str(recording), "--out", f"{GONE}.mcap"]) == 2
    assert f"minorsky replay: cannot write {GONE}.mcap: No such file or directory" in capsys.readouterr().err
