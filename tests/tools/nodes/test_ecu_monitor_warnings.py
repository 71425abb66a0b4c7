"""brake-ecu's monitor warns once of a configuration that does not match the plant's: a
``WHEEL_SPEED`` period other than the one the ECU expects, an input that never arrives or is
never valid while the ECU waits in INIT or FAULT, a SecOC rejection of a consumed message."""

from __future__ import annotations

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import SecOcContext
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from tools.nodes.ecu_monitor import INPUT_WARNING_NS, EcuMonitor

MS = 1_000_000
KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
OTHER_KEY = bytes.fromhex("000102030405060708090a0b0c0d0e0f")
CODEC = Codec()


def plant_traffic(
    monitor: EcuMonitor,
    duration_ms: float,
    *,
    period_ms: float = 10.0,
    vehicle_speed_valid: int = 1,
    long_accel: bool = True,
    demand_key: bytes | None = None,
    drop_every: int = 0,
    start_ms: float = 0.0,
) -> None:
    """A plant's frames every ``period_ms`` for ``duration_ms`` from ``start_ms``, the ECU
    ticked as it asks; ``demand_key``: the plant's SecOC key for ``BRAKE_DEMAND`` (None:
    unsecured)."""
    secured = None
    if demand_key is not None:
        spec = CODEC.secoc_spec("BRAKE_DEMAND")
        assert spec is not None
        secured = SecOcContext(demand_key).transmitter(spec)
    now = 0
    first = round(start_ms / period_ms)
    for k in range(first, first + round(duration_ms / period_ms)):
        now = round(k * period_ms * MS)
        while monitor.next_deadline_ns() <= now:
            monitor.on_tick(monitor.next_deadline_ns())
        if drop_every and k % drop_every == drop_every - 1:
            continue
        demand = CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 100.0, "PedalPressed": 1}, k)
        if secured is not None:
            frame = secured.secure(demand)
            assert frame is not None
            demand = frame
        frames: list[Frame] = [demand]
        if long_accel:
            frames.append(CODEC.encode("LONG_ACCEL", {"LongAccel": -5.0, "LongAccelValid": 1}, k))
        frames.append(
            CODEC.encode(
                "WHEEL_SPEED",
                {"WheelSpeed": 60.0, "VehicleSpeed": 20.0, "WheelSpeedValid": 1,
                 "VehicleSpeedValid": vehicle_speed_valid},
                k,
            )
        )  # fmt: skip
        for frame in frames:
            monitor.on_frame(frame, now)
    monitor.on_tick(now)


def monitor_of(config: EcuConfig, secoc: SecOcContext | None = None) -> EcuMonitor:
    return EcuMonitor(EcuNode(config, codec=CODEC, secoc=secoc), CODEC)


def warnings(capsys: pytest.CaptureFixture[str]) -> list[str]:
    err = capsys.readouterr().err.splitlines()
    found = [line for line in err if line.startswith("brake-ecu: warning: ")]
    for line in found:
        print(line)  # the lines the report quotes (pytest -s)
    return found


@pytest.mark.parametrize(
    ("config", "plant_ms", "words"),
    [
        (
            EcuConfig(step_dt="counter"),
            5.0,
            [
                "WHEEL_SPEED arrives every 5.0 ms (median of 20), the ECU expects 10 ms "
                "(the DBC's; --wheel-speed-period-ms)",
                "--step-dt counter",
                "give both processes the same period",
            ],
        ),
        (
            EcuConfig(wheel_speed_period_ns=2 * MS),
            10.0,
            [
                "WHEEL_SPEED arrives every 10.0 ms (median of 20), the ECU expects 2 ms "
                "(--wheel-speed-period-ms 2)",
                "give both processes the same period",
            ],
        ),
    ],
)
def test_a_wheel_speed_period_other_than_the_expected_one_is_warned_of_once(
    capsys: pytest.CaptureFixture[str], config: EcuConfig, plant_ms: float, words: list[str]
) -> None:
    monitor = monitor_of(config)
    plant_traffic(monitor, 3000.0, period_ms=plant_ms)
    found = [line for line in warnings(capsys) if "arrives every" in line]
    assert len(found) == 1, found
    for word in words:
        assert word in found[0]


@pytest.mark.parametrize("period_ms", [7.6, 12.4])
def test_a_period_within_the_tolerance_is_not_warned_of(
    capsys: pytest.CaptureFixture[str], period_ms: float
) -> None:
    plant_traffic(monitor_of(EcuConfig()), 3000.0, period_ms=period_ms)
    assert not warnings(capsys)


def test_a_matching_plant_with_lost_frames_gets_no_warning(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Every fifth frame lost: the median interval is still the period, nothing waits."""
    monitor = monitor_of(EcuConfig())
    plant_traffic(monitor, 3000.0, drop_every=5)
    assert monitor.node.state is not EcuState.INIT
    assert not warnings(capsys)


def test_an_ecu_with_no_plant_at_all_gets_no_input_warning(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Started before the plant: nothing arrives, no input is singled out."""
    monitor = monitor_of(EcuConfig(vehicle_speed="estimated"))
    for now in range(0, 3000 * MS, 10 * MS):
        monitor.on_tick(now)
    assert not warnings(capsys)


def test_long_accel_never_received_is_warned_of_after_the_stated_time(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """ECU --vehicle-speed estimated, a plant that measures (sends no LONG_ACCEL)."""
    monitor = monitor_of(EcuConfig(vehicle_speed="estimated"))
    plant_traffic(monitor, INPUT_WARNING_NS / MS - 20, long_accel=False)
    assert not warnings(capsys)  # not yet
    plant_traffic(monitor, 3000.0, long_accel=False, start_ms=INPUT_WARNING_NS / MS - 20)
    found = warnings(capsys)
    assert len(found) == 1, found
    assert "LONG_ACCEL never received" in found[0]
    assert "does the plant run with --vehicle-speed estimated?" in found[0]


def test_vehicle_speed_valid_0_names_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    """ECU measured, a plant that estimates (VehicleSpeedValid 0 in every WHEEL_SPEED)."""
    monitor = monitor_of(EcuConfig())
    plant_traffic(monitor, 3000.0, vehicle_speed_valid=0)
    assert monitor.node.state is EcuState.FAULT
    found = warnings(capsys)
    assert len(found) == 1, found
    assert "WHEEL_SPEED VehicleSpeedValid 0" in found[0]
    assert "give brake-ecu --vehicle-speed estimated" in found[0]


@pytest.mark.parametrize("plant_key", [None, OTHER_KEY], ids=["plant-no-key", "other-key"])
def test_a_secoc_rejection_of_a_consumed_message_is_warned_of_once(
    capsys: pytest.CaptureFixture[str], plant_key: bytes | None
) -> None:
    monitor = monitor_of(EcuConfig(), SecOcContext(KEY))
    plant_traffic(monitor, 3000.0, demand_key=plant_key)
    assert monitor.node.auth_failures > 1
    assert warnings(capsys) == [
        "brake-ecu: warning: BRAKE_DEMAND failed SecOC authentication (the two processes' "
        "keys differ, one side has none, or a forger): counted in the summary"
    ]


def test_matching_secoc_keys_get_no_warning(capsys: pytest.CaptureFixture[str]) -> None:
    monitor = monitor_of(EcuConfig(), SecOcContext(KEY))
    plant_traffic(monitor, 3000.0, demand_key=KEY)
    assert monitor.node.auth_failures == 0
    assert not warnings(capsys)


def test_no_warning_without_echo(capsys: pytest.CaptureFixture[str]) -> None:
    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=CODEC), CODEC, echo=False)
    plant_traffic(monitor, 3000.0, period_ms=5.0, vehicle_speed_valid=0)
    assert not capsys.readouterr().err


def test_a_second_sender_racing_wheel_speed_is_warned_of_once(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # A spoofer sends each WHEEL_SPEED counter 0.1 ms before the plant: every genuine frame
    # comes repeated with other bytes, a conflict; one warning names it, the ECU faults.
    monitor = monitor_of(EcuConfig())
    plant_traffic(monitor, 200.0)
    for k in range(20, 40):
        now = k * 10 * MS
        while monitor.next_deadline_ns() <= now:
            monitor.on_tick(monitor.next_deadline_ns())
        signals = {"WheelSpeedValid": 1, "VehicleSpeedValid": 1, "VehicleSpeed": 20.0}
        spoofed = CODEC.encode("WHEEL_SPEED", {**signals, "WheelSpeed": 6.0}, k)
        genuine = CODEC.encode("WHEEL_SPEED", {**signals, "WheelSpeed": 60.0}, k)
        demand = CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 100.0, "PedalPressed": 1}, k)
        long_accel = CODEC.encode("LONG_ACCEL", {"LongAccel": -5.0, "LongAccelValid": 1}, k)
        for frame in (demand, long_accel):
            monitor.on_frame(frame, now - 200_000)
        monitor.on_frame(spoofed, now - 100_000)
        monitor.on_frame(genuine, now)
    monitor.on_tick(40 * 10 * MS)
    (named,) = [w for w in warnings(capsys) if "second sender" in w]
    assert "a WHEEL_SPEED frame repeated the alive counter" in named and "conflict" in named
    assert monitor.node.state is EcuState.FAULT
    assert monitor.node.faults(40 * 10 * MS) == {"FaultCounter"}  # the conflicts', no timeout


def test_no_period_verdict_once_two_senders_share_the_id(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # A plant at 5 ms (a mismatch the period warning names), but a conflict seen first: the
    # intervals of two senders on one id say nothing of the period, so no period warning.
    monitor = monitor_of(EcuConfig())
    signals = {"WheelSpeedValid": 1, "VehicleSpeedValid": 1, "VehicleSpeed": 20.0}
    monitor.on_frame(CODEC.encode("WHEEL_SPEED", {**signals, "WheelSpeed": 60.0}, 0), 0)
    monitor.on_frame(CODEC.encode("WHEEL_SPEED", {**signals, "WheelSpeed": 6.0}, 0), 100_000)
    plant_traffic(monitor, 300.0, period_ms=5.0, start_ms=1.0)
    found = warnings(capsys)
    assert [w for w in found if "second sender" in w]
    assert not [w for w in found if "arrives every" in w]
