"""brake-plant and brake-ecu as real processes over udp_multicast in a private namespace.

A third process, ``python -m can.logger``, records the traffic; every recorded frame decodes
with ``cantools decode`` and passes the E2E check.

Band of the stopping distance against the simulated-time result of the same flags
(:func:`tests.process.simref.simulated_stop_m`): ``0.97 d_sim <= d_wall <= 1.25 d_sim`` and
never below the closed-form limit. Why: the wall run differs from simulated time only through
the host. This kind of machine stalls a process for more than 20 ms every 1-2 s and for
50-160 ms in every long run (docs/BENCHMARKS.md); a stall longer than the default command timeout
(``PlantConfig.command_timeout_factor`` DBC periods of BRAKE_PRESSURE_CMD) makes the plant
fall back to the driver's 150 bar (the wheel heads for lock) and one in the plant makes the
ECU fault on the default WHEEL_SPEED timeout (``EcuConfig.timeout_factor`` periods; driver
pass-through until five good frames). On ice, 100 ms near lock costs about
(0.2 - 0.077) g x 0.1 s of speed, a few tenths of a metre over the rest of a 30 m stop; 25 % of
a stop is ten or more such episodes, more than a loaded run shows (measured with the tolerant
timeouts below: dry +0.5 %, icy +9 %). A wall run cannot be much *shorter*: receive jitter
only perturbs the control step's dt, hence the 3 % below.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.netns import private_netns
from tests.process.procs import (
    PY,
    Lines,
    assert_decodes_and_passes_e2e,
    popen_in,
    read_log,
    stop_process,
    summary_counts,
)
from tests.process.simref import simulated_stop_m

pytestmark = [pytest.mark.netns, pytest.mark.slow]

BUS = ["-i", "udp_multicast", "-c", "239.74.163.2"]
# FBL, not FBL+PID, for the distance comparison: behind a sampled, quantised bus the hybrid's
# PID (high-frequency gain Kp/psi = 59 480 Nm per unit slip) on ice with the fast actuator is
# close to its stability margin (brake-study's ablation and brake-jitter both show it locking
# for tens of ms at a 10 ms period), so its distance follows the host's timing detail rather
# than the transport. FBL's distance varies by well under 1 % over every simulated timing.
ECU_FLAGS = ["--controller", "fbl"]
# The comparison runs the ECU with a 10-period receive timeout (in both runs: same flags): at
# the default (EcuConfig().timeout_factor periods) every host stall of this machine is an ECU
# FAULT with the driver's pressure passed through, a lock-up that on ice alone varied one stop
# from 32 to 42 m.
COMPARE_ECU_FLAGS = [*ECU_FLAGS, "--timeout-factor", "10"]
# Likewise the plant's command timeout (PlantConfig().command_timeout_factor periods by
# default): a fallback to 150 bar on ice locks the wheel within milliseconds, and the stop
# never fully recovers the lost distance.
TOLERANT = ["--command-timeout-factor", "10"]
BAND = (0.97, 1.25)


def test_dry_and_icy_stops_match_simulation_and_the_recorded_traffic_decodes(
    tmp_path: Path,
) -> None:
    stops = {
        "dry": ["--road", "dry", "--speed-kmh", "80", "--actuator", "fast", *TOLERANT],
        "icy": ["--road", "icy", "--speed-kmh", "40", "--actuator", "fast", *TOLERANT],
    }
    traffic = tmp_path / "traffic.log"
    lines = Lines()
    results: dict[str, dict[str, Any]] = {}
    with private_netns() as ns:
        logger = popen_in(ns, [PY, "-m", "can.logger", *BUS, "-f", str(traffic)])
        lines.follow("logger", logger.stdout)
        lines.follow("logger-err", logger.stderr)
        lines.wait_for("logger", r"Started")
        ecu_cmd = [PY, "-m", "ecu", *BUS, *COMPARE_ECU_FLAGS, "--log", str(tmp_path / "ecu.log")]
        ecu = popen_in(ns, ecu_cmd)
        lines.follow("ecu", ecu.stderr)
        lines.follow("ecu-out", ecu.stdout)
        # Two plant processes one after the other against one ECU: the ECU survives the plant
        # going away (FAULT on the timeout) and coming back (recovers while the new plant
        # stands parked, before its stop starts).
        for road, flags in stops.items():
            out = tmp_path / f"{road}.json"
            plant = popen_in(ns, [PY, "-m", "plant", *BUS, *flags, "--results", str(out)])
            p_out, p_err = plant.communicate(timeout=120)
            assert plant.returncode == 0, p_err
            assert "stop 1:" in p_out
            results[road] = json.loads(out.read_text())
            lines.wait_for("ecu", r"-> FAULT \(faults FaultRxTimeout", timeout_s=10)
        stop_process(ecu, signal.SIGINT)
        stop_process(logger, signal.SIGINT)
    lines.close()
    assert ecu.returncode == 0, lines.text("ecu")  # (it runs until stopped)
    ecu_text = lines.text("ecu")
    assert "FAULT -> STANDBY" in ecu_text, ecu_text

    for road, flags in stops.items():
        res = results[road]
        stop = res["stops"][0]
        assert stop["completed"] and stop["ecu_ready_at_start"], res
        wall_m = stop["stopping_distance_m"]
        sim_m = simulated_stop_m(flags, COMPARE_ECU_FLAGS)
        print(
            f"{road}: wall {wall_m:.2f} m, simulated {sim_m:.2f} m, limit "
            f"{res['closed_form_limit_m']:.2f} m, in control {stop['ecu_control_s']:.3f} s, "
            f"fallback {stop['driver_fallback_s']:.3f} s of {stop['stop_time_s']:.3f} s"
        )
        assert wall_m >= res["closed_form_limit_m"]
        assert BAND[0] * sim_m <= wall_m <= BAND[1] * sim_m, (road, wall_m, sim_m)

    # The ECU's own log: flushed and closed on SIGINT, nothing lost.
    rx, tx = summary_counts(ecu_text)
    ecu_log = read_log(tmp_path / "ecu.log")
    assert len(ecu_log) == rx + tx
    assert sum(m.is_rx for m in ecu_log) == rx
    # ...and in time order, although frames that queued up while the ECU answered were
    # handled after its answer (canplayer and plots expect monotonic stamps).
    stamps = [m.timestamp for m in ecu_log]
    assert stamps == sorted(stamps)

    recorded = read_log(traffic)
    assert len(recorded) > 1000
    checked = assert_decodes_and_passes_e2e(traffic, recorded)
    assert checked > 500


def test_plant_first_then_the_ecu_killed_and_restarted_mid_series(tmp_path: Path) -> None:
    n_stops = 5
    res_file = tmp_path / "series.json"
    lines = Lines()
    plant_cmd = [PY, "-m", "plant", *BUS, "--road", "dry", "--speed-kmh", "50"]
    plant_cmd += ["--actuator", "fast", "--stops", str(n_stops), "--pause-s", "0.3"]
    plant_cmd += ["--wait-ecu-s", "0", "--results", str(res_file)]
    ecu_cmd = [PY, "-m", "ecu", *BUS, *ECU_FLAGS]
    with private_netns() as ns:
        plant = popen_in(ns, plant_cmd)
        lines.follow("plant", plant.stdout)
        lines.follow("plant-err", plant.stderr)
        # Stop 1 runs with no ECU at all: the hydraulics follow the driver.
        lines.wait_for("plant", r"^stop 1:")
        first = popen_in(ns, ecu_cmd)
        lines.follow("ecu1", first.stderr)
        lines.follow("ecu1-out", first.stdout)
        lines.wait_for("ecu1", r"-> (STANDBY|ACTIVE)")
        lines.wait_for("plant", r"^stop 2:")
        first.kill()  # a crash: no clean stop
        first.wait(timeout=10)
        second = popen_in(ns, ecu_cmd)
        lines.follow("ecu2", second.stderr)
        lines.follow("ecu2-out", second.stdout)
        lines.wait_for("ecu2", r"-> (STANDBY|ACTIVE)")
        done_before = sum(line.startswith("stop ") for line in lines.seen["plant"])
        plant.wait(timeout=120)
        stop_process(second, signal.SIGTERM)
    lines.close()
    assert plant.returncode == 0, lines.text("plant-err")
    assert second.returncode == 0, lines.text("ecu2")  # (it runs until stopped)
    series = json.loads(res_file.read_text())
    stops = series["stops"]
    assert len(stops) == n_stops and all(s["completed"] for s in stops), stops
    # No ECU during stop 1: not one command, the driver's pressure all the way (locked wheel,
    # a longer stop than any ABS stop of the series).
    assert stops[0]["commands_accepted"] == 0
    assert stops[0]["driver_fallback_s"] == pytest.approx(stops[0]["stop_time_s"], rel=0.02)
    assert stops[0]["ecu_control_s"] == 0.0
    # Every stop that started after the restarted ECU was up ran under its control again.
    later = stops[done_before + 1 :]
    assert later, "the restarted ECU came up too late for a whole stop"
    for stop in later:
        assert stop["commands_accepted"] > 0
        assert stop["driver_fallback_s"] < 0.3 * stop["stop_time_s"]
        assert stop["ecu_control_s"] > 0.7 * stop["stop_time_s"]
        assert stop["stopping_distance_m"] < stops[0]["stopping_distance_m"]
