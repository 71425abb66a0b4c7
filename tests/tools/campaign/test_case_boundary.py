"""``brake-jitter --target bus`` keeps the parked car's frames on their period across a case
boundary: while one case is recorded and saved and the next one set up, the car stands parked
on the wire (:class:`tools.campaign.between_cases.ParkedBetween`), so the ECU under test sees
no silence as long as its receive timeout (4 periods) and stores no receive-timeout fault per
case.

In-process on python-can's ``virtual`` bus: a listener on the channel notes every
``WHEEL_SPEED`` the campaign sends, with the bus's own timestamps.
"""

from __future__ import annotations

import gc
import itertools
import threading
import time
from pathlib import Path

import can

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FreshnessTransmitter, SecOcContext
from plant.config import PlantConfig
from tools.campaign.between_cases import ParkedNode, command_verifier
from tools.campaign.bus import run_bus
from tools.campaign.cases import case_log_path
from tools.campaign.criteria import Criteria
from tools.campaign.runner import Row
from tools.common.parked import ParkedCar
from tools.jitter import cli as jitter
from vbus.cli_common import StopRequest
from vbus.clock import MonotonicClock
from vbus.wall import WallRunner

CODEC = Codec()
WS_ID = CODEC.frame_id("WHEEL_SPEED")
PERIOD_S = 0.010
#: What the caller's save of the rows after a case takes here: 6 periods, more than the ECU's
#: receive timeout (4: a results file flushed to a slow disk, a loaded host).
SAVE_S = 6 * PERIOD_S
#: The largest WHEEL_SPEED gap allowed around a boundary: a period late at most, a period short
#: of the ECU's receive timeout (unloaded here: one period; the campaign silent: the save and
#: more).
GAP_MAX_S = 3 * PERIOD_S
#: How far before a save the previous case's runner ends, and after it the next one starts.
SWITCH_S = 0.1


def test_the_wheel_speed_stream_keeps_its_period_across_case_boundaries(tmp_path: Path) -> None:
    # Between two cases the campaign records one, saves the rows and sets the next one up with
    # its runner: with nothing sent meanwhile, the ECU's receive supervision ran out at every
    # boundary (a FAULT, a receive-timeout DTC per case, the campaign's doing).
    channel = "jitter-case-boundary"
    frames: list[tuple[float, Frame]] = []  # (bus timestamp [s], WHEEL_SPEED)
    listening = threading.Event()
    done = threading.Event()

    def listen() -> None:
        with can.Bus(interface="virtual", channel=channel) as bus:
            listening.set()
            while not done.is_set():
                msg = bus.recv(0.05)
                if msg is not None and msg.arbitration_id == WS_ID:
                    frames.append((msg.timestamp, Frame(msg.arbitration_id, bytes(msg.data))))

    saves: list[tuple[float, float]] = []  # (start, end) of each save, time.time() [s]

    def slow_save(rows: list[Row]) -> None:
        start = time.time()
        time.sleep(SAVE_S)
        saves.append((start, time.time()))

    argv = ["--target", "bus", "-i", "virtual", "-c", channel, "--roads", "dry"]
    argv += ["--speeds", "50,60,70", "--periods", "10", "--jitters", "0", "--faults", ""]
    argv += ["--max-s", "0.3", "--pause-s", "0.2", "--wait-ecu-s", "0", "--no-figure"]
    argv += ["--log", str(tmp_path / "case.log")]
    args = jitter.build_parser().parse_args(argv)
    cases = jitter.build_cases(args)
    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    assert listening.wait(10)
    try:
        rows = run_bus(cases, Criteria(), args, StopRequest(), on_row=slow_save)
    finally:
        done.set()
        listener.join(timeout=10)
    assert len(rows) == len(cases) == 3 and len(saves) == 3
    # Each case is its own row and log, its stop its own (started after its pause).
    assert [r.case.key for r in rows] == [c.key for c in cases]
    assert all(r.wall.stop_started_s >= 0.2 for r in rows)  # type: ignore[union-attr]
    assert all(Path(case_log_path(args.log, i, c)).is_file() for i, c in enumerate(cases))

    stamps = [t for t, _ in frames]
    for start, end in saves[:-1]:  # the last case's save is after the campaign's last frame
        around = [t for t in stamps if start - SWITCH_S <= t <= end + SWITCH_S]
        gaps = [b - a for a, b in itertools.pairwise(around)]
        assert len(around) > (SAVE_S + SWITCH_S) / PERIOD_S  # the boundary is in the window
        assert max(gaps) < GAP_MAX_S, f"largest WHEEL_SPEED gap {max(gaps) * 1e3:.1f} ms"
    # The parked frames between the cases are on the running alive counters too.
    counters = [CODEC.decode(f).counter for _, f in frames]
    assert all(b == ((a or 0) + 1) % 15 for a, b in itertools.pairwise(counters))


class _Ticks:
    def __init__(self) -> None:
        self.ticks = 0

    def next_deadline_ns(self) -> int:
        return self.ticks * 1_000_000

    def on_tick(self, now_ns: int) -> list[Frame]:
        self.ticks += 1
        return []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return []


def test_a_runner_leaves_a_heap_its_caller_froze_as_it_was() -> None:
    # The campaign freezes the heap for its runs (each run's start then collects only what is
    # new); a run that froze more would keep each case's objects, their cyclic garbage, frozen
    # to the campaign's end.
    gc.collect()
    gc.freeze()
    try:
        before = gc.get_freeze_count()
        made_after = [[object()] for _ in range(100)]  # noqa: F841 (alive during the run)
        node = _Ticks()
        with can.Bus(interface="virtual", channel="wall-caller-freeze") as bus:
            WallRunner(node, bus, MonotonicClock(), stop_when=lambda: node.ticks >= 3).run()
        assert node.ticks >= 3
        assert gc.get_freeze_count() == before
    finally:
        gc.unfreeze()


def test_the_commands_between_cases_keep_the_secoc_receiver_in_step() -> None:
    # With SecOC on, the ECU commands on while the car stands parked between two cases: the
    # campaign's receiver verifies those commands (not judged, but their freshness taken), so
    # that the next case does not meet them more than 8 bits of freshness behind.
    codec = Codec()
    key = bytes(range(16))
    context = SecOcContext(key)
    spec = codec.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    ecu = FreshnessTransmitter(spec, key)
    verify = command_verifier(codec, context, PlantConfig())
    assert verify is not None and command_verifier(codec, None, PlantConfig()) is None
    node = ParkedNode(ParkedCar(PlantConfig(), codec, context), verify)
    signals = {"PressureCmd": 0.0, "AbsActive": 0, "PressureCmdInvalid": 0}
    for k in range(300):  # past the 256 values the truncated freshness bridges
        frame = ecu.secure(codec.encode("BRAKE_PRESSURE_CMD", signals, k % 15))
        assert frame is not None
        node.on_frame(frame, k * 1_000_000)
    garbage = Frame(codec.frame_id("BRAKE_PRESSURE_CMD"), bytes(8))
    node.on_frame(garbage, 301 * 1_000_000)  # a bad CRC: never verified
    receiver = context.receiver(spec)
    assert receiver.latest == ecu.latest == 300 and receiver.accepted == 300
