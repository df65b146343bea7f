"""A rate gyro dropped for a frozen value or for disagreeing with the compass: the estimate is taken
back to before it went wrong and given the compass and rudder readings since (daemon/runtime.py
`_take_back_a_faulty_gyro`, daemon/estimator_history.py `rewind(..., without=Measures.RATE)`, whose
replay tests/test_estimator_history.py checks)."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import pytest

from fake_clock_rig import engaged_fast_boat, engaged_quiet

@pytest.mark.parametrize(("rewind", "drift_check", "limit"), [
    (False, False, None), (True, False, 8.0), (False, True, 5.0), (True, True, 5.0)])
def test_a_gyro_stuck_at_a_small_rate_costs_less_of_the_course(tmp_path: Path, rewind: bool, drift_check: bool,
                                                              limit: float | None) -> None:
    """Mariner, SS4, gyro stuck at −1°/s: the law winds on rudder against a turn that is not there
    until the gyro is found frozen (10 s); taken back, the estimate knows the rudder's turn at once.
    On a steady course the stuck gyro is also a step in its bias, which the drift check finds sooner."""
    rig = engaged_quiet(tmp_path, "mariner", 4, extra=f"[daemon]\ngyro_fault_rewind = {str(rewind).lower()}\n",
                        estimator=f"bias_drift_deg = {0.5 if drift_check else 0.0}\n")
    start = rig.true_heading_deg()
    rig.filters.append(lambda source, value: math.radians(-1.0) if source == "rate_gyro" else value)
    worst = 0.0
    for _ in range(120):
        rig.step(1.0)
        worst = max(worst, abs(rig.true_heading_deg() - start))
    assert not rig.status("rate_gyro").healthy
    if limit is None:
        assert worst > 11.0      # measured 13.0°
    else:
        assert worst < limit     # measured 6.0° (the rewind alone), 3.4° (with the drift check)


def test_a_gyro_that_disagrees_with_the_compass_is_taken_back_before_its_verdict(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """The 12 m boat, gyro stuck at −10°/s: the turn check drops it in seconds, before the frozen check."""
    rig = engaged_fast_boat(tmp_path, 4)
    rig.filters.append(lambda source, value: math.radians(-10.0) if source == "rate_gyro" else value)
    with caplog.at_level(logging.WARNING, logger="minorsky.daemon.estimator_history"):
        for _ in range(8):
            rig.step(1.0)
    status = rig.status("rate_gyro")
    assert not status.healthy and status.reason == "disagrees with the compass"
    taken_back = [r.getMessage() for r in caplog.records if "faulty rate gyro" in r.getMessage()]
    assert len(taken_back) == 1
    seconds = float(taken_back[0].split("taken back ")[1].split(" s")[0])
    assert seconds > 7.0  # to before the mismatch began (persistence + window), not to the verdict


def test_a_gyro_dropped_for_a_large_bias_step_is_readmitted_with_its_bias_in_doubt(tmp_path: Path) -> None:
    """Frigate, SS2, the gyro's bias steps by 2°/s: the turn check drops it (a disagreement), and when
    it looks right again it is readmitted — with the bias it had, it pulled ψ̂ off again until the
    rudder was hard over (found by review: 29° off course). Readmitted, its bias's covariance starts over."""
    rig = engaged_quiet(tmp_path, "frigate", 2)
    start = rig.true_heading_deg()
    step = math.radians(2.0)
    rig.filters.append(lambda source, value: value + step if source == "rate_gyro" else value)
    worst = 0.0
    for _ in range(200):
        rig.step(1.0)
        worst = max(worst, abs(rig.true_heading_deg() - start))
    assert worst < 6.0  # measured 3.4° (28.5° without the doubt)
