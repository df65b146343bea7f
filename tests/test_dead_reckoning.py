"""With no valid heading the helm steers on the rate gyro's dead reckoning for a while, then takes
the rudder to its trim, then midships (daemon/steering_modes.py). Held mid-turn, the rudder turned the
ship on: a lone compass lost during a course change left the Mariner 7° short of its course and
still swinging, the 12 m boat circling. Fake-clock daemon on the simulated vessel."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import pytest

from minorsky.daemon.steering_modes import DEAD_RECKONING, HOLDING, MIDSHIPS, TRIM
from minorsky.estimation.angles import wrap_pi

from fake_clock_rig import Rig, engaged_quiet, write_config


def _off(rig: Rig, target_deg: float) -> float:
    """|true low-frequency heading − target|, degrees."""
    return abs(math.degrees(wrap_pi(math.radians(rig.true_heading_deg() - target_deg))))


def _silenced(rig: Rig, source: str) -> None:
    rig.filters.append(lambda name, value: None if name == source else value)


def _turned_then_lost(tmp_path: Path, dead_reckoning_s: float) -> tuple[Rig, float]:
    """The Mariner ordered 30° to starboard; 10 s into the turn (rudder 3.5° on) its only compass goes quiet."""
    rig = engaged_quiet(tmp_path, "mariner", 2, extra=f"[daemon]\ndead_reckoning_s = {dead_reckoning_s}\n")
    target = rig.true_heading_deg() + 30.0
    assert "error" not in rig.command(command="adjust", degrees=30.0)
    rig.step(10.0)
    assert math.degrees(rig.vessel.truth().rudder) > 3.0
    _silenced(rig, "gyrocompass")
    rig.step(2.0)
    assert rig.daemon.no_heading_since is not None
    return rig, target


def test_a_compass_lost_mid_turn_is_steered_through_on_the_rate_gyro(tmp_path: Path) -> None:
    rig, target = _turned_then_lost(tmp_path, 120.0)
    worst = 0.0
    for _ in range(100):
        rig.step(1.0)
        assert rig.daemon.no_heading_action == DEAD_RECKONING
        reference = rig.daemon.last_result.reference
        worst = max(worst, _off(rig, math.degrees(reference.heading)))
    assert worst < 1.5       # the ship follows the course change's reference on the gyro alone
    assert _off(rig, target) < 1.5
    assert rig.status("rate_gyro").healthy and not rig.status("gyrocompass").healthy
    assert {"no_heading", "heading_source_failure"} <= set(rig.daemon.supervisor.active())
    assert rig.command(command="status")["no_heading_action"] == DEAD_RECKONING
    rig.step(20.0)  # its time is up (120 s): the rudder goes to the trim it went straight with
    assert rig.daemon.no_heading_action == TRIM
    trim = rig.daemon.no_heading_trim
    assert trim == pytest.approx(-rig.daemon.assembly.loop.estimator.estimate().disturbance_rudder, abs=math.radians(1.0))
    rig.step(10.0)
    assert rig.vessel.truth().rudder == pytest.approx(trim, abs=math.radians(0.1))
    assert _off(rig, target) < 1.5
    rig.step(60.0)  # and kept (not taken midships: the trim is this ship's midships)
    assert rig.daemon.no_heading_action == TRIM
    assert rig.vessel.truth().rudder == pytest.approx(trim, abs=math.radians(0.1))


def test_without_dead_reckoning_the_held_rudder_leaves_the_ship_off_course(tmp_path: Path) -> None:
    # The behaviour before (dead_reckoning_s = 0, and what older recordings replay with).
    rig, target = _turned_then_lost(tmp_path, 0.0)
    assert rig.daemon.no_heading_action == HOLDING
    rig.step(100.0)
    assert rig.daemon.no_heading_action == MIDSHIPS
    assert _off(rig, target) > 5.0


def test_a_compass_frozen_mid_turn_does_not_leave_a_quick_boat_circling(tmp_path: Path) -> None:
    # The lone compass of the 12 m boat freezes 3 s into a 30° course change. The gyro finds it
    # frozen after 10 s; the estimate it pulled meanwhile is a few degrees behind. Holding the
    # rudder (then midships: the boat carries 1° of weather helm) it swung on at 1–2°/s, 67° past
    # the set heading 70 s on; dead-reckoned, it settles within a few degrees.
    rig = engaged_quiet(tmp_path, "fast_boat", 2)
    target = rig.true_heading_deg() + 30.0
    assert "error" not in rig.command(command="adjust", degrees=30.0)
    rig.step(3.0)
    frozen: dict[str, float] = {}
    rig.filters.append(lambda name, value: frozen.setdefault("v", value) if name == "gyrocompass" else value)
    for _ in range(30):
        rig.step(1.0)
        if rig.daemon.no_heading_since is not None:
            break
    assert rig.daemon.no_heading_action == DEAD_RECKONING
    lost_at = rig.daemon.no_heading_since
    past = 0.0
    for _ in range(100):
        rig.step(1.0)
        # Dead-reckoned at least 40 s (its σ reaches twice the off-heading limit at ~60 s), then the trim.
        assert rig.daemon.no_heading_action in ((DEAD_RECKONING,) if rig.time - lost_at < 40.0 else (DEAD_RECKONING, TRIM))
        past = max(past, math.degrees(wrap_pi(math.radians(rig.true_heading_deg() - target))))
    # Found frozen, the estimate is taken back to before the frozen run (daemon/estimator_history.py):
    # without that, 11° past and 10° off at the end, the frozen readings' pull steered in.
    assert past < 6.0 and _off(rig, target) < 6.0


def test_a_rate_gyro_lost_too_ends_dead_reckoning_for_the_outage(tmp_path: Path) -> None:
    rig, _ = _turned_then_lost(tmp_path, 120.0)
    assert rig.daemon.no_heading_action == DEAD_RECKONING
    gyro_quiet = {"on": True}
    rig.filters.append(lambda name, value: None if name == "rate_gyro" and gyro_quiet["on"] else value)
    rig.step(2.0)
    assert rig.daemon.no_heading_action == TRIM
    gyro_quiet["on"] = False   # it comes back, and is healthy again ...
    rig.step(10.0)
    assert rig.status("rate_gyro").healthy
    assert rig.daemon.no_heading_action == TRIM  # ... but is not steered by until a heading is seen
    rig.step(40.0)
    assert rig.daemon.no_heading_action == TRIM  # kept past midships_after_s (30 s)


@pytest.mark.parametrize("stuck_at", [None, 0.0, math.radians(0.3)])
def test_a_rate_gyro_that_sticks_during_dead_reckoning_is_not_steered_by(tmp_path: Path, stuck_at: float | None) -> None:
    # With no compass the gyro's cross-checks are gone; a gyro bit-identical for 2 s is not trusted.
    # (Steered by, the stuck gyro put the Mariner's rudder hard over for 100 s: a 179° swing.)
    rig, target = _turned_then_lost(tmp_path, 120.0)
    rig.step(3.0)
    assert rig.daemon.no_heading_action == DEAD_RECKONING
    stuck: dict[str, float] = {}
    rig.filters.append(lambda name, value: stuck.setdefault("v", value if stuck_at is None else stuck_at)
                       if name == "rate_gyro" else value)
    rig.step(3.0)
    assert rig.daemon.no_heading_action == TRIM
    worst = 0.0
    for _ in range(60):
        rig.step(1.0)
        worst = max(worst, abs(math.degrees(rig.vessel.truth().rudder)))
    assert worst < 10.0  # the trim, not the limit (35°)


def test_the_estimate_is_taken_back_only_for_a_frozen_compass_and_with_dead_reckoning(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    def lost(directory: Path, dead_reckoning_s: float, fault: str) -> int:
        directory.mkdir()
        rig = engaged_quiet(directory, "mariner", 2, extra=f"[daemon]\ndead_reckoning_s = {dead_reckoning_s}\n")
        rig.command(command="adjust", degrees=30.0)
        rig.step(10.0)
        frozen: dict[str, float] = {}
        if fault == "frozen":
            rig.filters.append(lambda name, value: frozen.setdefault("v", value) if name == "gyrocompass" else value)
        else:
            _silenced(rig, "gyrocompass")
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="minorsky.daemon.estimator_history"):
            rig.step(40.0)
        assert rig.daemon.no_heading_since is not None
        return sum("taken back" in record.message for record in caplog.records)

    assert lost(tmp_path / "a", 120.0, "frozen") == 1
    assert lost(tmp_path / "b", 0.0, "frozen") == 0
    assert lost(tmp_path / "c", 120.0, "silent") == 0


def test_leaving_auto_ends_what_is_done_for_the_want_of_a_heading(tmp_path: Path) -> None:
    rig, _ = _turned_then_lost(tmp_path, 120.0)
    assert rig.daemon.orders_the_law()
    assert "error" not in rig.command(command="standby")
    rig.step(1.0)
    status = rig.command(command="status")
    assert status["no_heading"] is False and status["no_heading_action"] is None


def test_a_heading_back_during_dead_reckoning_resumes_steering(tmp_path: Path) -> None:
    rig = engaged_quiet(tmp_path, "mariner", 2)
    quiet = {"on": True}
    rig.filters.append(lambda name, value: None if name == "gyrocompass" and quiet["on"] else value)
    rig.step(5.0)
    assert rig.daemon.no_heading_action == DEAD_RECKONING
    quiet["on"] = False
    rig.step(10.0)  # healthy again after its recovery time (5 s)
    assert rig.daemon.no_heading_since is None and rig.daemon.no_heading_action is None
    status = rig.command(command="status")
    assert status["no_heading"] is False and status["no_heading_action"] is None


def test_the_trim_balances_the_weather_helm(tmp_path: Path) -> None:
    # A steady 4° of weather helm: the trim must be the rudder that balances it (−δ̂_d, a sign that
    # is easy to get wrong), so the ship, its compass and gyro both lost, goes on nearly straight.
    path = write_config(tmp_path, sea_state=2, extra="[daemon]\ndead_reckoning_s = 120.0\n")
    path.write_text(path.read_text().replace("seed = 1\n", "seed = 1\nwind_rudder_deg = 4.0\nwind_step_time_s = 0.0\n"
                                                             "course_change_deg = 0.0\n"), encoding="utf-8")
    rig = Rig(path)
    rig.step(20.0)
    assert rig.command(command="engage")["mode"] == "auto"
    rig.step(120.0)
    weather_helm = rig.vessel.truth().disturbance_rudder
    assert math.degrees(weather_helm) == pytest.approx(4.0, abs=1.5)
    start = rig.true_heading_deg()
    rig.filters.append(lambda name, value: None if name in ("gyrocompass", "rate_gyro") else value)
    rig.step(3.0)
    assert rig.daemon.no_heading_action == TRIM  # no gyro: no dead reckoning, the trim at once
    assert rig.daemon.no_heading_trim == pytest.approx(-weather_helm, abs=math.radians(1.0))
    rig.step(120.0)
    assert rig.vessel.truth().rudder == pytest.approx(rig.daemon.no_heading_trim, abs=math.radians(0.1))
    assert _off(rig, start) < 8.0  # held (or midships) with 4° of weather helm it would turn away
