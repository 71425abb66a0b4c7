"""The shared case type: what a stop builds from its fields, and what it refuses."""

from __future__ import annotations

import pytest

from plant.limits import min_stopping_distance_m
from plant.params import VehicleParams
from plant.vehicle import STOP_SPEED_M_S
from tools.common.presets import ACTUATOR_TAU, DEFAULT_KAPPA, DEFAULT_LAMBDA0, ROADS, VARIANTS
from tools.common.stop import Stop


def test_a_slip_controller_gets_kappa_and_friction_and_a_baseline_does_not() -> None:
    fbl = Stop(road="icy", controller="fbl", friction="estimated", options={"slip_model": "x"})
    assert fbl.controller_options() == {
        "mu0": ROADS["icy"][0],
        "lambda0": DEFAULT_LAMBDA0,
        "kappa_per_s": DEFAULT_KAPPA,
        "friction": "estimated",
        "slip_model": "x",
    }
    assert Stop(controller="pi").controller_options() == {"mu0": 0.85, "lambda0": DEFAULT_LAMBDA0}


def test_every_study_variant_makes_its_controller() -> None:
    for variant, fields in VARIANTS.items():
        stop = Stop(**fields)
        assert stop.make_controller() is not None, variant
        # The options a row records are the variant's own, friction included.
        expected = dict(fields.get("options", {}))
        if "friction" in fields:
            expected["friction"] = fields["friction"]
        assert stop.tuned_options() == expected, variant


def test_a_changing_road_changes_halfway_through_the_dry_stop_unless_told() -> None:
    stop = Stop(road="dry-ice", speed_kmh=50.0)
    half = 0.5 * min_stopping_distance_m(0.85, VehicleParams(), 50.0 / 3.6, STOP_SPEED_M_S)
    assert stop.change_at_m == half
    assert Stop(road="dry-ice", change_m=15.0).change_at_m == 15.0
    assert Stop(road="dry", change_m=15.0).change_at_m is None
    road = Stop(road="dry-ice", change_m=15.0).road_model()
    assert road.friction(0.0, 14.9).peak_mu == 0.85
    assert road.friction(0.0, 15.0).peak_mu == 0.2


def test_actuator_names_and_key_parts() -> None:
    assert Stop().actuator == "fast"
    assert Stop(tau_s=ACTUATOR_TAU["table2"]).actuator == "table2"
    assert Stop(tau_s=0.1).actuator == "tau0.1"
    assert Stop(tau_s=0.1).car().actuator.time_constant_s == 0.1
    stop = Stop(road="icy", speed_kmh=40.0, controller=None, friction=None)
    assert stop.key_part("controller", "road", "tau", "speed") == "bus_icy_tau0.03_40kmh"


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"road": "gravel"}, "unknown road"),
        ({"speed_kmh": 4.0}, "speed_kmh"),
        ({"tau_s": 0.0}, "tau_s"),
        ({"controller": None}, "friction is the ECU's"),
        ({"friction": "guessed"}, "friction must be"),
        ({"hydraulics_authority": "boost"}, "unknown hydraulics"),
        ({"change_m": -1.0}, "change_m"),
        ({"options": {"friction": "estimated"}}, "set by the stop's own fields"),
    ],
)
def test_a_bad_stop_is_refused_in_one_line(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Stop(**fields)  # type: ignore[arg-type]


def test_a_stop_not_ours_has_no_controller_to_make() -> None:
    with pytest.raises(ValueError, match="not ours"):
        Stop(controller=None, friction=None).make_controller()
