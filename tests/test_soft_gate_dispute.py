"""Which gate the daemon's estimator flies: the soft zone with one compass, one gate with two.

With a lone compass nobody could refute a jump, and the soft zone (readings past p = 0.001 used with
a bounded pull) is what keeps a quick hull's seaway from being thrown away. With two healthy
compasses the daemon disputes a jump of the steering one by hearing the other, and fails it over:
that was built on one gate, and three softer rules each let a jump or a faulty witness take the
helm, or failed a healthy compass over in a heavy sea (docs/steering-benchmark.md, seventh
session). So there the estimator keeps one gate, the soft one, as before. Fake-clock daemon
(tests/fake_clock_rig.py)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fake_clock_rig import Rig, engaged_fast_boat, write_config


def test_a_lone_compass_gets_the_soft_zone_and_two_keep_one_gate(tmp_path: Path) -> None:
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    lone = Rig(write_config(tmp_path / "one"))
    lone.step(5.0)
    assert lone.daemon.assembly.loop.estimator.one_gate is False
    two = engaged_fast_boat(tmp_path / "two", sea_state=2)
    assert two.daemon.assembly.loop.estimator.one_gate is True


def test_a_steering_compass_jump_in_a_seaway_is_failed_over(tmp_path: Path) -> None:
    # The fast boat in SS4, where the noise adaptation has raised the compass's R so far that a
    # 15° jump lies inside the 10σ hard gate: with the soft zone it would only be down-weighted,
    # never disputed, and followed (15° off course).
    rig = engaged_fast_boat(tmp_path, sea_state=4)
    supervisor, estimator = rig.daemon.supervisor, rig.daemon.assembly.loop.estimator
    set_heading = math.degrees(rig.daemon.assembly.loop.set_heading_value)
    rig.filters.append(lambda source, value: (value + math.radians(15.0)) % (2 * math.pi)
                       if source == "gyrocompass" else value)
    worst = 0.0
    for k in range(1200):  # 60 s
        rig.step(0.05)
        if k > 600:
            worst = max(worst, abs(rig.true_heading_deg() - set_heading))
    assert supervisor.selected == "magnetic"
    assert rig.status("gyrocompass").reason == "gated out repeatedly"
    assert "heading_source_failure" in supervisor.active()
    assert worst < 10.0  # not the jump's 15° (the wave yaw is 3.8° RMS)
    assert estimator.one_gate is False  # one healthy compass left: the soft zone again


@pytest.mark.parametrize("seed", [1, 5])
def test_no_healthy_compass_is_failed_over_in_a_heavy_sea(tmp_path: Path, seed: int) -> None:
    # Seed 5 failed the gyrocompass over at 235 s with the soft zone on the rate gyro alone.
    rig = engaged_fast_boat(tmp_path, sea_state=6, seed=seed)
    switches = len(rig.daemon.supervisor.switches)
    rig.step(300.0)
    assert list(rig.daemon.supervisor.switches)[switches:] == []
    assert rig.daemon.supervisor.selected == "gyrocompass"
