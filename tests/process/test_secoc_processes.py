"""brake-ecu and brake-plant with one SecOC key file, as processes over udp_multicast.

In a private network namespace: the pair brakes with every command authenticated, a second
plant process (a restart) resumes its freshness above the first one's and the ECU, which ran
on, accepts it; the state file beside the key holds both processes' entries; a third process
forging commands with the project's codec (no key) is refused by the plant, counted, and
changes nothing.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.netns import private_netns
from tests.process.procs import PY, Lines, popen_in, stop_process
from vbus.secoc_store import create_key_file, state_path

pytestmark = [pytest.mark.netns, pytest.mark.slow]

BUS = ["-i", "udp_multicast", "-c", "239.74.163.2"]
TOLERANT = ["--command-timeout-factor", "10"]

# A third process on the bus: forged commands (0 bar, AbsActive 1) every 5 ms, encoded by the
# project's own codec with valid counters and CRC, but without the key.
FORGER = """
import time, can
from dbc.codec import Codec
codec = Codec()
bus = can.Bus(interface="udp_multicast", channel="239.74.163.2")
counter = 0
end = time.monotonic() + float(__import__("sys").argv[1])
while time.monotonic() < end:
    signals = {"PressureCmd": 0.0, "AbsActive": 1, "PressureCmdInvalid": 0}
    frame = codec.encode("BRAKE_PRESSURE_CMD", signals, counter)
    counter += 1
    bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                         is_extended_id=False))
    time.sleep(0.005)
bus.shutdown()
"""


def test_an_authenticated_pair_survives_a_plant_restart_and_refuses_forgeries(
    tmp_path: Path,
) -> None:
    key = tmp_path / "brake.key"
    create_key_file(key)
    secoc = ["--secoc-key", str(key)]
    lines = Lines()
    results: list[dict[str, Any]] = []
    with private_netns() as ns:
        ecu = popen_in(ns, [PY, "-m", "ecu", *BUS, "--controller", "fbl", *secoc])
        lines.follow("ecu", ecu.stderr)
        lines.follow("ecu-out", ecu.stdout)
        for run in range(2):
            out = tmp_path / f"plant{run}.json"
            plant_cmd = [PY, "-m", "plant", *BUS, "--road", "dry", "--speed-kmh", "50"]
            plant_cmd += [*TOLERANT, "--results", str(out), *secoc]
            plant = popen_in(ns, plant_cmd)
            forger = None
            if run == 1:
                forger = popen_in(ns, [PY, "-c", FORGER, "4"])
            _, p_err = plant.communicate(timeout=120)
            if forger is not None:
                forger.wait(timeout=30)
            assert plant.returncode == 0, p_err
            assert "unauthenticated" not in p_err
            results.append(json.loads(out.read_text()))
        stop_process(ecu, signal.SIGINT)
    lines.close()
    assert ecu.returncode == 0, lines.text("ecu")  # (it runs until stopped)
    assert "unauthenticated" not in lines.text("ecu")
    assert "auth" not in lines.text("ecu")  # every BRAKE_DEMAND verified: no auth rejection
    for run, res in enumerate(results):
        stop = res["stops"][0]
        assert stop["completed"] and stop["commands_accepted"] > 50, (run, stop, lines.seen)
        # The restarted plant's first commands were accepted: its receive state resumed
        # from the file, not from 0, and the ECU took its BRAKE_DEMAND (it was ready).
        assert stop["ecu_ready_at_start"], (run, stop)
    # The forged commands were refused, counted, and none was applied: the stop is as long
    # as the one without a forger (the ABS kept control; 0 bar would have been a long roll).
    forged = results[1]["stops"][0]["rejected_commands"]
    assert forged["auth"] > 100, forged
    d0 = results[0]["stops"][0]["stopping_distance_m"]
    d1 = results[1]["stops"][0]["stopping_distance_m"]
    assert abs(d1 - d0) < 0.1 * d0, (d0, d1)
    entries = json.loads(state_path(key).read_text())["entries"]
    assert set(entries) == {
        "BRAKE_PRESSURE_CMD/tx",
        "BRAKE_PRESSURE_CMD/rx",
        "BRAKE_DEMAND/tx",
        "BRAKE_DEMAND/rx",
    }
    # Each receiver is at or below what its transmitter reserved: nothing was accepted that
    # was not sent.
    assert entries["BRAKE_DEMAND/rx"] <= entries["BRAKE_DEMAND/tx"]
    assert entries["BRAKE_PRESSURE_CMD/rx"] <= entries["BRAKE_PRESSURE_CMD/tx"]
    assert entries["BRAKE_PRESSURE_CMD/rx"] > 100
