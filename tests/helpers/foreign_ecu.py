"""A device under test in simulated time: our ECU node with what it outputs rewritten, judged by
the jitter suite exactly as :func:`tools.campaign.cases.run_sim` wires it (the case's plant
behind the suite's injector)."""

from __future__ import annotations

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.node import EcuNode
from tools.campaign.cases import Case, ecu_config, make_plant, record
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.inject import FaultInjector
from tools.campaign.records import JitterRow
from tools.campaign.trace import BoundedTrace
from tools.common.runs import run_stop, stop_simulation


class RewritingEcu(EcuNode):
    """Our ECU for ``case``, every frame it outputs (tick or answer) passed through
    :meth:`rewritten` (a subclass says what is wrong about the device)."""

    def __init__(self, case: Case, codec: Codec) -> None:
        super().__init__(ecu_config(case), codec=codec)

    def rewritten(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        """The frames the device sends at ``now_ns`` instead of ``frames`` (unchanged here)."""
        return frames

    def on_tick(self, now_ns: int) -> list[Frame]:
        return self.rewritten(super().on_tick(now_ns), now_ns)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return self.rewritten(super().on_frame(frame, now_ns), now_ns)


def judge(case: Case, ecu: EcuNode, codec: Codec) -> tuple[JitterRow, FaultInjector]:
    """``case`` run against ``ecu`` and judged by the default criteria (run_sim's wiring with
    another ECU node), and the injector that recorded it."""
    samples = BoundedTrace(limit=None)  # as run_sim keeps it
    plant = make_plant(case, codec, samples)
    injector = FaultInjector(plant, codec, case.perturbation.content_fault(), seed=case.seed)
    sim = stop_simulation(case.perturbation.timing_profile(case.seed), codec, injector, ecu)
    run_stop(sim, plant)
    return evaluate(case, record(plant, injector, samples), Criteria()), injector
