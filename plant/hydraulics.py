"""Who sets the wheel pressure: the ABS modulator's authority over the driver's pedal.

In conventional ABS hydraulics the modulator sits between the master cylinder and the caliper:
its inlet valve can hold the wheel pressure and its outlet valve can dump it, but there is no
pump pressure above the driver's, so the wheel pressure never exceeds the master-cylinder
pressure (``"conventional"``, the default). A full-authority brake-by-wire unit builds any
pressure it is commanded (``"brake-by-wire"``).

Either way the command only counts while the ECU controls: with no command, a timed-out one,
or a command that hands back (``AbsActive`` 0, or ``PressureCmdInvalid`` 1), the valves are
de-energised and the wheel pressure follows the driver's, whatever ``PressureCmd`` says.
"""

from __future__ import annotations

from typing import Literal

Authority = Literal["conventional", "brake-by-wire"]
AUTHORITIES: tuple[Authority, ...] = ("conventional", "brake-by-wire")
"""The accepted values of :attr:`plant.config.PlantConfig.hydraulics_authority`."""


def follows_command(authority: Authority, command_bar: float, driver_bar: float) -> bool:
    """True if the wheel pressure is the command (not the driver's) while the ECU controls."""
    return authority == "brake-by-wire" or command_bar <= driver_bar


def applied_pressure_bar(
    authority: Authority, command_bar: float | None, driver_bar: float
) -> float:
    """The wheel pressure the hydraulics build towards [bar].

    Parameters
    ----------
    authority
        ``"conventional"``: min(command, driver); ``"brake-by-wire"``: the command.
    command_bar
        The pressure the ECU controls to, or None when it does not control (no command, timed
        out, ``AbsActive`` 0): then the driver's pressure.
    driver_bar
        The driver's master-cylinder pressure at the same instant.
    """
    if command_bar is None or not follows_command(authority, command_bar, driver_bar):
        return driver_bar
    return command_bar
