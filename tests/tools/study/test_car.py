"""The "A real car" section: its matrix, the mismatch settings, the verdict, a small study."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ecu.control import make_controller
from plant.tyre import BURCKHARDT_SURFACES, Burckhardt, PaperFriction
from tests.helpers.results_docs import check_output
from tools.common import presets
from tools.common.presets import ConfigError, EcuMismatch, friction_of
from tools.common.records import RecordError, load
from tools.common.runs import spec_configs
from tools.common.stop import RunSpec, Stop
from tools.study import car, car_verdict, matrix, report_car
from tools.study import cli as study
from tools.study.car_records import CarReplica, CarRow, CarSection
from tools.study.records import StudyResults
from tools.study.rows import execute as core_execute


def _cell(cells: list[car.Cell], conf: str, variant: str, road: str) -> car.Cell:
    return next(
        c for c in cells if (c.configuration.name, c.variant, c.road) == (conf, variant, road)
    )


# --- the matrix ---------------------------------------------------------------------------


def test_matrix_has_every_controller_road_and_available_configuration() -> None:
    cells = car.build_cells(car.CarConfig())
    confs = car.configurations()
    available = [f.name for f in car.all_factors() if f.available]
    expected = ["ideal", *available] + (["all"] if confs[-1].name == "all" else [])
    assert [c.name for c in confs] == expected
    assert len(cells) == len(confs) * len(car.ROADS_COMPARED) * len(car.CONTROLLERS)
    for c in cells:
        assert c.spec.group == car.GROUP
        assert c.spec.timing.name == car.TIMING and c.spec.timing.on_bus
        assert c.spec.stop.tau_s == presets.ActuatorParams.fast().time_constant_s
        variant = presets.VARIANTS[c.variant]
        assert c.spec.stop.controller == variant["controller"]
        options = {k: v for k, v in c.spec.stop.options.items() if k != "calibration"}
        assert options == variant.get("options", {})
    ideal = [c.spec.stop for c in cells if c.configuration.name == "ideal"]
    assert all(s.tyre == "paper" and s.ecu_mismatch == EcuMismatch() for s in ideal)
    assert all(s.real_car_suffix == "" for s in ideal)
    assert {c.variant for c in cells} == {v for v, _ in car.CONTROLLERS}
    assert {c.road for c in cells} == {"dry", "icy", "dry-ice"}


def test_each_mismatch_case_sets_its_own_field() -> None:
    cells = car.build_cells(car.CarConfig())
    assert _cell(cells, "tyre", "default-fbl", "icy").spec.stop.tyre == "burckhardt"
    # the ECU believes the other surface: ice on dry, dry on ice, ice on dry->ice
    mu = {
        road: _cell(cells, "mu0", "rule", road).spec.stop.ecu_mismatch.mu0
        for road in ("dry", "icy", "dry-ice")
    }
    assert mu == {"dry": 0.2, "icy": 0.85, "dry-ice": 0.2}
    kb = _cell(cells, "kb-25", "pi", "dry").spec.stop
    assert kb.ecu_mismatch == EcuMismatch(gain_factor=0.75) and kb.tyre == "paper"
    assert _cell(cells, "r+3", "default-fblpid", "dry").spec.stop.ecu_mismatch.radius_factor == 1.03
    assert _cell(cells, "m-10", "default-fblpid", "dry").spec.stop.ecu_mismatch.mass_factor == 0.9
    sensed = _cell(cells, "sensor", "rule", "icy").spec.stop
    assert (sensed.wheel_sensor, sensed.vehicle_speed, sensed.hydraulics) == (
        "tone-wheel",
        "measured",
        "lag",
    )
    both = _cell(cells, "all", "rule", "icy").spec.stop
    assert (both.wheel_sensor, both.vehicle_speed, both.hydraulics, both.tyre) == (
        "tone-wheel",
        "estimated",
        "valves",
        "burckhardt",
    )
    assert both.ecu_mismatch == EcuMismatch()
    # no two cells share a run, but "all" of a single available factor shares that factor's
    keys = [c.spec.key for c in cells if c.configuration.name != "all"]
    assert len(set(keys)) == len(keys)
    parts = next(c for c in car.configurations() if c.name == "all").parts
    if len(parts) == 1:
        assert (
            _cell(cells, "all", "pi", "icy").spec == _cell(cells, parts[0].name, "pi", "icy").spec
        )


def test_a_factor_drops_in_when_the_run_builder_has_its_fields(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    missing = car.Factor("sensor", "sensor", "x", lambda road: {"no_such": 1}, ("no_such",))
    assert not missing.available
    # A sensing factor the builder can set (a stand-in setting κ) is run, and two
    # combinable factors make an "all" that sets both.
    present = car.Factor("sensor", "sensor", "stand-in", lambda road: {"kappa": 20.0}, ("kappa",))
    monkeypatch.setattr(car, "SENSOR_FACTORS", (present, missing))
    confs = car.configurations()
    assert [c.name for c in confs][:3] == ["ideal", "sensor", "tyre"] and confs[-1].name == "all"
    assert confs[-1].settings("dry") == {"kappa": 20.0, "tyre": "burckhardt"}
    assert [f.name for f in car.unavailable()] == ["sensor"]
    only = car.configurations(["kb+25"])
    assert [c.name for c in only] == ["ideal", "kb+25"]  # no "all" without a factor of it
    assert [c.name for c in car.configurations(["tyre"])] == ["ideal", "tyre", "all"]


def test_section_config_errors() -> None:
    assert car.car_config(None, quick=True) == car.QUICK
    assert car.car_config(None, quick=False).replicas == car.REPLICAS
    assert car.QUICK.replicas == car.QUICK_REPLICAS < car.REPLICAS
    assert car.car_config({"replicas": 1}, quick=True) == dataclasses.replace(car.QUICK, replicas=1)
    assert car.car_config({"replicas": 7}, quick=False).replicas == 7
    got = car.car_config({"roads": ["icy"], "factors": ["mu0"]}, quick=False)
    assert (
        got.roads == ("icy",)
        and got.factors == ("mu0",)
        and got.variants == car.CarConfig().variants
    )
    for bad, message in (
        ({"road": ["dry"]}, "unknown key"),
        ({"roads": ["mars"]}, "unknown 'mars'"),
        ({"factors": "tyre"}, "list of names"),
        ([1], "expected a table"),
        ({"replicas": 0}, "replicas: expected an integer from 1"),
        ({"replicas": -2}, "replicas: expected an integer from 1"),
        ({"replicas": car.MAX_REPLICAS + 1}, "replicas: expected an integer from 1"),
        ({"replicas": 2.0}, "replicas: expected an integer"),
        ({"replicas": True}, "replicas: expected an integer"),
        ({"replicas": "3"}, "replicas: expected an integer"),
    ):
        with pytest.raises(ConfigError, match=message):
            car.car_config(bad, quick=False)  # type: ignore[arg-type]


# --- the mismatch settings ----------------------------------------------------------------


def _base(variant: str = "default-fblpid", road: str = "dry") -> RunSpec:
    return car.base_spec(variant, road)


@pytest.mark.parametrize("variant", [v for v, _ in car.CONTROLLERS])
def test_mismatch_changes_the_ecu_model_and_not_the_plant(variant: str) -> None:
    base = _base(variant)
    mismatch = EcuMismatch(mu0=0.2, gain_factor=1.25, radius_factor=0.97, mass_factor=1.1)
    spec = dataclasses.replace(base, stop=dataclasses.replace(base.stop, ecu_mismatch=mismatch))
    for options in (
        spec.stop.controller_options(),
        spec_configs(spec, spec.stop.car())[1].controller_options,
    ):
        model = make_controller(str(spec.stop.controller), **options).model  # type: ignore[attr-defined]
        nominal = base.stop.make_controller().model  # type: ignore[attr-defined]
        assert model.mu0 == 0.2 and nominal.mu0 == 0.85
        assert model.gain_nm_per_bar == pytest.approx(1.25 * nominal.gain_nm_per_bar)
        assert model.wheel_radius_m == pytest.approx(0.97 * nominal.wheel_radius_m)
        assert model.mass_kg == pytest.approx(1.1 * nominal.mass_kg)
        assert model.wheel_inertia_kg_m2 == nominal.wheel_inertia_kg_m2
    plant, ideal = spec.stop.car(), base.stop.car()
    assert (plant.vehicle, plant.actuator, plant.road) == (
        ideal.vehicle,
        ideal.actuator,
        ideal.road,
    )
    bus_plant = spec_configs(spec, plant)[0]
    assert (bus_plant.vehicle, bus_plant.actuator) == (ideal.vehicle, ideal.actuator)


def test_burckhardt_changes_the_plant_and_not_the_ecu() -> None:
    base = _base(road="dry-ice")
    spec = dataclasses.replace(base, stop=dataclasses.replace(base.stop, tyre="burckhardt"))
    assert spec.stop.controller_options() == base.stop.controller_options()
    assert spec_configs(spec, spec.stop.car())[1] == spec_configs(base, base.stop.car())[1]
    road = spec.stop.car().road
    dry, ice = road.friction(0.0, 0.0), road.friction(0.0, 20.0)
    assert isinstance(dry, Burckhardt) and isinstance(ice, Burckhardt)
    assert isinstance(base.stop.car().road.friction(0.0, 20.0), PaperFriction)
    assert road.starts == base.stop.car().road.starts


@pytest.mark.parametrize(("mu0", "shape"), list(presets.BURCKHARDT_SHAPES.items()))
def test_burckhardt_tyre_is_the_published_shape_at_the_paper_level(mu0: float, shape: str) -> None:
    model = friction_of(mu0, tyre="burckhardt")
    published = BURCKHARDT_SURFACES[shape]
    assert isinstance(model, Burckhardt)
    assert model.peak_mu == pytest.approx(mu0, rel=1e-12)
    assert (model.c2, model.c4) == (published.c2, published.c4)
    # the scaled curve is the published one times a constant, at every slip and speed
    for lam, v in ((0.05, 0.0), (0.2, 10.0), (1.0, 22.2)):
        assert model.mu(lam, v) == pytest.approx(mu0 / published.peak_mu * published.mu(lam, v))
        assert model.mu(lam, v) == pytest.approx(model.mu(lam, 0.0) * math.exp(-0.02 * lam * v))
    if shape == "dry_asphalt":  # the locked wheel keeps 0.65 of the peak (eq. 6: 0.385)
        assert model.mu(1.0, 0.0) / mu0 == pytest.approx(0.65, abs=0.005)


def test_unknown_tyre_or_level_is_an_error() -> None:
    with pytest.raises(ConfigError, match="unknown tyre"):
        friction_of(0.85, tyre="slick")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="no Burckhardt shape"):
        friction_of(0.5, tyre="burckhardt")
    with pytest.raises(ConfigError, match="gain_factor"):
        EcuMismatch(gain_factor=0.0)


def test_defaults_leave_the_runs_of_the_reproduction_as_they_were(tmp_path: Path) -> None:
    base = _base("default-fbl", "dry")
    assert base.key == "default-fbl_dry_tau0.03_can-10ms"
    # the ideal cell is the reproduction's core run: the same stop, to the last bit
    (core,) = [s for s in matrix.build_matrix(matrix.DEFAULT_CONFIG) if s.key == base.key]
    assert core.group == "core" and core.stop == base.stop and core.timing == base.timing
    ours = car.execute(car.Replica(base, index=0, count=1), 1, tmp_path)
    theirs, _ = core_execute(core, 1, tmp_path)
    m = theirs.metrics
    assert ours["stopping_distance_m"] == m.stopping_distance_m
    assert ours["limit_distance_m"] == pytest.approx(theirs.bounds.limit_distance_m, rel=1e-12)
    assert ours["lock_time_s"] == pytest.approx(m.lock_fraction * m.stopping_time_s)


# --- the verdict --------------------------------------------------------------------------


Ratios = float | tuple[float, ...]
"""A cell's distance ÷ limit: one run, or one per replica."""


def _row(conf: str, variant: str, road: str, ratio: Ratios) -> CarRow:
    ratios = (ratio,) if isinstance(ratio, float) else ratio
    replicas = [
        CarReplica(
            index=k,
            start_offset_ns=k * 10_000_000 // len(ratios),
            noise_seed_offset=k,
            stopped=True,
            stopping_distance_m=30.0 * r,
            limit_ratio=r,
            lock_time_s=0.0,
        )
        for k, r in enumerate(ratios)
    ]
    distances = [30.0 * r for r in ratios]
    return CarRow(
        configuration=conf,
        factor=conf if conf in ("ideal", "all") else "mismatch",
        variant=variant,
        controller=variant,
        road=road,
        key=f"{conf}-{variant}-{road}",
        stopped=True,
        stopping_distance_m=float(np.median(distances)),
        stopping_distance_min_m=min(distances),
        stopping_distance_max_m=max(distances),
        limit_distance_m=30.0,
        limit_ratio=float(np.median(ratios)),
        stopping_time_s=3.0,
        lock_time_s=0.0,
        chattering_rms_nm=1.0,
        chattering_fraction=0.01,
        chattering_tv_per_s=10.0,
        estimation_rms_m_s=None,
        estimation_worst_m_s=None,
        replicas=replicas,
    )


def _rows(table: dict[str, dict[str, tuple[Ratios, Ratios]]]) -> list[CarRow]:
    """{configuration: {road: (ratio(s) of FBL+PID, ratio(s) of FBL)}} as rows."""
    return [
        r
        for conf, per in table.items()
        for road, (pid, fbl) in per.items()
        for r in (_row(conf, "default-fblpid", road, pid), _row(conf, "default-fbl", road, fbl))
    ]


def test_verdict_advantage_survives_and_the_factor_that_erodes_it_most_decides() -> None:
    rows = _rows(
        {
            "ideal": {"dry": (1.0, 1.2), "icy": (1.0, 1.0)},  # +16.7 % on dry, even on icy
            "tyre": {"dry": (1.1, 1.2), "icy": (1.0, 1.0)},  # +8.3 %: erodes 8.3 points
            "kb-25": {"dry": (1.0, 1.15), "icy": (1.0, 1.0)},  # +13.0 %: erodes 3.6 points
            "all": {"dry": (1.1, 1.25), "icy": (1.1, 1.0)},
        }
    )
    (v,) = car_verdict.verdict(rows)
    assert (v.a, v.b) == ("default-fblpid", "default-fbl")
    assert v.ideal_roads == ["dry"] and v.survives == "yes" and v.survives_on == ["dry"]
    assert v.worse_on == ["icy"]  # even in the ideal car, 1 - 1.1/1.0 = -10 % with all
    assert v.gains["ideal"]["dry"] == pytest.approx(1.0 - 1.0 / 1.2)
    assert v.decisive == "tyre" and v.flips == {}
    assert v.erosion["tyre"] == pytest.approx((1 - 1 / 1.2) - (1 - 1.1 / 1.2))
    text = report_car.sentence(v, {"tyre": "Burckhardt"})
    assert "survives a real car**" in text and "**tyre** (Burckhardt)" in text
    assert "all factors make FBL+PID worse than FBL: icy -10.0 %" in text


def test_verdict_advantage_lost_names_the_factor_that_ends_it() -> None:
    rows = _rows(
        {
            "ideal": {"dry": (1.0, 1.2), "icy": (1.0, 1.1)},
            "tyre": {"dry": (1.0, 1.19), "icy": (1.0, 1.09)},
            "r+3": {"dry": (1.25, 1.2), "icy": (1.0, 1.1)},  # ends the advantage on dry
            "all": {"dry": (1.3, 1.2), "icy": (1.1, 1.1)},
        }
    )
    (v,) = car_verdict.verdict(rows)
    assert v.survives == "no" and v.lost_on == ["dry", "icy"] and v.survives_on == []
    assert v.decisive == "r+3" and v.flips == {"r+3": ["dry"]} and v.worse_on == []
    assert "does not survive" in report_car.sentence(v, {})
    in_part = _rows(
        {
            "ideal": {"dry": (1.0, 1.2), "icy": (1.0, 1.1)},
            "all": {"dry": (1.0, 1.2), "icy": (1.1, 1.1)},
        }
    )
    assert car_verdict.verdict(in_part)[0].survives == "in part"


def test_verdict_without_an_advantage_to_begin_with() -> None:
    rows = _rows(
        {"ideal": {"dry": (1.2, 1.2)}, "tyre": {"dry": (1.0, 1.2)}, "all": {"dry": (1.0, 1.2)}}
    )
    rows += [_row(c, "rule", "dry", 1.1) for c in ("ideal", "tyre", "all")]
    over_fbl, over_rule = car_verdict.verdict(rows)
    assert over_fbl.survives == "nothing to survive" and over_fbl.ideal_roads == []
    assert over_fbl.erosion["tyre"] == pytest.approx(-(1 - 1.0 / 1.2))  # it gains instead
    assert "no advantage over FBL to survive" in report_car.sentence(over_fbl, {})
    assert "No single factor lowers the gain" in report_car.sentence(over_fbl, {})
    assert (over_rule.b, over_rule.survives) == ("rule", "nothing to survive")
    assert (
        car_verdict.outcome(car.MARGIN) == "advantage"
        and car_verdict.outcome(-car.MARGIN) == "disadvantage"
    )
    assert car_verdict.outcome(0.0) == "even"


# --- end to end ---------------------------------------------------------------------------


def test_small_study_writes_the_section(tmp_path: Path) -> None:
    config = tmp_path / "small.json"
    config.write_text(
        json.dumps({
            "roads": ["dry"], "core_variants": ["default-fbl"], "core_timings": ["continuous"],
            "ablation_variants": [],
            "real_car": {"variants": ["default-fbl", "default-fblpid"], "roads": ["dry"],
                         "factors": ["tyre", "kb+25", "estimation"]},
        })
    )  # fmt: skip
    out = tmp_path / "out"
    argv = ["--quick", "--config", str(config), "--out", str(out), "--workers", "1"]
    assert study.main(argv) == 0
    # The file matches its schema and reads back as the records that wrote it, byte for byte.
    doc = check_output("study", out / "results.json")
    assert isinstance(doc, StudyResults) and "real_car" not in doc.config
    section = doc.real_car
    assert isinstance(section, CarSection)
    names = [c.name for c in section.configurations]
    assert names == ["ideal", "estimation", "tyre", "kb+25", "all"]
    assert section.configurations[-1].parts == ["estimation", "tyre"]
    rows = section.rows
    assert len(rows) == 10 and all(r.stopped for r in rows)
    assert section.replicas == section.config.replicas == car.QUICK_REPLICAS == 2
    for r in rows:  # the replicas start 0 and half a WHEEL_SPEED period after the pedal
        assert [(p.index, p.start_offset_ns, p.noise_seed_offset) for p in r.replicas] == [
            (0, 0, 0),
            (1, 5_000_000, 1),
        ]
        distances = [p.stopping_distance_m for p in r.replicas]
        assert r.stopping_distance_min_m == min(distances) <= r.stopping_distance_m
        assert r.stopping_distance_m <= max(distances) == r.stopping_distance_max_m
    assert all(r.limit_ratio == pytest.approx(r.stopping_distance_m / r.limit_distance_m, rel=1e-12)
               and r.limit_ratio > 1.0 for r in rows)  # fmt: skip
    for r in rows:  # an estimation error exactly where the ECU estimates the speed
        estimated = r.configuration in ("estimation", "all")
        assert (r.estimation_rms_m_s is not None) == estimated
        if r.estimation_rms_m_s is not None and r.estimation_worst_m_s is not None:
            assert 0.0 < r.estimation_rms_m_s <= r.estimation_worst_m_s
    (v,) = section.verdict
    ideal = [r for r in rows if r.configuration == "ideal"]
    assert [r.variant for r in ideal] == ["default-fbl", "default-fblpid"]
    pairs = zip(ideal[1].replicas, ideal[0].replicas, strict=True)
    per_pair = [1.0 - pid.limit_ratio / fbl.limit_ratio for pid, fbl in pairs]
    assert v.gains["ideal"]["dry"] == pytest.approx(float(np.median(per_pair)))
    assert v.gain_ranges["ideal"]["dry"] == [min(per_pair), max(per_pair)]
    text = (out / "report.md").read_text()
    assert "## A real car" in text and "### Verdict" in text and "est. " in text
    assert (out / "figures" / "car_distance.png").stat().st_size > 0
    assert "![figures/car_distance.png](figures/car_distance.png)" in text
    # The section is typed: a value off its record is refused with where it is.
    raw = json.loads((out / "results.json").read_text())
    raw["real_car"]["verdict"][0]["survives"] = "maybe"
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(raw), encoding="utf-8")
    with pytest.raises(RecordError, match=r"real_car\.verdict\[0\]\.survives: expected one of"):
        load(StudyResults, edited)


def test_chattering_words_follow_the_claim_sections_rule() -> None:
    rows = _rows({"ideal": {"dry": (1.0, 1.2), "icy": (1.0, 1.0)}, "tyre": {"dry": (1.0, 1.1)}})
    louder = [
        dataclasses.replace(r, chattering_rms_nm=2.0)
        if (r.variant, r.road, r.configuration) == ("default-fblpid", "dry", "ideal")
        else r
        for r in rows
    ]
    words = car_verdict.chattering_words(louder, "default-fblpid", "default-fbl")
    assert words == {"ideal": {"dry": "more", "icy": "similar"}, "tyre": {"dry": "similar"}}
    text = report_car.chattering_sentence(words)
    assert (
        "ideal car: 1 more, 1 similar (of 2" in text and "with a real-car factor: 1 similar" in text
    )


def test_the_baselines_run_on_their_calibration_for_the_hydraulics() -> None:
    cells = car.build_cells(car.car_config(None, quick=False))
    seen = set()
    for cell in cells:
        stop = cell.spec.stop
        expected = None
        if stop.controller in ("pi", "rule"):
            expected = "valves" if stop.hydraulics == "valves" else "fast"
        assert stop.options.get("calibration") == expected, cell.spec.key
        seen.add((stop.controller, expected))
    assert {("pi", "valves"), ("pi", "fast"), ("rule", "valves"), ("rule", "fast")} <= seen
    # the calibration reaches the controller: the PI's gain is the fast entry's, not Table 2's
    pi = next(c.spec.stop for c in cells if c.variant == "pi" and c.configuration.name == "ideal")
    table2 = Stop(controller="pi", tau_s=pi.tau_s).make_controller()
    assert (pi.make_controller().loop_gain_s, table2.loop_gain_s) == (32.0, 2.0)  # type: ignore[attr-defined]
