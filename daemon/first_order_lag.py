"""A first-order lag run exactly on a held input: a magnetic card's, or a fluxgate's damping, L."""

from __future__ import annotations

import math

__all__ = ["lag_step"]


def lag_step(lagged: float, held: float, dt: float, time_constant: float) -> tuple[float, float]:
    """τ·L̇ = u − L over dt with u held: (L after the step, ∫L over it), exact for the held input.

    L = u + (L₀ − u)·e^(−dt/τ), and ∫L = u·dt + (L₀ − u)·τ·(1 − e^(−dt/τ))."""
    decay = math.exp(-dt / time_constant)
    return held + (lagged - held) * decay, held * dt + (lagged - held) * time_constant * (1.0 - decay)
