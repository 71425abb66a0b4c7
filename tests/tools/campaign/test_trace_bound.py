"""The plant's trace on the bus target is bounded: a peer flooding consistent
``BRAKE_PRESSURE_CMD`` frames (no SecOC: anyone can make them) adds a sample per frame, and past
:data:`tools.campaign.trace.TRACE_SAMPLES_MAX` a sample is counted, not kept; a genuine case is
far below the bound and judged exactly as on the unbounded list."""

from __future__ import annotations

import pytest

import tools.campaign.cases as cases
from dbc.codec import Codec
from dbc.frame import Frame
from plant.node import TraceSample
from tools.campaign.cases import make_plant, run_sim
from tools.campaign.criteria import evaluate, load_criteria
from tools.campaign.inject import FaultInjector
from tools.campaign.trace import TRACE_SAMPLES_MAX, BoundedTrace
from tools.jitter import cli as jitter

CODEC = Codec()
DEFAULT = ["--roads", "dry", "--speeds", "100", "--periods", "10", "--jitters", "0"]


def _case(*argv: str) -> cases.Case:
    (case,) = jitter.build_cases(jitter.build_parser().parse_args([*DEFAULT, *argv]))
    assert isinstance(case, cases.Case)
    return case


def _forged(counter: int) -> Frame:
    signals = {"PressureCmd": 0.0, "AbsActive": 1, "PressureCmdInvalid": 0}
    return CODEC.encode("BRAKE_PRESSURE_CMD", signals, counter)


def test_a_command_flood_past_the_bound_is_counted_not_kept() -> None:
    limit = 2_000
    trace = BoundedTrace(limit)
    case = _case("--faults", "", "--target", "bus")
    plant = make_plant(case, CODEC, trace)
    injector = FaultInjector(plant, CODEC, max_delta_counter=plant.config.max_delta_counter)
    flood = 5 * limit
    for k in range(flood):  # 100 µs apart, each one taken: a sample per command
        injector.on_frame(_forged(k), 100_000 * (k + 1))
    assert plant.commands_accepted == flood
    assert len(trace) == limit and trace.nbytes == limit * 4 * 8
    assert trace.beyond_limit >= flood - limit  # the flood's samples, and the steps between
    rec = cases.record(plant, injector, trace)
    assert len(rec.t_s) == limit and rec.t_s[-1] < flood * 100e-6


def test_a_genuine_default_case_is_judged_as_with_the_whole_trace(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    case = _case("--faults", "", "--controller", "fblpid")
    whole = run_sim(case)  # the simulated target keeps the whole trace
    # A 30 s stop at this rate (the longest the plant runs) is far below the bus's bound.
    assert len(whole.t_s) / whole.t_s[-1] * 30.0 < TRACE_SAMPLES_MAX / 4
    traces: list[BoundedTrace] = []

    def bounded(limit: int | None) -> BoundedTrace:
        traces.append(BoundedTrace(TRACE_SAMPLES_MAX))  # the bus target's bound
        return traces[-1]

    monkeypatch.setattr(cases, "BoundedTrace", bounded)
    kept = run_sim(case)
    (trace,) = traces
    assert trace.beyond_limit == 0
    arrays = ("t_s", "v_m_s", "slip", "applied_bar", "driver_bar")
    for name in arrays:
        assert (getattr(kept, name) == getattr(whole, name)).all(), name
    criteria = load_criteria(None)
    assert evaluate(case, kept, criteria) == evaluate(case, whole, criteria)


def test_an_unbounded_trace_keeps_every_sample_as_four_floats() -> None:
    trace = BoundedTrace(limit=None)
    samples = [TraceSample(0.001 * k, 20.0 - k, 1.0, 0.01 * k, 5.0, 0.1, None) for k in range(5000)]
    for sample in samples:
        trace.append(sample)
    assert len(trace) == len(samples) and trace.beyond_limit == 0
    assert trace.nbytes == len(samples) * 4 * 8
    expected = [(s.t_s, s.v_m_s, s.slip, s.applied_pressure_bar) for s in samples]
    assert trace.columns().tolist() == [list(row) for row in expected]
    assert BoundedTrace(limit=None).columns().shape == (0, 4)
    with pytest.raises(ValueError, match="limit"):
        BoundedTrace(-1)
