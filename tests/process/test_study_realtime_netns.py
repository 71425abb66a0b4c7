"""``brake-study --realtime`` on udp_multicast inside a private network namespace.

A tiny case set (FBL on dry from 80 km/h, FBL+PID on ice from 20 km/h, one stop each): the
report's "Real bus" section and the results.json rows exist, and the measured figures sit in
bands that hold on a loaded 2-core host (percentiles, never maxima; docs/BENCHMARKS.md: median
round trip on udp_multicast 0.15-0.22 ms, p99 about 1 ms, stalls of 50-160 ms in long runs).

Then one case on the real car (tone wheel, estimated vehicle speed, valves): FBL, as the
process tiers' real-car run (tests/process/real_car.py), because FBL+PID behind the valves
winds up through a lock and its distance follows the host's timing on a real bus; FBL's
stays within the band of that run around its simulated twin.
"""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from dbc.codec import Codec
from plant.actuator import ActuatorParams
from tests.helpers.netns import private_netns
from tests.helpers.results_docs import schema_path
from tests.process.procs import PY, ROOT
from tests.process.real_car import BAND, CAR_FLAGS
from tools.common.records_schema import SCHEMA_DIALECT
from tools.study.realtime_output import realtime_rows
from tools.study.realtime_timing import read_records

pytestmark = [pytest.mark.netns, pytest.mark.slow]

CASES = "fbl:dry,fblpid:icy:fast:20"
MS = 1e-3


def _run_study(out: Path, cases: str, *extra: str) -> list[dict[str, Any]]:
    """Run ``brake-study --realtime`` in a private namespace; check the report's section and
    every real-bus row against its record and the committed JSON Schema; return the rows."""
    args = [PY, "-m", "tools.study.cli", "--realtime", "-i", "udp_multicast", "-c", "239.74.163.2",
            "--out", str(out), "--cases", cases, "--stops", "1", *extra]  # fmt: skip
    with private_netns("rtstudy") as ns:
        proc = ns.popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _stdout, stderr = proc.communicate(timeout=100)
    assert proc.returncode == 0, stderr
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "## Real bus" in report and "### Measured timing" in report
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    runs: list[dict[str, Any]] = doc["runs"]
    # Every real-bus row reads as its record, which writes the row's own text again, and the
    # rows and the bus's section match their definitions in the committed JSON Schema.
    rows = [r for r in runs if r["group"] in ("realtime", "realtime-sim")]
    assert [json.dumps(r.to_json()) for r in realtime_rows(doc)] == [json.dumps(r) for r in rows]
    defs = json.loads(schema_path("study").read_text(encoding="utf-8"))["$defs"]

    def validate(value: object, record: str) -> None:
        schema = {"$schema": SCHEMA_DIALECT, "$defs": defs, "$ref": f"#/$defs/{record}"}
        jsonschema.Draft202012Validator(schema).validate(value)

    for row in rows:
        validate(row, "RealtimeRun" if row["group"] == "realtime" else "RealtimeSimRun")
    validate(doc["realtime"], "RealtimeMeta")
    return rows


def test_realtime_study_writes_real_bus_rows_beside_simulated_ones(tmp_path: Path) -> None:
    out = tmp_path / "study"
    rows = _run_study(out, CASES)
    real = [r for r in rows if r["timing"]["name"] == "realtime-udp_multicast"]
    sims = [r for r in rows if r["timing"]["name"] == "sim-measured-udp_multicast"]
    assert len(real) == 2 and len(sims) == 2
    assert all("real_car" not in r for r in rows)  # the ideal car: rows as before the option
    assert {r["case"] for r in real} == {r["case"] for r in sims}
    for row in real:
        t = row["measured_timing"]
        assert 9.5 * MS <= t["ws_sent"]["period_s"] <= 10.5 * MS
        assert t["ws_received"]["jitter"]["p50_s"] <= 2 * MS
        assert 0.0 <= t["ws_delay"]["p50_s"] <= 5 * MS
        assert 0.0 < t["ecu_latency"]["p50_s"] <= 5 * MS
        assert t["ecu_latency"]["p50_s"] <= t["ecu_latency"]["p99_s"]
        assert t["ws_delay"]["p50_s"] < t["loop_latency"]["p50_s"] < 10 * MS
        assert t["ws_lost"] <= 0.05 * t["ws_sent_n"] and t["cmd_lost"] <= 0.05 * t["cmd_sent_n"]
        assert t["ws_sent_n"] > 100
        assert row["stopped"]
        assert row["limit_distance_m"] <= row["stopping_distance_m"] <= 3 * row["limit_distance_m"]
        sim = next(s for s in sims if s["case"] == row["case"])
        if row["controller"] == "fbl" and row["road"] == "dry":
            # FBL on dry barely reacts to timing; FBL+PID on ice at low speed chatters and its
            # distance varies by tens of percent from run to run, in simulation as well.
            assert 0.95 <= row["stopping_distance_m"] / sim["stopping_distance_m"] <= 1.2
        # Torque variation per second: positive under closed-loop modulation, and at most the
        # actuator's slew limit |dT/dt| = |K p - T| / tau <= T_max / tau (first-order lag with
        # both the target and T in [0, T_max]); zero only for a window too short to measure.
        steady = row["chattering_steady"]["torque"]
        slew_max = ActuatorParams().max_torque_nm / row["tau_s"]
        if steady["window_s"] > 0:
            assert 0.0 < steady["tv_per_s"] <= slew_max, steady
        else:
            assert steady["tv_per_s"] == 0.0
    for sim in sims:
        assert sim["timing"]["profile"]["messages"]["WHEEL_SPEED"]["period_ns"] > 0
        assert "plant_state_metrics" in sim
    assert len(list((out / "logs" / "realtime").glob("*_plant.log"))) == 2


def test_realtime_study_on_the_real_car(tmp_path: Path) -> None:
    out = tmp_path / "study"
    rows = _run_study(out, "fbl:dry", *CAR_FLAGS)
    car = {"wheel_sensor": "tone-wheel", "vehicle_speed": "estimated", "hydraulics": "valves"}
    assert len(rows) == 2 and all(r["real_car"] == car for r in rows)
    (real,) = [r for r in rows if r["group"] == "realtime"]
    (sim,) = [r for r in rows if r["group"] == "realtime-sim"]
    assert (
        real["case"] == sim["case"] == "fbl_dry_tau0.03_80kmh_ws-tone-wheel_v-estimated_hyd-valves"
    )
    # Both processes ran the real car: the plant's own results say so, the plant sent the
    # accelerometer on LONG_ACCEL and the ECU its estimate on ECU_SPEED_ESTIMATE.
    logs = out / "logs" / "realtime"
    settings = json.loads((logs / f"{real['case']}_plant.json").read_text())["settings"]
    assert {k: settings[k] for k in car} == car
    codec = Codec()
    plant_sent = {r.name for r in read_records(logs / f"{real['case']}_plant.log", codec)
                  if not r.is_rx}  # fmt: skip
    ecu_sent = {r.name for r in read_records(logs / f"{real['case']}_ecu.log", codec)
                if not r.is_rx}  # fmt: skip
    assert "LONG_ACCEL" in plant_sent and "ECU_SPEED_ESTIMATE" in ecu_sent
    # Behind the valves the first-order lag's bound is none; the closed-form limit still is.
    assert real["actuator_limit_distance_m"] is None and sim["actuator_limit_distance_m"] is None
    assert real["stopped"] and sim["stopped"]
    assert real["limit_distance_m"] <= real["stopping_distance_m"]
    ratio = real["stopping_distance_m"] / sim["stopping_distance_m"]
    assert BAND[0] <= ratio <= BAND[1], (real["stopping_distance_m"], sim["stopping_distance_m"])
    assert "wheel sensor tone-wheel, vehicle speed estimated, hydraulics valves" in (
        out / "report.md"
    ).read_text(encoding="utf-8")


def test_a_signal_mid_run_keeps_the_cases_that_finished(tmp_path: Path) -> None:
    """Ctrl-C in the second case: the first case's measurement (minutes of a real bus in a
    long run) is written with its twin, results.json and the report say the run was stopped
    and which cases did not run, and the exit code is 130 (128 + SIGINT)."""
    out = tmp_path / "study"
    args = [PY, "-m", "tools.study.cli", "--realtime", "-i", "udp_multicast", "-c", "239.74.163.2",
            "--out", str(out), "--cases", "fbl:dry,fblpid:icy:fast:20", "--stops", "1"]  # fmt: skip
    with private_netns("rtstop") as ns:
        proc = ns.popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stderr is not None
        seen: list[str] = []
        for line in proc.stderr:
            seen.append(line)
            if "[2/2]" in line:
                proc.send_signal(signal.SIGINT)
                break
        _stdout, stderr = proc.communicate(timeout=100)
    stderr = "".join(seen) + stderr
    assert proc.returncode == 130, stderr
    assert "stopped by SIGINT during case 2; writing the 1 case(s) that finished" in stderr
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    rows = [r for r in doc["runs"] if r["group"] in ("realtime", "realtime-sim")]
    assert sorted(r["group"] for r in rows) == ["realtime", "realtime-sim"]
    assert {r["case"] for r in rows} == {"fbl_dry_tau0.03_80kmh"}
    meta = doc["realtime"]
    assert meta["stopped_by"] == "SIGINT"
    assert meta["cases_not_run"] == ["fblpid_icy_tau0.03_20kmh"]
    assert [c["key"] for c in meta["cases"]] == ["fbl_dry_tau0.03_80kmh"]
    defs = json.loads(schema_path("study").read_text(encoding="utf-8"))["$defs"]
    schema = {"$schema": SCHEMA_DIALECT, "$defs": defs, "$ref": "#/$defs/RealtimeMeta"}
    jsonschema.Draft202012Validator(schema).validate(meta)
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "**Stopped by SIGINT** before its last case" in report
    assert "fblpid_icy_tau0.03_20kmh" in report


#: brake-study whose second case (the icy one) gives no measurement, as a case whose stops the
#: plant's logs and results do not pair does.
_SECOND_CASE_FAILS = """
import sys
from tools.study import realtime
measured = realtime.real_rows
def real_rows(run, interface, codec):
    if run.case.road == "icy":
        raise realtime.RealtimeError("case fblpid_icy: no stop found")
    return measured(run, interface, codec)
realtime.real_rows = real_rows
from tools.study.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_case_that_gives_no_measurement_keeps_the_cases_that_finished(tmp_path: Path) -> None:
    """The second case fails (no stop found): the first case's measurement is written with its
    twin, results.json and the report say an error ended the run and which cases did not run,
    and the study ends with the error's line and exit code 1 (before, the finished case was
    lost with it)."""
    out = tmp_path / "study"
    args = [PY, "-c", _SECOND_CASE_FAILS, "--realtime", "-i", "udp_multicast", "-c",
            "239.74.163.2", "--out", str(out), "--cases", CASES, "--stops", "1"]  # fmt: skip
    with private_netns("rterror") as ns:
        proc = ns.popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _stdout, stderr = proc.communicate(timeout=100)
    assert proc.returncode == 1, stderr
    assert "error: case fblpid_icy: no stop found during case 2; writing the 1 case(s)" in stderr
    assert stderr.strip().splitlines()[-1] == "brake-study: error: case fblpid_icy: no stop found"
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    rows = [r for r in doc["runs"] if r["group"] in ("realtime", "realtime-sim")]
    assert {r["case"] for r in rows} == {"fbl_dry_tau0.03_80kmh"}
    meta = doc["realtime"]
    assert (meta["stopped_by"], meta["error"]) == ("error", "case fblpid_icy: no stop found")
    assert meta["cases_not_run"] == ["fblpid_icy_tau0.03_20kmh"]
    defs = json.loads(schema_path("study").read_text(encoding="utf-8"))["$defs"]
    schema = {"$schema": SCHEMA_DIALECT, "$defs": defs, "$ref": "#/$defs/RealtimeMeta"}
    jsonschema.Draft202012Validator(schema).validate(meta)
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "**Stopped by an error (case fblpid_icy: no stop found)** before its last" in report


def test_another_senders_plant_state_is_counted_not_taken_for_the_stop(tmp_path: Path) -> None:
    """A device sending PLANT_STATE every 10 ms (1500 Nm, Distance cycling 1.00-1.49 m) on the
    bus: the stop's row is the plant's own (its torque, its WHEEL_SPEED), the other sender's
    frames are counted in the case's results, a warning line and the report. (It became
    "stop 1" before: peak and mean torque 1500 Nm, about 26 gaps measured.)"""
    out = tmp_path / "study"
    args = [PY, "-m", "tools.study.cli", "--realtime", "-i", "udp_multicast", "-c", "239.74.163.2",
            "--out", str(out), "--cases", "fbl:dry", "--stops", "1"]  # fmt: skip
    spoof = [PY, "-m", "tests.process.plant_state_spoofer", "239.74.163.2"]
    with private_netns("rtspoof") as ns:
        spoofer = ns.popen(spoof, cwd=ROOT, stdout=subprocess.PIPE, text=True)
        assert spoofer.stdout is not None
        assert spoofer.stdout.readline().strip() == "ready"
        try:
            proc = ns.popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
            _stdout, stderr = proc.communicate(timeout=100)
        finally:
            spoofer.send_signal(signal.SIGTERM)
            spoofer.communicate(timeout=10)
    assert proc.returncode == 0, stderr
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    (case,) = doc["realtime"]["cases"]
    assert case["foreign_frames"]["PLANT_STATE"] > 50, case["foreign_frames"]
    warnings = [line for line in stderr.splitlines() if "warning:" in line]
    assert len(warnings) == 1 and "PLANT_STATE" in warnings[0], stderr
    assert "**Another sender:**" in (out / "report.md").read_text(encoding="utf-8")
    (real,) = [r for r in doc["runs"] if r["group"] == "realtime"]
    assert real["stop"] == 1 and real["stopped"]
    assert real["peak_torque_nm"] < 1400 and real["mean_torque_nm"] < 1400
    assert real["measured_timing"]["ws_sent"]["gaps"] > 100
