"""The hand-optimised fast path against filterpy, and the exact discretisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.integrate import quad_vec
from scipy.linalg import expm, solve_continuous_lyapunov

from minorsky.estimation import EstimatorSettings, HeadingEstimator, NomotoModel
from minorsky.estimation.angles import wrap_2pi, wrap_pi
from minorsky.estimation.discretisation import WAVE, measurement_row, stationary_wave_covariance
from minorsky.estimation.readings import Measures, Reading
from minorsky.estimation.reference import ReferenceHeadingEstimator


def random_readings(seed: int, count: int) -> list[Reading]:
    """An irregular multi-rate sequence crossing north, with a few spikes that the gate rejects and
    offsets of 1–2.5° that fall between the soft gate and the gate (down-weighted)."""
    rng = np.random.default_rng(seed)
    readings, time, heading = [], 0.0, math.radians(354.0)
    readings.append(Reading("gyrocompass", Measures.HEADING, heading, time))
    for k in range(count):
        time += float(rng.choice([0.0, 0.01, 0.025, 0.05, 0.05, 0.1, 0.0137]))
        heading = wrap_2pi(heading + math.radians(0.05))
        kind = k % 4
        if kind == 0:
            value = heading + math.radians(float(rng.normal(0.0, 0.3)))
            odd = rng.uniform()
            if odd < 0.05:
                value += math.radians(25.0)  # spike
            elif odd < 0.15:
                value += math.radians(float(rng.uniform(1.0, 2.5)))  # between the gates
            std = None if rng.uniform() < 0.7 else math.radians(0.5)
            latency = float(rng.choice([0.0, 0.05, 0.075]))  # older than the state: retrodicted
            readings.append(Reading("gyrocompass", Measures.HEADING, wrap_2pi(value), time - latency, std))
        elif kind == 3:
            readings.append(Reading("rudder", Measures.RUDDER_ANGLE, math.radians(float(rng.uniform(-20, 20))), time))
        else:
            rate = math.radians(1.0) + math.radians(float(rng.normal(0.0, 0.05)))
            readings.append(Reading("rate_gyro", Measures.RATE, rate, time))
    return readings


@pytest.mark.parametrize("wave_filter, n1, adapt", [(True, 1.0, False), (False, 1.0, False), (True, -1.0, True)])
def test_fast_path_equals_filterpy_on_a_reading_sequence(wave_filter: bool, n1: float, adapt: bool) -> None:
    model = NomotoModel(K=0.2, T=30.0, n1=n1)
    settings = EstimatorSettings(wave_filter=wave_filter, wave_adaptation=adapt, wave_adaptation_time=8.0)
    fast, reference = HeadingEstimator(model, settings), ReferenceHeadingEstimator(model, settings)
    for reading in random_readings(seed=21, count=800):
        got, want = fast.update(reading), reference.update(reading)
        assert got.accepted == want.accepted
        if want.innovation is not None:
            assert got.innovation == pytest.approx(want.innovation, abs=1e-9)
        scale = float(np.max(np.abs(reference.covariance)))
        np.testing.assert_allclose(fast.state, reference.state, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(fast.covariance, reference.covariance, rtol=0.0, atol=1e-9 * scale)
    assert fast.rejected == reference.rejected and fast.rejected.get("gyrocompass", 0) > 0
    assert fast.downweighted == reference.downweighted and fast.downweighted.get("gyrocompass", 0) > 0
    assert fast.time == reference.time
    if adapt:  # the wave model was retuned on the way, in both alike
        assert fast.wave_model == pytest.approx(reference.wave_model, rel=1e-9)
        assert fast.wave_model != (settings.wave_frequency, settings.wave_yaw_std)


@pytest.mark.parametrize("measures, value", [(Measures.HEADING, math.radians(0.3)), (Measures.RATE, 0.003)])
def test_one_predict_and_update_equal_a_plain_filterpy_kalman_filter(measures: Measures, value: float) -> None:
    """Independent of the reference subclass: a KalmanFilter built from F, G, Q, H, R."""
    model = NomotoModel(K=0.185, T=107.3)
    settings = EstimatorSettings()
    est = HeadingEstimator(model, settings)
    est.update(Reading("gyrocompass", Measures.HEADING, math.radians(359.0), 0.0))
    est.update(Reading("rudder", Measures.RUDDER_ANGLE, math.radians(5.0), 0.0))
    est.update(Reading("rate_gyro", Measures.RATE, 0.002, 0.05))

    kf = KalmanFilter(dim_x=6, dim_z=1, dim_u=1)
    step = est.discrete_step(0.05)
    kf.x, kf.P = est.state.reshape(-1, 1), est.covariance
    kf.F, kf.Q, kf.B = step.F, step.Q, step.G.reshape(-1, 1)
    kf.H, kf.R = measurement_row(measures, settings), np.array([[settings.heading_std**2 if measures is
                                                                  Measures.HEADING else settings.rate_std**2]])
    kf.predict(u=np.array([[math.radians(5.0)]]))
    hx = float((kf.H @ kf.x)[0, 0])
    y = wrap_pi(value - hx) if measures is Measures.HEADING else value - hx
    kf.update(np.array([[hx + y]]))  # pre-wrapped z: filterpy has no residual hook

    result = est.update(Reading("sensor", measures, value, 0.10))
    assert result.accepted
    assert result.innovation == pytest.approx(float(kf.y[0, 0]), abs=1e-12)
    want = kf.x[:, 0].copy()
    want[0] = wrap_2pi(want[0])  # the estimator keeps ψ in [0, 2π); P does not change
    np.testing.assert_allclose(est.state, want, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(est.covariance, kf.P, rtol=0.0, atol=1e-9 * float(np.max(np.abs(kf.P))))


@pytest.mark.parametrize("measures", [Measures.HEADING, Measures.RATE])
def test_a_late_reading_is_compared_with_the_retrodicted_state(measures: Measures) -> None:
    """h = H·expm(−A·age); with δ held, H·x(t − age) = h·x(t) − (h·G)·δ, checked by predicting."""
    est = HeadingEstimator(NomotoModel(K=0.3, T=12.0, n1=-1.0), EstimatorSettings())
    age = 0.075
    h, h_input, _ = est._discrete.delayed_row(measures, age)
    np.testing.assert_allclose(h, measurement_row(measures, est.settings)[0] @ expm(-est._discrete.a * age),
                               rtol=1e-12, atol=1e-15)
    earlier = np.random.default_rng(3).normal(size=6)
    delta = 0.2
    step = est.discrete_step(age)
    now = step.F @ earlier + step.G * delta
    want = float(measurement_row(measures, est.settings)[0] @ earlier)
    assert float(h @ now) - h_input * delta == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize("n1", [1.0, -1.0])
def test_discretisation_is_exact(n1: float) -> None:
    est = HeadingEstimator(NomotoModel(K=0.3, T=12.0, n1=n1), EstimatorSettings())
    a, b, gain = est._discrete.a, est._discrete.b, est._discrete.gain
    dt = 0.37
    step = est.discrete_step(dt)
    np.testing.assert_allclose(step.F, expm(a * dt), rtol=1e-12, atol=1e-14)
    g, _ = quad_vec(lambda s: expm(a * s) @ b[:, 0], 0.0, dt, epsabs=1e-14)
    np.testing.assert_allclose(step.G, g, rtol=1e-9, atol=1e-14)
    q, _ = quad_vec(lambda s: expm(a * s) @ gain @ gain.T @ expm(a * s).T, 0.0, dt, epsabs=1e-18)
    np.testing.assert_allclose(step.Q, q, rtol=1e-7, atol=1e-16)
    assert np.array_equal(step.Q, step.Q.T)


def test_discretisation_is_cached_per_dt() -> None:
    est = HeadingEstimator(NomotoModel(K=0.3, T=12.0), EstimatorSettings())
    first = est.discrete_step(0.05)
    assert est.discrete_step(0.05) is first
    assert est.discrete_step(0.05 + 1e-13) is first  # timestamp jitter still hits
    assert est.discrete_step(0.1) is not first


def test_wave_yaw_std_is_the_stationary_std_of_the_wave_model() -> None:
    settings = EstimatorSettings(wave_yaw_std=math.radians(2.5), wave_frequency=0.6, wave_damping=0.15)
    est = HeadingEstimator(NomotoModel(K=0.3, T=12.0), settings)
    a, gain = est._discrete.a[WAVE:, WAVE:], est._discrete.gain[WAVE:, :]
    stationary = solve_continuous_lyapunov(a, -gain @ gain.T)
    np.testing.assert_allclose(np.diag(stationary), stationary_wave_covariance(settings), rtol=1e-9)
    assert stationary[0, 1] == pytest.approx(0.0, abs=1e-15)
