"""SecOC in simulated time changes no physical result: the same stop, field by field.

SecOC only fills bytes 4-7 of two 8-byte frames and every genuine frame verifies, so the nodes
compute exactly what they compute without it. The one thing those bytes change is their own
time on the wire: the simulated bus counts each frame's real bits, and bit stuffing depends on
the payload (zeros without a key, MAC bytes with one), a few bits (2 µs each at 500 kbit/s)
per frame. So:

- with the frame duration made independent of the payload (the worst-case bit count for every
  frame), each trace sample, command and stopping distance is *exactly* the one without SecOC;
- with the real bit count, the stop differs only by what those microseconds of arrival time
  do to an event-triggered controller: under 1 cm of stopping distance (measured 0.2 mm on a
  67 m icy stop).

A run with loss, duplicates and a content fault checks that the rejections SecOC adds (a
duplicate is now an auth failure) change nothing either.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import vbus.sim
from dbc.frame import Frame
from tools.campaign.cases import Case, Perturbation, RunRecord, run_sim, with_secoc
from tools.common import presets
from tools.common.runs import run_can
from tools.common.stop import RunSpec, Stop
from vbus.frame_time import max_stuff_bits, unstuffed_bits

pytestmark = pytest.mark.slow


@pytest.fixture
def payload_independent_bus(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every frame takes its worst-case bit count, whatever its payload."""

    def worst_case_bits(frame: Frame) -> int:
        n = len(frame.data)
        return unstuffed_bits(n, frame.is_extended_id) + max_stuff_bits(n, frame.is_extended_id)

    monkeypatch.setattr(vbus.sim, "count_frame_bits", worst_case_bits)


@pytest.mark.usefixtures("payload_independent_bus")
@pytest.mark.parametrize("timing", ["can-10ms", "can-10ms-loss5", "can-10ms-load50"])
def test_study_run_is_identical_with_and_without_secoc(timing: str) -> None:
    stop = Stop(road="dry", controller="fblpid", tau_s=0.03)
    spec = RunSpec("core", "default-fblpid", stop, presets.ALL_TIMINGS[timing])
    secured = dataclasses.replace(spec, stop=dataclasses.replace(stop, secoc=True))
    plain_run = run_can(spec, stop.car(), 7, None)
    secured_run = run_can(secured, secured.stop.car(), 7, None)
    states, cmd_t, cmd_nm, frames = plain_run
    s_states, s_cmd_t, s_cmd_nm, s_frames = secured_run
    assert len(states) > 1000
    assert s_states == states  # every field of every 1 ms state, exactly
    assert (s_cmd_t, s_cmd_nm) == (cmd_t, cmd_nm)
    assert s_frames.pop("auth_rejected") == 0
    assert s_frames == frames


def _jitter_runs() -> tuple[object, object]:
    scenario = Stop(road="icy", speed_kmh=60.0, controller="fbl", friction="nominal")
    perturbation = Perturbation(
        period_ms=10.0, jitter_ms=1.0, loss=0.03, duplicate=0.05, fault="crc", fault_rate=0.5
    )
    case = Case("x", scenario, perturbation, 11)
    (secured,) = with_secoc([case])
    return run_sim(case), run_sim(secured)


@pytest.mark.usefixtures("payload_independent_bus")
def test_jitter_case_is_identical_with_and_without_secoc() -> None:
    plain, auth = _jitter_runs()
    assert isinstance(plain, RunRecord) and isinstance(auth, RunRecord)
    assert plain.stopped and auth.stopped
    assert auth.stopping_distance_m == plain.stopping_distance_m
    for name in ("t_s", "v_m_s", "slip", "applied_bar", "driver_bar"):
        assert np.array_equal(getattr(auth, name), getattr(plain, name)), name
    assert auth.dropped_inputs == plain.dropped_inputs > 0
    # Duplicates of BRAKE_DEMAND are auth rejections with SecOC, repeated ones without:
    # counted alike.
    assert auth.ecu_rejected == plain.ecu_rejected > 0
    assert (auth.bus_utilisation, auth.ecu_final_state) == (
        plain.bus_utilisation,
        plain.ecu_final_state,
    )


def test_with_real_bit_stuffing_only_the_wire_time_differs() -> None:
    plain, auth = _jitter_runs()
    assert isinstance(plain, RunRecord) and isinstance(auth, RunRecord)
    assert plain.stopping_distance_m is not None and auth.stopping_distance_m is not None
    assert abs(auth.stopping_distance_m - plain.stopping_distance_m) < 0.01
    assert auth.ecu_rejected == plain.ecu_rejected
    assert auth.dropped_inputs == plain.dropped_inputs
