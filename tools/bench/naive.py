"""The baseline of row 2: the loop as a user would write it without this project.

Plant and ECU in two threads, each with its own python-can ``virtual`` bus on one channel,
frames encoded and decoded with cantools from the same DBC and protected with the same E2E
Profile 1 (``autosar-e2e``). Lock-step, the way a competent user keeps two threads in step
without sleeping: every control period the plant thread sends ``BRAKE_DEMAND`` (when due) and
``WHEEL_SPEED``, waits for the ``BRAKE_PRESSURE_CMD`` with ``recv(timeout)``, applies it and
integrates the quarter car to the next sample. The ECU thread blocks in ``recv``, checks the
CRC, decodes, runs the same controller and answers. Same car, road, controller and period as
the simulated-bus stop; no timing model, no supervision beyond the CRC, no status or
ground-truth frames: the least a user would write.
"""

from __future__ import annotations

import threading
import uuid
from typing import Any

import can
import e2e.p01

from dbc import e2e as dbc_e2e
from dbc.database import load_database
from ecu.control import Controller, Measurement
from plant.vehicle import STOP_SPEED_M_S, QuarterCar
from tools.common.presets import DRIVER_PRESSURE_BAR, MAX_RUN_S
from tools.common.stop import Stop

RECV_TIMEOUT_S = 1.0


class _Wire:
    """The three messages the naive loop uses, with their E2E settings, looked up once."""

    def __init__(self) -> None:
        db = load_database()
        # Any: cantools' decode is typed for container messages too.
        self.ws: Any = db.get_message_by_name("WHEEL_SPEED")
        self.bd: Any = db.get_message_by_name("BRAKE_DEMAND")
        self.cmd: Any = db.get_message_by_name("BRAKE_PRESSURE_CMD")
        self.e2e: dict[int, dbc_e2e.E2ESpec] = {}
        for message in (self.ws, self.bd, self.cmd):
            spec = dbc_e2e.spec_for(db, message)
            assert spec is not None, f"{message.name} is E2E protected in brake.dbc"
            self.e2e[message.frame_id] = spec

    def encode(self, message: Any, signals: dict[str, Any], counter: int) -> can.Message:
        spec = self.e2e[message.frame_id]
        signals[f"{message.name}_Counter"] = counter % 15
        signals[f"{message.name}_CRC"] = 0
        for signal in message.signals:  # unused fields (SecOC's freshness and MAC): 0
            signals.setdefault(signal.name, 0)
        data = bytearray(message.encode(signals))
        e2e.p01.e2e_p01_protect(
            data,
            spec.data_id,
            data_id_mode=spec.data_id_mode,
            length=spec.data_length,
            increment_counter=False,
        )
        return can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False)

    def check(self, msg: can.Message) -> bool:
        spec = self.e2e[msg.arbitration_id]
        return bool(
            e2e.p01.e2e_p01_check(
                msg.data, spec.data_id, data_id_mode=spec.data_id_mode, length=spec.data_length
            )
        )


def _ecu_thread(
    wire: _Wire,
    bus: can.BusABC,
    controller: Controller[Any],
    period_s: float,
    stop: threading.Event,
) -> None:
    state = controller.initial_state()
    driver_bar: float | None = None
    counter = 0
    while not stop.is_set():
        msg = bus.recv(0.1)
        if msg is None or not wire.check(msg):
            continue
        if msg.arbitration_id == wire.bd.frame_id:
            driver_bar = float(wire.bd.decode(msg.data)["DriverPressure"])
        elif msg.arbitration_id == wire.ws.frame_id and driver_bar is not None:
            values = wire.ws.decode(msg.data)
            meas = Measurement(values["WheelSpeed"], values["VehicleSpeed"], driver_bar)
            state, cmd = controller.step(state, meas, period_s)
            pressure = min(max(cmd.pressure_bar, 0.0), 250.0)
            out = {
                "PressureCmd": pressure,
                "AbsActive": int(cmd.abs_active),
                "PressureCmdInvalid": 0,
            }
            bus.send(wire.encode(wire.cmd, out, counter))
            counter += 1


def run_naive_stop(stop: Stop, period_s: float) -> float:
    """One stop on two threads and the ``virtual`` bus; returns the simulated seconds."""
    wire = _Wire()
    car: QuarterCar = stop.car()
    controller = stop.make_controller()
    channel = f"bench-naive-{uuid.uuid4().hex}"
    plant_bus = can.Bus(interface="virtual", channel=channel)
    ecu_bus = can.Bus(interface="virtual", channel=channel)
    finished = threading.Event()
    ecu = threading.Thread(
        target=_ecu_thread, args=(wire, ecu_bus, controller, period_s, finished), daemon=True
    )
    ecu.start()
    try:
        state = car.initial_state(stop.speed_m_s)
        bd_every = max(1, round(0.02 / period_s))
        n_max = round(MAX_RUN_S / period_s)
        for k in range(n_max):
            if k % bd_every == 0:
                demand = {"DriverPressure": DRIVER_PRESSURE_BAR, "PedalPressed": 1}
                plant_bus.send(wire.encode(wire.bd, demand, k // bd_every))
            sensors = {
                "WheelSpeed": min(max(state.omega_rad_s, 0.0), 400.0),
                "VehicleSpeed": min(max(state.v_m_s, 0.0), 120.0),
                "WheelSpeedValid": 1,
                "VehicleSpeedValid": 1,
            }
            plant_bus.send(wire.encode(wire.ws, sensors, k))
            pressure = _await_command(wire, plant_bus)
            state = car.advance(
                state, pressure, (k + 1) * period_s, min(1e-3, period_s),
                stop_speed_m_s=STOP_SPEED_M_S,
            )  # fmt: skip
            if state.v_m_s <= STOP_SPEED_M_S:
                break
        return float(state.t_s)
    finally:
        finished.set()
        ecu.join(timeout=5.0)
        plant_bus.shutdown()
        ecu_bus.shutdown()


def _await_command(wire: _Wire, bus: can.BusABC) -> float:
    while True:
        msg = bus.recv(RECV_TIMEOUT_S)
        if msg is None:
            raise TimeoutError("naive loop: no BRAKE_PRESSURE_CMD from the ECU thread")
        if msg.arbitration_id == wire.cmd.frame_id and wire.check(msg):
            return float(wire.cmd.decode(msg.data)["PressureCmd"])
