"""`minorsky emulate steering-gear`: the simulated ship on a CAN channel, for hardware-in-the-loop.

One process hosts the ship (the config's SimulatedVessel, stepped in real time), the emulated NMEA
2000 steering gear driving its rudder (drivers/n2k/gear_emulator.py) and its instruments: a heading
sensor node sending 127250 (from the gyrocompass, and the magnetic compass if enabled) and 127251
(the rate gyro), and optionally NMEA 0183 gyrocompass / rate gyro ptys (`--nmea-gyro`, `--nmea-rot`).

The first stdout line is the channel to open: the slcan pty's path (`--slcan-pty`, the default),
`socketcan CHANNEL` or `virtual CHANNEL`; then `nmea gyrocompass PATH` lines for NMEA ptys; then,
with `--truth-hz`, one JSON line `{"truth": {...}}` per period (degrees); on exit `{"summary": ...}`.
Faults, repeatable: `NAME[=VALUE][@T[+D]]` from T s after start (default 0) for D s (default: to
the end): stall, stuck, reversed, slow=FACTOR, bus-off; with --slcan-pty also vanish (the adapter
unplugged) and mute (it stops answering). Exit codes: 0 stopped (SIGTERM, SIGINT, --duration); 2 bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from minorsky.daemon.assemble import sim_params
from minorsky.daemon.config import find_config, load_config, load_vessel, vessel_path
from minorsky.daemon.emulate import EXIT_BAD_INPUT, EXIT_OK, _on_signals, _restore
from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.bus import CanBus
from minorsky.drivers.n2k.gear_emulator import EmulatedSteeringGear, follower_gear_params
from minorsky.drivers.n2k.node import Node, NodeIdentity
from minorsky.drivers.n2k.slcan_pty import SlcanPtyAdapter
from minorsky.drivers.nmea0183.emulator import EmulatedInstrument, PtyOutput
from minorsky.drivers.sim.params import SimParams
from minorsky.drivers.sim.vessel import SimulatedVessel, VesselTruth
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger("minorsky.emulate.can")

GEAR_FAULTS = {"stall": "stall", "stuck": "stuck", "reversed": "reversed", "slow": "slow", "bus-off": "bus_off"}
ADAPTER_FAULTS = ("vanish", "mute")
HEADING_PGN, RATE_PGN = 127250, 127251
REFERENCE_TRUE, REFERENCE_MAGNETIC = 0, 1   # canboat DIRECTION_REFERENCE
DEVICE_CLASS_NAVIGATION, FUNCTION_OWNSHIP_ATTITUDE = 60, 140  # canboat DEVICE_CLASS / DEVICE_FUNCTION
STEP_HZ = 50.0


@dataclass(frozen=True, slots=True)
class FaultSpec:
    name: str                    # a GEAR_FAULTS key or an ADAPTER_FAULTS name
    start: float = 0.0           # s after the rig starts
    duration: float | None = None  # s; None: to the end
    value: float | None = None   # slow: the speed factor


def parse_fault(spec: str) -> FaultSpec:
    """"stall@12", "slow=0.3", "bus-off@10+5", "reversed" → FaultSpec; ValueError if malformed."""
    head, _, when = spec.partition("@")
    name, _, value = head.partition("=")
    if name not in GEAR_FAULTS and name not in ADAPTER_FAULTS:
        raise ValueError(f"fault {spec!r}: unknown; expected one of {', '.join([*GEAR_FAULTS, *ADAPTER_FAULTS])}")
    try:
        start_text, _, duration_text = when.partition("+")
        start = float(start_text) if start_text else 0.0
        duration = float(duration_text) if duration_text else None
        factor = float(value) if value else None
    except ValueError as error:
        raise ValueError(f"fault {spec!r}: {error}") from error
    if start < 0.0 or (duration is not None and not duration > 0.0):
        raise ValueError(f"fault {spec!r}: the time must be ≥ 0 and the duration > 0")
    if (name == "slow") != (factor is not None) or (factor is not None and not 0.0 < factor < 1.0):
        raise ValueError(f"fault {spec!r}: slow takes a factor 0 < F < 1 (slow=0.25); the others none")
    return FaultSpec(name, start, duration, factor)


@dataclass(slots=True)
class ShipTap:
    """What an NMEA 0183 EmulatedInstrument reads: the rig's latest readings (the rig steps the ship)."""

    rig: GearRig

    def advance(self) -> float:
        return self.rig.elapsed()

    def latest(self, key: str) -> float | None:
        return self.rig.latest.get(key)

    def truth(self) -> VesselTruth:
        return self.rig.truth()


class GearRig:
    """Ship, emulated gear and instruments on one CanBus; in process (tests) or under the CLI."""

    def __init__(self, params: SimParams, seed: int, bus: CanBus, adapter: SlcanPtyAdapter | None = None,
                 faults: tuple[FaultSpec, ...] = (), bus_instruments: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if any(f.name in ADAPTER_FAULTS for f in faults) and adapter is None:
            raise ValueError("the vanish and mute faults need the slcan pty (--slcan-pty)")
        slow = next((f.value for f in faults if f.name == "slow" and f.value is not None), 0.25)
        self.bus, self.adapter, self.faults, self.clock = bus, adapter, faults, clock
        self.gear = EmulatedSteeringGear(bus, params.gear, slow_factor=slow, clock=clock)
        ship_params = dataclasses.replace(params, gear=follower_gear_params(params.gear.max_angle))
        self.vessel = SimulatedVessel(ship_params, seed)
        self.node = Node(bus, NodeIdentity(unique_number=0x5EB, device_class=DEVICE_CLASS_NAVIGATION,
                                           device_function=FUNCTION_OWNSHIP_ATTITUDE,
                                           model_id="Minorsky emulated heading sensor"),
                         preferred_address=161, transmit_pgns=(HEADING_PGN, RATE_PGN), clock=clock) \
            if bus_instruments else None
        self.latest: dict[str, float] = {}
        self.counts: dict[str, int] = {"heading": 0, "rate": 0, "not_sent": 0}
        self._active: set[str] = set()
        self._lock = threading.Lock()
        self._worker = WorkerThread(self._run, "emulated-ship")
        self._start = clock()

    def elapsed(self) -> float:
        return self.clock() - self._start

    def truth(self) -> VesselTruth:
        with self._lock:
            return self.vessel.truth()

    def start(self) -> None:
        self._start = self.clock()
        if self.adapter is not None:
            self.adapter.start()
        self.bus.start()
        self.gear.start()
        if self.node is not None:
            self.node.start()
        self._worker.start()

    def stop(self) -> None:
        self._worker.stop()
        if self.node is not None:
            self.node.stop()
        self.gear.stop()
        self.bus.stop()
        if self.adapter is not None:
            self.adapter.close()
            self.adapter.bus.shutdown()  # the adapter's CAN side was opened for it (_bus)
        self.vessel.close()

    def _apply_faults(self, elapsed: float) -> None:
        for fault in self.faults:
            on = elapsed >= fault.start and (fault.duration is None or elapsed < fault.start + fault.duration)
            if on == (fault.name in self._active):
                continue
            (self._active.add if on else self._active.discard)(fault.name)
            log.warning("fault %s %s at %.1f s", fault.name, "on" if on else "off", elapsed)
            if fault.name in GEAR_FAULTS:
                self.gear.set_fault(GEAR_FAULTS[fault.name], on)
            elif self.adapter is not None and fault.name == "vanish":
                self.adapter.vanish() if on else self.adapter.restore()
            elif self.adapter is not None:
                self.adapter.mute() if on else self.adapter.unmute()

    def _send(self, pgn: int, fields: dict[str, Any], counter: str) -> None:
        if self.node is None:
            return
        sent = self.node.send(pgn, codec.encode(pgn, fields))
        self.counts[counter if sent else "not_sent"] += 1

    def _run(self) -> None:
        period = 1.0 / STEP_HZ
        last = self.clock()
        while not self._worker.wait(period):
            now = self.clock()
            self._apply_faults(now - self._start)
            with self._lock:
                self.vessel.step(min(max(now - last, 1e-3), 0.2), self.gear.rudder_angle)
                readings = self.vessel.readings()
            last = now
            self.latest.update(readings)
            if "gyrocompass" in readings:
                self._send(HEADING_PGN, {"heading": readings["gyrocompass"], "reference": REFERENCE_TRUE}, "heading")
            if "magnetic" in readings:  # the card, uncorrected, as a fluxgate sends it
                self._send(HEADING_PGN, {"heading": readings["magnetic"], "reference": REFERENCE_MAGNETIC},
                           "heading")
            if "rate_gyro" in readings:
                self._send(RATE_PGN, {"rate": readings["rate_gyro"]}, "rate")

    def truth_record(self) -> dict[str, float]:
        """The ship's truth now, degrees (and seconds since the rig started)."""
        truth = self.truth()
        return {"time": round(self.elapsed(), 3), "heading_deg": math.degrees(truth.heading),
                "heading_lf_deg": math.degrees(truth.heading_lf), "rudder_deg": math.degrees(truth.rudder),
                "rate_deg_s": math.degrees(truth.rate), "gear_rudder_deg": math.degrees(self.gear.rudder_angle)}

    def summary(self) -> dict[str, Any]:
        return {"duration_s": round(self.elapsed(), 3), "instruments": dict(self.counts),
                "gear": self.gear.stats(), "adapter": None if self.adapter is None else dict(self.adapter.counts),
                "faults": [dataclasses.asdict(f) for f in self.faults]}


def add_kinds(kinds: Any) -> None:
    """Add this module's emulated devices to `minorsky emulate`'s kinds."""
    parser = kinds.add_parser("steering-gear", help="the simulated ship's NMEA 2000 steering gear and "
                                                    "instruments on a CAN channel (slcan pty, vcan0, virtual)")
    parser.add_argument("--config", help="config file (default: config/default.toml, then /etc/minorsky/minorsky.toml)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--slcan-pty", action="store_true", help="an emulated slcan USB adapter on a pty (default)")
    where.add_argument("--interface", choices=("socketcan", "virtual"), help="a python-can interface instead")
    parser.add_argument("--channel", help="with --interface: vcan0, can0, or a virtual channel name")
    parser.add_argument("--slcan-link", metavar="PATH", help="the slcan pty's stable path (a symlink, as "
                                                             "/dev/serial/by-id; default: a temporary one)")
    parser.add_argument("--fault", action="append", default=[], metavar="NAME[=V][@T[+D]]",
                        help="stall, stuck, reversed, slow=F, bus-off; vanish, mute (slcan pty); repeatable")
    parser.add_argument("--no-bus-instruments", action="store_true", help="no 127250/127251 on the bus")
    parser.add_argument("--nmea-gyro", action="store_true", help="also an NMEA 0183 HDT gyrocompass on a pty")
    parser.add_argument("--nmea-rot", action="store_true", help="also an NMEA 0183 ROT rate gyro on a pty")
    parser.add_argument("--truth-hz", type=float, default=0.0, metavar="HZ", help="print the ship's truth (JSON)")
    parser.add_argument("--seed", type=int, help="seed of the vessel (default: the config's)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after this many seconds")
    parser.set_defaults(handler=cmd_steering_gear)


def _bus(args: argparse.Namespace) -> tuple[CanBus, SlcanPtyAdapter | None, str]:
    if args.interface is None:
        channel = f"minorsky-emulate-{os.getpid()}"  # the adapter's CAN side, inside this process
        link = Path(args.slcan_link) if args.slcan_link else None
        if link is not None and (link.exists() and not link.is_symlink() or not link.parent.is_dir()):
            raise ValueError(f"--slcan-link {link}: must be a new (or symlink) path in an existing directory")
        adapter = SlcanPtyAdapter(can.Bus(interface="virtual", channel=channel), link=link)
        return CanBus.from_settings("virtual", channel, 250_000), adapter, str(adapter.path)
    if not args.channel:
        raise ValueError(f"--interface {args.interface} needs --channel")
    return CanBus.from_settings(args.interface, args.channel, 250_000), None, f"{args.interface} {args.channel}"


def cmd_steering_gear(args: argparse.Namespace) -> int:
    config_path = find_config(args.config)
    config = load_config(config_path)
    profile = load_vessel(vessel_path(config, config_path))
    try:
        faults = tuple(parse_fault(spec) for spec in args.fault)
        if args.truth_hz < 0.0 or (args.duration is not None and not args.duration > 0.0):
            raise ValueError("--truth-hz must be ≥ 0 and --duration > 0")
        if args.channel and args.interface is None:
            raise ValueError("--channel goes with --interface socketcan|virtual")
        if args.slcan_link and args.interface is not None:
            raise ValueError("--slcan-link goes with --slcan-pty")
        bus, adapter, where = _bus(args)
        rig = GearRig(sim_params(config, profile), args.seed if args.seed is not None else config.sim.seed,
                      bus, adapter, faults, bus_instruments=not args.no_bus_instruments)
    except (ValueError, OSError, can.CanError) as error:
        print(f"minorsky emulate: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    instruments = [EmulatedInstrument(kind, ShipTap(rig), rate, output=PtyOutput(38400))  # type: ignore[arg-type]
                   for kind, rate, wanted in (("gyrocompass", 10.0, args.nmea_gyro), ("rate-gyro", 20.0, args.nmea_rot))
                   if wanted]
    print(where, flush=True)  # first line on stdout: what the daemon opens
    for instrument in instruments:
        print(f"nmea {instrument.kind} {instrument.output.path}", flush=True)  # type: ignore[union-attr]
    stop = threading.Event()
    previous = _on_signals(stop)
    rig.start()
    for instrument in instruments:
        instrument.start()
    try:
        deadline = None if args.duration is None else time.monotonic() + args.duration
        period = 1.0 / args.truth_hz if args.truth_hz > 0.0 else None
        while not stop.is_set():
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0.0:
                break
            if stop.wait(period if left is None else min(period or left, left)):
                break
            if period is not None:
                print(json.dumps({"truth": rig.truth_record()}), flush=True)
    finally:
        for instrument in instruments:
            instrument.stop()
            instrument.output.close()  # type: ignore[union-attr]
        rig.stop()
        _restore(previous)
    print(json.dumps({"summary": rig.summary()}), flush=True)
    return EXIT_OK
