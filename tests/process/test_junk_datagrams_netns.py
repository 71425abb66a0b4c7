"""Raw junk UDP datagrams on the udp_multicast group: brake-ecu and brake-plant survive them.

In a private network namespace, brake-ecu and brake-plant run a series of stops while a third
process (``tests/process/junk_sender.py``) sends junk to the group's port from inside the
namespace: random bytes, empty and 60 000-byte datagrams, a msgpack map that is no CAN message,
python-can's encoding of error and remote frames, and of a remote frame with a float id (it
ended both processes before such ids were dropped). Both processes go on, every stop completes,
and the junk is counted by kind in the summaries and in ``--results`` (``wall.rx_dropped``).
"""

from __future__ import annotations

import json
import re
import signal
from pathlib import Path

import pytest

from tests.helpers.netns import private_netns
from tests.process.procs import PY, Lines, popen_in, read_log, stop_process

pytestmark = [pytest.mark.netns, pytest.mark.slow]

GROUP = "239.74.163.2"
BUS = ["-i", "udp_multicast", "-c", GROUP]
JUNK = Path(__file__).with_name("junk_sender.py")
# Tolerant receive timeouts: the test is about junk, not about this host's stalls.
ECU_FLAGS = ["--controller", "fbl", "--timeout-factor", "10"]
PLANT_FLAGS = ["--road", "dry", "--speed-kmh", "50", "--actuator", "fast", "--stops", "2"]
PLANT_FLAGS += ["--pause-s", "0.3", "--command-timeout-factor", "10"]
_DROPPED = re.compile(r"rx dropped (\{[^}]*\})")


def _dropped(stderr_text: str) -> dict[str, int]:
    """The ``rx dropped {...}`` counts of the runner's summary line."""
    found = _DROPPED.findall(stderr_text)
    assert found, f"no 'rx dropped' in: {stderr_text}"
    counts: dict[str, int] = json.loads(found[-1].replace("'", '"'))
    return counts


def test_junk_datagrams_are_counted_and_both_processes_go_on(tmp_path: Path) -> None:
    results_path = tmp_path / "results.json"
    ecu_log = tmp_path / "ecu.log"
    lines = Lines()
    with private_netns() as ns:
        ecu = popen_in(ns, [PY, "-m", "ecu", *BUS, *ECU_FLAGS, "--log", str(ecu_log)])
        lines.follow("ecu", ecu.stderr)
        lines.follow("ecu-out", ecu.stdout)
        junk = popen_in(ns, [PY, str(JUNK), GROUP, "--rate-hz", "300"])
        lines.follow("junk", junk.stdout)
        lines.follow("junk-err", junk.stderr)
        lines.wait_for("junk", r"^started")
        plant_cmd = [PY, "-m", "plant", *BUS, *PLANT_FLAGS, "--results", str(results_path)]
        plant = popen_in(ns, plant_cmd)
        lines.follow("plant", plant.stdout)
        lines.follow("plant-err", plant.stderr)
        plant.wait(timeout=120)
        stop_process(junk, signal.SIGTERM)
        stop_process(ecu, signal.SIGTERM)
    lines.close()
    plant_err, ecu_err = lines.text("plant-err"), lines.text("ecu")
    assert plant.returncode == 0, plant_err
    assert ecu.returncode == 0, ecu_err  # (it runs until stopped)
    sent = json.loads(lines.text("junk").splitlines()[-1])
    assert min(sent.values()) > 20, sent

    results = json.loads(results_path.read_text())
    assert results["stop_reason"] == "finished"
    assert [s["completed"] for s in results["stops"]] == [True, True], results["stops"]
    assert all(s["commands_accepted"] > 0 for s in results["stops"])
    for name, dropped in (("plant", results["wall"]["rx_dropped"]), ("ecu", _dropped(ecu_err))):
        # Every junk datagram that is not a frame is undecodable (python-can's udp_multicast
        # raises for it); the encoded error and remote frames are frames of their kind. The
        # counts are at most what was sent (neither process was up for all of it).
        kinds = {"undecodable", "error_frame", "remote_frame", "malformed_frame"}
        assert set(dropped) == kinds, (name, dropped)
        undecodable = sent["random"] + sent["empty"] + sent["huge"] + sent["not_a_message"]
        assert 0 < dropped["undecodable"] <= undecodable, (name, dropped, sent)
        assert 0 < dropped["error_frame"] <= sent["error_frame"], (name, dropped, sent)
        assert 0 < dropped["remote_frame"] <= sent["remote_frame"], (name, dropped, sent)
        assert 0 < dropped["malformed_frame"] <= sent["float_id"], (name, dropped, sent)
    ecu_dropped = _dropped(ecu_err)
    # One warning per kind, each line whole (no message glued to the next one).
    for kind in ("undecodable", "error_frame", "remote_frame", "malformed_frame"):
        assert sum(f"received {kind} (" in line for line in lines.seen["ecu"]) == 1, ecu_err
    summary = [line for line in lines.seen["ecu"] if line.startswith("stopped: ")]
    assert len(summary) == 1, ecu_err
    assert not any("error:" in line for line in lines.seen["ecu"] + lines.seen["plant-err"])
    # The ECU's log holds the error and remote frames it received (a monitor's view).
    logged = read_log(ecu_log)
    assert sum(m.is_error_frame for m in logged) == ecu_dropped["error_frame"]
    assert sum(m.is_remote_frame for m in logged) == ecu_dropped["remote_frame"]
