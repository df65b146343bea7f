"""The fake-clock daemon of tests/fake_clock_rig.py, stepped in ticks, with commands queued as
from the socket, Zenoh or MAVLink (served between ticks), for the helm and command tests."""

from __future__ import annotations

import math
from typing import Any

from minorsky.daemon.commands import PendingCommand

import fake_clock_rig
from fake_clock_rig import RecordingGear, write_config

__all__ = ["DT", "RecordingGear", "Rig", "write_config"]

DT = 0.05


class Rig(fake_clock_rig.Rig):
    @property
    def t(self) -> float:
        return self.time

    def step(self, n: int = 1) -> None:  # type: ignore[override]  # in ticks here, not seconds
        super().step(n * DT)

    def queue(self, **request: Any) -> PendingCommand:
        pending = PendingCommand(request)
        self.daemon.command_queue.put(pending)
        return pending

    def set_heading_deg(self) -> float:
        return math.degrees(self.daemon.assembly.loop.set_heading_value)
