"""A steering compass that jumps on a quick hull in a seaway is still disputed and failed over.

There the noise adaptation has raised the compass's R so far that a 15° jump stays inside the
estimator's hard gate (10σ): its readings are only down-weighted, and before the dispute counted
down-weighted readings the daemon never heard the other compass and followed the jump (15° off
course, only the heading monitor raised). Fake-clock daemon (tests/fake_clock_rig.py)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fake_clock_rig import engaged_fast_boat


def test_a_jump_inside_the_hard_gate_is_disputed_and_failed_over(tmp_path: Path) -> None:
    rig = engaged_fast_boat(tmp_path, sea_state=4)
    supervisor, estimator = rig.daemon.supervisor, rig.daemon.assembly.loop.estimator
    set_heading = math.degrees(rig.daemon.assembly.loop.set_heading_value)
    rejected_before = estimator.rejected.get("gyrocompass", 0)
    rig.filters.append(lambda source, value: (value + math.radians(15.0)) % (2 * math.pi)
                       if source == "gyrocompass" else value)
    disputed_ticks, worst = 0, 0.0
    for k in range(1200):  # 60 s
        rig.step(0.05)
        disputed_ticks += supervisor.disputed(supervisor.selected)
        if k > 600:
            worst = max(worst, abs(rig.true_heading_deg() - set_heading))
    assert disputed_ticks > 0
    assert supervisor.selected == "magnetic"
    assert rig.status("gyrocompass").reason == "gated out repeatedly"
    assert "heading_source_failure" in supervisor.active()
    # While disputed its doubtful readings were rejected, not down-weighted (they did not drag the estimate).
    assert estimator.rejected.get("gyrocompass", 0) - rejected_before >= supervisor.health["gyrocompass"].max_consecutive_rejects
    assert worst < 3.0  # the wave yaw is 3.8° RMS; the jump was 15°
    assert not estimator.strict_sources  # one healthy compass left: nobody to refute it


@pytest.mark.parametrize("seed", [1, 5])
def test_no_healthy_compass_is_failed_over_in_a_heavy_sea(tmp_path: Path, seed: int) -> None:
    # Seed 5 failed the gyrocompass over at 235 s while every down-weighted or strict reject of it
    # counted: the estimate was off, and both compasses said so (now "rejected alike").
    rig = engaged_fast_boat(tmp_path, sea_state=6, seed=seed)
    switches = len(rig.daemon.supervisor.switches)
    rig.step(300.0)
    assert list(rig.daemon.supervisor.switches)[switches:] == []
    assert rig.daemon.supervisor.selected == "gyrocompass"


def test_a_faulty_witness_does_not_take_the_helm(tmp_path: Path) -> None:
    # A magnetic compass 10° off, heard whenever the gyrocompass is disputed: it used to drag the
    # estimate (down-weighted, not rejected) until the healthy gyrocompass was gated out.
    rig = engaged_fast_boat(tmp_path, sea_state=6)
    supervisor = rig.daemon.supervisor
    events, switches = len(supervisor.events), len(supervisor.switches)
    rig.filters.append(lambda source, value: (value + math.radians(10.0)) % (2 * math.pi)
                       if source == "magnetic" else value)
    rig.step(120.0)
    assert list(supervisor.switches)[switches:] == [] and supervisor.selected == "gyrocompass"
    assert any(e.alarm.value == "heading_monitor" and e.raised for e in list(supervisor.events)[events:])
