"""Shared test helpers."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pytest

T = TypeVar("T")

REPO = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO / "config"


@pytest.fixture
def config_dir(tmp_path: Path) -> Path:
    """A copy of the vessel profiles beside a fresh config directory."""
    vessels = tmp_path / "vessels"
    vessels.mkdir()
    for profile in (CONFIG_DIR / "vessels").glob("*.toml"):
        (vessels / profile.name).write_text(profile.read_text(encoding="utf-8"), encoding="utf-8")
    return tmp_path


def wait_for(predicate: Callable[[], T], timeout: float = 5.0, step: float = 0.01) -> T:
    """Poll `predicate` until it returns something true (returned), else fail after `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met in {timeout:g} s")
        time.sleep(step)
