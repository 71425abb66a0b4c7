"""Frames on the plant's (or the ECU's) own ids that its log received: another sender's.

A device on the bus sending PLANT_STATE (or WHEEL_SPEED, ...) used to become the stop's
trace: ``stop_windows`` took every PLANT_STATE of the plant's log, received ones too, and
``real_rows`` paired windows with the plant's stop results by position, so a spoofed first
window became "stop 1". Now only the plant's own transmitted frames make its trace and timing;
the others are counted (``foreign_frames``) and, received by the other node, matched to no
frame the sender logged (so never in the receive-side timing or the commands); and a window
count that differs from the plant's stop results is an error that names both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from tests.helpers.loop_logs import LoopDelays, add_sample, wheel_speed
from tools.common.records import Absent
from tools.common.stop import Stop
from tools.study import realtime as study_realtime
from tools.study import realtime_twin, report_realtime
from tools.study.realtime_timing import (
    RealtimeError,
    Record,
    foreign_frames,
    own_messages,
    stop_windows,
)

MS = 1_000_000
T = 10 * MS
BASE_NS = 1_000 * 1_000_000_000
N = 60  # PLANT_STATE frames of the plant's one stop
DELAYS = LoopDelays(MS // 2, MS // 5, MS // 10)


def _state(codec: Codec, torque_nm: float, distance_m: float, speed_m_s: float) -> Frame:
    return codec.encode("PLANT_STATE", {"TrueSlip": 0.1, "BrakeTorque": torque_nm,
                                        "Distance": distance_m, "RoadMu": 0.85,
                                        "TrueVehicleSpeed": speed_m_s})  # fmt: skip


def _rec(t_ns: int, frame: Frame, is_rx: bool, codec: Codec) -> Record:
    name = codec.message_name(frame.arbitration_id)
    assert name is not None
    return Record(t_ns, name, is_rx, frame.data)


def _logs(codec: Codec, spoofed: bool) -> tuple[list[Record], list[Record]]:
    """The plant's one stop (N PLANT_STATE sent with their WHEEL_SPEED, answered); with
    ``spoofed`` another sender's PLANT_STATE (1500 Nm, Distance cycling 1.00-1.49) and
    WHEEL_SPEED every 10 ms from 1 s before the stop to its end."""
    plant_e: list[tuple[int, Frame, bool]] = []
    ecu_e: list[tuple[int, Frame, bool]] = []
    for k in range(N):
        t = BASE_NS + k * T
        speed = 22.0 - 0.3 * k
        add_sample(plant_e, ecu_e, codec, t, wheel_speed(codec, k, speed / 0.3, speed), k, DELAYS)
        plant_e.append((t + 1, _state(codec, 1000.0, 0.2 * k, speed), False))
    if spoofed:  # on a broadcast bus both nodes receive every frame of the other sender
        for j in range(N + 100):
            t = BASE_NS - 1_000 * MS + j * T + 3 * MS
            cmd = {"PressureCmd": 150.0, "AbsActive": 1, "PressureCmdInvalid": 0}
            for frame in (_state(codec, 1500.0, 1.0 + 0.01 * (j % 50), 20.0),
                          wheel_speed(codec, j % 15, 3.0, 20.0),
                          codec.encode("BRAKE_PRESSURE_CMD", cmd, j % 15)):  # fmt: skip
                plant_e.append((t, frame, True))
                ecu_e.append((t, frame, True))
    key = lambda e: e[0]  # noqa: E731
    plant = [_rec(t, f, rx, codec) for t, f, rx in sorted(plant_e, key=key)]
    ecu = [_rec(t, f, rx, codec) for t, f, rx in sorted(ecu_e, key=key)]
    return plant, ecu


def _run(results: dict[str, Any]) -> study_realtime.RealRun:
    case = Stop(controller="fbl", road="dry", speed_kmh=80.0)
    return study_realtime.RealRun(case, Path("plant.log"), Path("ecu.log"), results, 0, 143, 1.0)


ONE_STOP = {"stops": [{"completed": True, "stopping_distance_m": 11.8, "stop_time_s": 0.6}]}


def _rows(monkeypatch: pytest.MonkeyPatch, spoofed: bool, results: dict[str, Any]) -> Any:
    codec = Codec()
    plant, ecu = _logs(codec, spoofed)
    logs = {"plant.log": plant, "ecu.log": ecu}
    monkeypatch.setattr(study_realtime, "read_records", lambda path, _codec: logs[str(path)])
    return study_realtime.real_rows(_run(results), "udp_multicast", codec)


def test_stop_windows_take_the_plants_own_plant_state_only() -> None:
    codec = Codec()
    plant, _ = _logs(codec, spoofed=True)
    windows = stop_windows(plant, codec)
    assert [len(w) for w in windows] == [N]
    assert not any(r.is_rx for w in windows for r in w)


def test_the_plants_and_the_ecus_own_messages_are_the_dbcs() -> None:
    codec = Codec()
    assert {"PLANT_STATE", "WHEEL_SPEED", "BRAKE_DEMAND"} <= own_messages(codec, "PLANT")
    assert "BRAKE_PRESSURE_CMD" not in own_messages(codec, "PLANT")
    assert {"BRAKE_PRESSURE_CMD", "ECU_STATUS"} <= own_messages(codec, "ECU")


def test_another_senders_frames_are_counted_and_never_used(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clean = _rows(monkeypatch, False, ONE_STOP)
    spoofed = _rows(monkeypatch, True, ONE_STOP)
    assert clean.foreign == {}
    assert spoofed.foreign == {"BRAKE_PRESSURE_CMD": N + 100, "PLANT_STATE": N + 100,
                               "WHEEL_SPEED": N + 100}  # fmt: skip
    (row_clean,), (row_spoofed,) = clean.rows, spoofed.rows
    assert row_spoofed.to_json() == row_clean.to_json()
    assert row_clean.metrics.metrics.peak_torque_nm < 1100  # the plant's own 1000 Nm, not 1500
    assert row_clean.measured_timing.ws_sent.gaps == N - 1


def test_foreign_frames_count_received_frames_on_own_ids() -> None:
    codec = Codec()
    plant, ecu = _logs(codec, spoofed=True)
    assert foreign_frames(plant, own_messages(codec, "PLANT")) == {
        "PLANT_STATE": N + 100, "WHEEL_SPEED": N + 100}  # fmt: skip
    assert foreign_frames(ecu, own_messages(codec, "ECU")) == {"BRAKE_PRESSURE_CMD": N + 100}


def test_windows_and_stop_results_that_differ_in_number_are_an_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    two = {"stops": ONE_STOP["stops"] * 2}
    with pytest.raises(RealtimeError, match=r"1 stop\(s\) in its PLANT_STATE frames, 2 in"):
        _rows(monkeypatch, False, two)


def test_the_report_and_stderr_name_the_foreign_frames() -> None:
    lines = report_realtime.foreign_lines({"fbl_dry": {"PLANT_STATE": 266}, "icy": {}})
    text = "\n".join(lines)
    assert "fbl_dry" in text and "266 PLANT_STATE" in text and "icy" not in text
    assert report_realtime.foreign_lines({"icy": {}}) == []


def test_the_twins_plant_state_metrics_come_from_its_own_log(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The simulated bus's log holds its two nodes' frames alone, read as sent: the twin's
    PLANT_STATE makes its stop (the windows take sent frames only)."""
    made = _rows(monkeypatch, False, ONE_STOP)
    codec = Codec()
    case = Stop(controller="fbl", road="dry", speed_kmh=80.0)
    twin = realtime_twin.twin_run(case, made.pooled, "udp_multicast", 1, tmp_path, codec)
    assert not isinstance(twin.plant_state_metrics, Absent)
    assert twin.plant_state_metrics.metrics.peak_torque_nm > 0
