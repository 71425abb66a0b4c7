"""The plant's trace on the bus target is bounded: a peer flooding consistent
``BRAKE_PRESSURE_CMD`` frames (no SecOC: anyone can make them) adds a sample per frame, and past
:data:`tools.campaign.trace.TRACE_SAMPLES_MAX` a sample is counted, not kept; a genuine case is
far below the bound and judged exactly as on the unbounded list."""

from __future__ import annotations

import dataclasses

import pytest

import tools.campaign.cases as cases
from dbc.codec import Codec
from dbc.frame import Frame
from plant.node import PlantNode, TraceSample
from tools.campaign.cases import RunRecord, make_plant, run_sim
from tools.campaign.criteria import evaluate, load_criteria
from tools.campaign.inject import FaultInjector
from tools.campaign.trace import TRACE_SAMPLES_MAX, BoundedTrace, columns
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


def test_a_genuine_default_case_is_judged_as_on_the_whole_list(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    case = _case("--faults", "", "--controller", "fblpid")
    seen: list[list[TraceSample]] = []
    record = cases.record

    def keep(plant: PlantNode, injector: FaultInjector, samples: list[TraceSample]) -> RunRecord:
        seen.append(list(samples))
        return record(plant, injector, samples)

    monkeypatch.setattr(cases, "record", keep)
    rec = run_sim(case)
    (samples,) = seen
    # A 30 s stop at this rate (the longest the plant runs) is far below the bound.
    assert len(samples) / rec.t_s[-1] * 30.0 < TRACE_SAMPLES_MAX / 4
    bounded = BoundedTrace()
    for sample in samples:
        bounded.append(sample)
    assert bounded.beyond_limit == 0
    assert (bounded.columns() == columns(samples)).all()
    plant = rec.injector.plant
    assert isinstance(plant, PlantNode)
    kept = record(plant, rec.injector, bounded)
    arrays = ("t_s", "v_m_s", "slip", "applied_bar", "driver_bar")
    again = dataclasses.replace(rec, **{name: getattr(kept, name) for name in arrays})
    criteria = load_criteria(None)
    assert evaluate(case, again, criteria) == evaluate(case, rec, criteria)
