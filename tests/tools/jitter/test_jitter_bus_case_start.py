"""``brake-jitter --target bus``: each case begins as brake-plant's stops do, with the car parked
and the pedal released on alive counters that run on across the campaign, until the ECU on the
bus is ready; the ECU that runs on from case to case sees no counter jump and no silence.

In-process runs on python-can's ``virtual`` bus, our ECU node as the device under test.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import can
import pytest

from dbc.codec import Codec
from ecu.config import EcuConfig
from ecu.node import EcuNode
from tools.campaign.cases import case_log_path
from tools.jitter import cli as jitter
from vbus.clock import MonotonicClock
from vbus.log import read_log
from vbus.wall import WallRunner

CODEC = Codec()
STATUS_ID = CODEC.frame_id("ECU_STATUS")
WS_ID = CODEC.frame_id("WHEEL_SPEED")
DEMAND_ID = CODEC.frame_id("BRAKE_DEMAND")
PAUSE_S = 0.5


def test_every_case_starts_parked_on_running_counters_with_the_ecu_ready(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A plant that started at speed with the pedal pressed the moment the previous case's
    # plant finished, its alive counters at 0 again after a silence, would cost the ECU a
    # counter error per message at each boundary and start later cases in FAULT, handing the
    # first tenth of a second of the stop to the driver. Each case starts parked instead,
    # counters running on, once the ECU is ready: no rejection, no FAULT at a boundary.
    channel = "jitter-case-start"
    ecu = EcuNode(EcuConfig(controller="fblpid"), codec=CODEC)
    done = threading.Event()

    def host_ecu() -> None:
        with can.Bus(interface="virtual", channel=channel) as bus:
            WallRunner(ecu, bus, MonotonicClock(), stop_when=done.is_set).run()

    dut = threading.Thread(target=host_ecu, daemon=True)
    dut.start()
    out, template = tmp_path / "out", str(tmp_path / "case.log")
    argv = ["--target", "bus", "-i", "virtual", "-c", channel, "--roads", "dry"]
    argv += ["--speeds", "50,60", "--periods", "10", "--jitters", "0", "--faults", ""]
    argv += ["--max-s", "10", "--pause-s", str(PAUSE_S), "--no-figure"]
    try:
        rc = jitter.main([*argv, "--log", template, "--out", str(out)])
    finally:
        done.set()
        dut.join(timeout=10)
    capsys.readouterr()
    rows = json.loads((out / "results.json").read_text(encoding="utf-8"))["cases"]
    assert len(rows) == 2
    for row in rows:
        assert row["wall"]["ecu_ready_at_start"] is True
        assert row["wall"]["stop_started_s"] >= PAUSE_S
        # Every frame is in some count: none dropped by a kernel here (virtual: not
        # measurable, null), and those still waiting as a case ended are its own.
        assert row["wall"]["rx_kernel_dropped"] is None
        assert row["wall"]["rx_drained_at_stop"] >= 0
        assert row["metrics"]["stopped"] and row["metrics"]["commands_accepted"] > 50
    assert rc == (0 if all(row["passed"] for row in rows) else 1)
    # No counter error at any E2E receiver.
    assert ecu.rejected_total == 0

    cases = jitter.build_cases(jitter.build_parser().parse_args(argv))
    logs = [read_log(case_log_path(template, i, case)) for i, case in enumerate(cases)]
    for name, frame_id in (("WHEEL_SPEED", WS_ID), ("BRAKE_DEMAND", DEMAND_ID)):
        first = next(CODEC.decode(f) for _, f in logs[1] if f.arbitration_id == frame_id)
        # The second case's first frame is the parked car's: standing, pedal released. (Its
        # counter runs on from the first case's through the parked frames sent between the
        # cases, in neither log: tests/tools/campaign/test_case_boundary.py follows the bus.)
        signal, value = ("WheelSpeed", 0.0) if name == "WHEEL_SPEED" else ("DriverPressure", 0.0)
        assert first.signals[signal] == value
    for log in logs:
        # The first ECU_STATUS after the stop began (the first WHEEL_SPEED of a turning wheel)
        # reports no FAULT: the ECU was not handed the stop in FAULT.
        start = next(
            t
            for t, f in log
            if f.arbitration_id == WS_ID and float(CODEC.decode(f).signals["WheelSpeed"]) > 0.0
        )
        status = next(
            CODEC.decode(f) for t, f in log if f.arbitration_id == STATUS_ID and t > start
        )
        assert status.signals["EcuState"] != "FAULT"
        assert status.signals["FaultSinceLastStatus"] == 0
