"""The simulated-time reference of a wall-clock run: the same flags, the same nodes, no host.

The flags are parsed by the two CLIs' own parsers and turned into node configurations by their
own functions, so "the same settings" is true by construction; only the runner differs
(:class:`vbus.sim.Simulation` on the ``ideal`` timing preset: 500 kbit/s frame durations, no
jitter, no loss).
"""

from __future__ import annotations

from collections.abc import Sequence

from dbc.codec import Codec
from ecu.node import EcuNode
from plant.node import PlantNode
from tools.nodes import ecu_cli, plant_cli
from vbus.presets import preset
from vbus.sim import Simulation


def simulated_stop_m(plant_argv: Sequence[str], ecu_argv: Sequence[str]) -> float:
    """Stopping distance [m] of one stop with these CLI flags, in simulated time."""
    plant_args = plant_cli.build_parser().parse_args(list(plant_argv))
    ecu_args = ecu_cli.build_parser().parse_args(list(ecu_argv))
    codec = Codec()
    plant = PlantNode(plant_cli.plant_config(plant_args), codec=codec)
    ecu = EcuNode(ecu_cli.ecu_config(ecu_args), codec=codec)
    sim = Simulation(preset("ideal"), message_name=codec.message_name)
    sim.add_node("plant", plant)
    sim.add_node("ecu", ecu)
    sim.run(until_ns=120_000_000_000, stop=lambda: plant.finished)
    assert plant.stopping_distance_m is not None, "the simulated stop did not complete"
    return plant.stopping_distance_m
