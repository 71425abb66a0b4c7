"""The real-car run of the process tiers (netns and vcan): flags and what the run must show.

brake-plant with the tone-wheel sensor, no vehicle-speed sensor (the accelerometer on
LONG_ACCEL) and the valve hydraulics, against brake-ecu (FBL) estimating the vehicle speed.
FBL, not FBL+PID: with the valves FBL+PID winds up through a lock that the full accumulator
makes slow to release, and then holds the brake off for a second or more, so its distance
follows the host's timing detail (measured over udp_multicast: 37 and 52 m where simulated
time gives 33 m); FBL's stays within a percent (measured: 30.24 m, simulated 30.30 m). The
stop must complete within a band of the simulated-time run of the same flags
(:func:`tests.process.simref.simulated_stop_m`; the band is the one of
``test_two_processes_udp`` widened above for host stalls: a stall the tolerant timeouts ride
through still holds a stale command on the valves) and never below the closed-form limit; the
ECU's estimate must be on the wire (ECU_SPEED_ESTIMATE) with a computable error against
PLANT_STATE's true speed, below the stated tolerance of a dry stop on a real bus (RMS 0.3 m/s,
worst 1 m/s; measured over udp_multicast, each estimate paired with its own sample by its
SampleCounter: RMS 0.027-0.030 m/s, worst 0.08-0.09 m/s over 262-322 samples; simulated 0.13
and 0.23 m/s over 254; a host stall, during which the filter extrapolates on a late sample,
raises the worst).
"""

from __future__ import annotations

import json
import signal
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import can

from dbc.codec import Codec
from dbc.frame import Frame
from tests.helpers.netns import private_netns
from tests.process import procs
from tests.process.simref import simulated_stop_m
from tools.common.runs import speed_estimate_errors
from vbus.result import LoggedFrame

CAR_FLAGS = [
    "--wheel-sensor", "tone-wheel", "--vehicle-speed", "estimated", "--hydraulics", "valves",
]  # fmt: skip
"""The real car's flags: brake-plant's (brake-ecu takes --vehicle-speed alike), also
``brake-study --realtime``'s."""
PLANT_FLAGS = ["--road", "dry", "--speed-kmh", "80", "--command-timeout-factor", "10", *CAR_FLAGS]
ECU_FLAGS = ["--controller", "fbl", "--timeout-factor", "10", "--vehicle-speed", "estimated"]
BAND = (0.97, 1.4)
MAX_RMS_M_S, MAX_WORST_M_S = 0.3, 1.0
WHEEL_SPEED_PERIOD_S = 0.01  # the DBC's, which the flags above keep


def logged(messages: Sequence[can.Message]) -> list[LoggedFrame]:
    """python-can messages as the simulator's log entries (time in ns)."""
    return [
        LoggedFrame(round(m.timestamp * 1e9), "", Frame(m.arbitration_id, bytes(m.data)), 0)
        for m in messages
        if not m.is_error_frame and not m.is_extended_id
    ]


def check_real_car_run(results_path: Path, messages: Sequence[can.Message]) -> str:
    """Assert the stop and the logged estimate; returns a line with the figures."""
    res = json.loads(results_path.read_text())
    assert res["settings"]["hydraulics"] == "valves", res["settings"]
    # the first-order lag's actuator-limited distance is no bound behind the valves: not claimed
    assert res["actuator_limited_m"] is None, res
    stop = res["stops"][0]
    assert stop["completed"], res
    distance = stop["stopping_distance_m"]
    sim_m = simulated_stop_m(PLANT_FLAGS, ECU_FLAGS)
    assert distance >= res["closed_form_limit_m"]
    assert BAND[0] * sim_m <= distance <= BAND[1] * sim_m, (distance, sim_m)
    codec = Codec()
    names = {codec.message_name(m.arbitration_id) for m in messages}
    assert {"LONG_ACCEL", "ECU_SPEED_ESTIMATE"} <= names, names
    errors = speed_estimate_errors(logged(messages), codec)
    assert errors is not None
    rms, worst, samples = errors
    # Judged over most of the stop: at least half its WHEEL_SPEED periods (a starved host's
    # stalls leave some without an estimate); what the log held, to tell why if not.
    periods = stop["stop_time_s"] / WHEEL_SPEED_PERIOD_S
    held = Counter(codec.message_name(m.arbitration_id) for m in messages)
    assert samples >= periods / 2, (samples, round(periods), dict(held), res["wall"], stop)
    assert rms < MAX_RMS_M_S and worst < MAX_WORST_M_S, errors
    return (
        f"real car: {distance:.2f} m (simulated {sim_m:.2f} m, limit "
        f"{res['closed_form_limit_m']:.2f} m), estimate RMS {rms:.3f} m/s, worst {worst:.3f} m/s "
        f"over {samples} samples"
    )


def run_over_udp_multicast(tmp_path: Path) -> str:
    """The run over udp_multicast in a private namespace, ``python -m can.logger`` recording;
    checks it (:func:`check_real_car_run`) and returns the figures' line."""
    bus = ["-i", "udp_multicast", "-c", "239.74.163.2"]
    traffic = tmp_path / "traffic.log"
    results = tmp_path / "plant.json"
    lines = procs.Lines()
    with private_netns("realcar") as ns:
        logger = procs.popen_in(ns, [procs.PY, "-m", "can.logger", *bus, "-f", str(traffic)])
        lines.follow("logger", logger.stdout)
        lines.follow("logger-err", logger.stderr)
        lines.wait_for("logger", r"Started")
        ecu = procs.popen_in(ns, [procs.PY, "-m", "ecu", *bus, *ECU_FLAGS])
        lines.follow("ecu", ecu.stderr)
        lines.follow("ecu-out", ecu.stdout)
        try:
            plant_argv = [procs.PY, "-m", "plant", *bus, *PLANT_FLAGS, "--results", str(results)]
            plant = procs.popen_in(ns, plant_argv)
            p_out, p_err = plant.communicate(timeout=120)
        finally:
            procs.stop_process(ecu, signal.SIGINT)
            procs.stop_process(logger, signal.SIGINT)
    lines.close()
    assert plant.returncode == 0, p_err
    assert "stop 1:" in p_out
    assert ecu.returncode == 0, lines.text("ecu")  # (it runs until stopped)
    recorded = procs.read_log(traffic)
    assert procs.assert_decodes_and_passes_e2e(traffic, recorded) > 500
    return check_real_car_run(results, recorded)
