"""Where the bus settings come from: precedence, pairing, the no-interface hint, one-line errors.

The precedence these tests check is stated once, in the docstring of
:func:`vbus.busconfig.resolve_bus_settings`. Resolution is tested as a pure function
(:func:`resolve_bus_settings` with an explicit environment and default-file list): no kvaser or
other adapter is ever opened. udp_multicast is opened only inside a private network namespace.
"""

from __future__ import annotations

import argparse
import gc
import logging
import os
import sys
from pathlib import Path
from typing import Any

import can
import pytest

import vbus.busconfig
from tests.helpers.netns import netns_unavailable_reason, private_netns
from tools.nodes import ecu_cli
from vbus import cli_common
from vbus.busconfig import BusConfigError, open_bus, resolve_bus_settings

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _no_user_can_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Keep the developer's ~/.canrc and CAN_* variables out of these tests."""
    for name in list(os.environ):
        if name.startswith("CAN_"):
            monkeypatch.delenv(name)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setattr(can, "rc", {})


def _ini(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture
def udp_ini(tmp_path: Path) -> Path:
    return _ini(
        tmp_path / "udp.ini", "[default]\ninterface = udp_multicast\nchannel = 239.74.163.2\n"
    )


def _resolve(
    *args: Any,
    environ: dict[str, str] | None = None,
    config_files: list[str] | None = None,
    **kwargs: Any,
) -> tuple[str, Any, dict[str, Any]]:
    settings = resolve_bus_settings(
        *args, environ=environ or {}, config_files=config_files or [], **kwargs
    )
    return settings.interface, settings.config["channel"], settings.config


# ---------------------------------------------------------------------------- 1. the hint


def test_no_interface_names_this_platforms_config_files() -> None:
    files = list(can.util.CONFIG_FILES)
    listed = f"{', '.join(files[:-1])} or {files[-1]}" if len(files) > 1 else files[0]
    expected = (
        "no CAN interface given: use -i/--interface, --bus-config FILE, CAN_INTERFACE, "
        f'or "interface =" in [default] of {listed}'
    )
    with pytest.raises(BusConfigError) as info:
        resolve_bus_settings(environ={})
    assert str(info.value) == expected
    if sys.platform.startswith("linux"):
        assert str(info.value) == (
            "no CAN interface given: use -i/--interface, --bus-config FILE, CAN_INTERFACE, "
            'or "interface =" in [default] of ~/can.conf, /etc/can.conf, ~/.can or ~/.canrc'
        )


def test_no_interface_with_a_bus_config_names_that_file(tmp_path: Path) -> None:
    empty = _ini(tmp_path / "empty.ini", "[default]\nchannel = 1\n")
    with pytest.raises(BusConfigError) as info:
        _resolve(config_file=empty)
    assert str(info.value).endswith(f'or "interface =" in [default] of {empty}')


def test_cli_prints_the_hint_as_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert ecu_cli.main(["--duration-s", "0.01"]) == 1
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [
        "brake-ecu: error: " + str(_no_interface_error()),
    ]


def _no_interface_error() -> BusConfigError:
    try:
        resolve_bus_settings(environ={})
    except BusConfigError as exc:
        return exc
    raise AssertionError("an interface was found")


def test_the_precedence_names_the_real_linux_files() -> None:
    doc = vbus.busconfig.resolve_bus_settings.__doc__ or ""
    assert "~/can.ini" not in doc
    for path in ("~/can.conf", "/etc/can.conf", "~/.can", "~/.canrc"):
        assert f"``{path}``" in doc, path


# ---------------------------------------------------------------------------- 2. precedence


def test_bus_config_file_beats_the_environment_and_keeps_its_channel(udp_ini: Path) -> None:
    interface, channel, _ = _resolve(config_file=udp_ini, environ={"CAN_INTERFACE": "kvaser"})
    assert (interface, channel) == ("udp_multicast", "239.74.163.2")


def test_a_flag_interface_ignores_the_environments_channel_and_bitrate() -> None:
    env = {"CAN_INTERFACE": "kvaser", "CAN_CHANNEL": "0", "CAN_BITRATE": "250000"}
    interface, channel, config = _resolve("udp_multicast", environ=env)
    assert (interface, channel) == ("udp_multicast", None)  # the backend's default group
    assert "bitrate" not in config


def test_higher_sources_may_complete_a_lower_interface(udp_ini: Path, tmp_path: Path) -> None:
    env = {"CAN_INTERFACE": "kvaser", "CAN_CHANNEL": "0", "CAN_BITRATE": "250000"}
    # -c and -b on the command line complete the environment's interface
    interface, channel, config = _resolve(None, "1", 500000, environ=env)
    assert (interface, channel, config["bitrate"]) == ("kvaser", 1, 500000)
    # a --bus-config file without an interface completes it too
    partial = _ini(tmp_path / "partial.ini", "[default]\nchannel = 3\n")
    interface, channel, config = _resolve(config_file=partial, environ=env)
    assert (interface, channel, config["bitrate"]) == ("kvaser", 3, 250000)


def test_environment_beats_default_files_without_their_channel(tmp_path: Path) -> None:
    canrc = _ini(tmp_path / "canrc", "[default]\ninterface = pcan\nchannel = PCAN_USBBUS1\n")
    files = [str(canrc)]
    interface, channel, _ = _resolve(environ={"CAN_INTERFACE": "virtual"}, config_files=files)
    assert (interface, channel) == ("virtual", None)
    interface, channel, _ = _resolve(config_files=files)  # alone, the file is used whole
    assert (interface, channel) == ("pcan", "PCAN_USBBUS1")
    # a later default file overrides an earlier one, as in python-can
    later = _ini(tmp_path / "later", "[default]\nchannel = PCAN_USBBUS2\n")
    interface, channel, _ = _resolve(config_files=[str(canrc), str(later)])
    assert (interface, channel) == ("pcan", "PCAN_USBBUS2")


def test_a_bus_config_file_replaces_the_default_files(tmp_path: Path, udp_ini: Path) -> None:
    canrc = _ini(tmp_path / "canrc", "[default]\ninterface = pcan\nport = 5\nfd = True\n")
    _, _, config = _resolve(config_file=udp_ini, config_files=[str(canrc)])
    assert "port" not in config and "fd" not in config


def test_other_settings_follow_the_interface_too(tmp_path: Path) -> None:
    udp = _ini(tmp_path / "udp.ini", "[default]\ninterface = udp_multicast\nport = 43200\n")
    env = {"CAN_CONFIG": '{"interface": "kvaser", "data_bitrate": 2000000}'}
    _, _, config = _resolve(config_file=udp, environ=env)
    assert config == {"interface": "udp_multicast", "channel": None, "port": 43200}
    _, _, config = _resolve("virtual", config_file=udp)
    assert "port" not in config


def test_one_source_gives_interface_channel_and_bitrate_together() -> None:
    env = {"CAN_INTERFACE": "kvaser", "CAN_CHANNEL": "0", "CAN_BITRATE": "500000"}
    settings = resolve_bus_settings(environ=env, config_files=[])
    assert settings.config == {"interface": "kvaser", "channel": 0, "bitrate": 500000}
    assert settings.origins == {
        "interface": "CAN_INTERFACE",
        "channel": "CAN_CHANNEL",
        "bitrate": "CAN_BITRATE",
    }


def test_context_section_and_suffix_come_first(tmp_path: Path) -> None:
    ini = _ini(
        tmp_path / "two.ini",
        "[default]\ninterface = pcan\nchannel = PCAN_USBBUS1\n"
        "[bench]\ninterface = virtual\nchannel = bench\n",
    )
    assert _resolve(config_file=ini, context="bench")[:2] == ("virtual", "bench")
    env = {"CAN_INTERFACE": "kvaser", "CAN_INTERFACE_bench": "virtual", "CAN_CHANNEL": "0"}
    assert _resolve(environ=env, context="bench")[:2] == ("virtual", None)


def test_open_bus_reads_the_real_environment(
    monkeypatch: pytest.MonkeyPatch, udp_ini: Path
) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "udp_multicast")
    monkeypatch.setenv("CAN_CHANNEL", "239.74.163.2")
    # The env's udp channel must not reach the virtual bus.
    bus = open_bus(resolve_bus_settings("virtual"))
    try:
        assert bus.channel_info == "Virtual bus channel channel-0"
    finally:
        bus.shutdown()
    monkeypatch.setenv("CAN_INTERFACE", "kvaser")
    args = argparse.Namespace(interface=None, channel=None, bitrate=None, bus_config=udp_ini)
    assert cli_common.configured_interface(args) == "udp_multicast"


# ---------------------------------------------------------------------------- 4. bad bit rate


@pytest.mark.parametrize("value", ["abc", "500k", "0", "-5", "1.5"])
def test_a_bad_can_bitrate_is_an_error_naming_the_variable(value: str) -> None:
    with pytest.raises(BusConfigError) as info:
        _resolve(environ={"CAN_INTERFACE": "virtual", "CAN_BITRATE": value})
    message = str(info.value)
    assert message.startswith(f"CAN_BITRATE={value!r} is not a bit rate")
    assert "\n" not in message


def test_a_bad_bitrate_in_a_file_names_the_file(tmp_path: Path) -> None:
    ini = _ini(tmp_path / "bad.ini", "[default]\ninterface = virtual\nbitrate = fast\n")
    with pytest.raises(BusConfigError, match=rf"bitrate 'fast' from {ini} \[default\] is not"):
        _resolve(config_file=ini)


def test_a_bad_can_config_is_one_line() -> None:
    with pytest.raises(BusConfigError, match="CAN_CONFIG is not valid JSON"):
        _resolve(environ={"CAN_CONFIG": "{nope"})
    with pytest.raises(BusConfigError, match="CAN_CONFIG must be a JSON object"):
        _resolve(environ={"CAN_CONFIG": "[1]"})
    # Nested too deeply for json (a RecursionError, not a ValueError): named all the same.
    with pytest.raises(BusConfigError, match="CAN_CONFIG is not valid JSON"):
        _resolve(environ={"CAN_CONFIG": "[" * 100_000 + "]" * 100_000})


def test_cli_refuses_can_bitrate_abc_in_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_BITRATE", "abc")
    assert ecu_cli.main(["--duration-s", "0.01"]) == 1
    assert capsys.readouterr().err.splitlines() == [
        "brake-ecu: error: CAN_BITRATE='abc' is not a bit rate: give a whole number of bit/s, "
        "e.g. 500000"
    ]


# ---------------------------------------------------------------------------- 3. half-built bus


class _FailsAfterBaseInit(can.BusABC):
    """Like UdpMulticastBus on a bad group: BusABC.__init__ ran, then the backend raised."""

    shut: list[_FailsAfterBaseInit] = []  # noqa: RUF012

    def __init__(self, channel: Any = None, **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        raise can.CanInitializationError("could not create socket") from OSError(
            22, "Invalid argument"
        )

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def shutdown(self) -> None:
        type(self).shut.append(self)
        _ = self._never_set  # type: ignore[attr-defined]  # half-built: fails like udp's
        super().shutdown()


def test_a_half_built_bus_is_shut_down_and_logs_nothing(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def fake_bus(**config: Any) -> can.BusABC:
        config.pop("ignore_config")
        config.pop("interface")
        return _FailsAfterBaseInit(**config)

    monkeypatch.setattr(can, "Bus", fake_bus)
    _FailsAfterBaseInit.shut.clear()
    caplog.set_level(logging.DEBUG)
    with pytest.raises(BusConfigError) as info:
        open_bus(resolve_bus_settings("virtual", "x"))
    assert str(info.value) == (
        "cannot open virtual bus channel 'x': could not create socket ([Errno 22] Invalid argument)"
    )
    del info
    gc.collect()
    assert len(_FailsAfterBaseInit.shut) == 1
    assert _FailsAfterBaseInit.shut[0]._is_shutdown
    _FailsAfterBaseInit.shut.clear()
    gc.collect()
    assert [r for r in caplog.records if r.levelno >= logging.WARNING] == []


def test_a_bus_that_fails_after_opening_is_shut_down(monkeypatch: pytest.MonkeyPatch) -> None:
    opened: list[can.BusABC] = []

    def fake_bus(**config: Any) -> can.BusABC:
        bus = can.interfaces.virtual.VirtualBus(channel="after-open")
        opened.append(bus)
        return bus

    def no_buffer(bus: can.BusABC) -> int:
        raise OSError(105, "No buffer space available")

    monkeypatch.setattr(can, "Bus", fake_bus)
    monkeypatch.setattr(vbus.busconfig, "enlarge_receive_buffer", no_buffer)
    with pytest.raises(BusConfigError, match=r"^cannot set up udp_multicast bus channel '239"):
        # can.Bus is faked: no socket is opened.
        open_bus(resolve_bus_settings("udp_multicast", "239.74.163.2"))
    assert opened and opened[0]._is_shutdown


@pytest.mark.netns
def test_brake_ecu_on_a_bad_udp_group_prints_one_line_only() -> None:
    reason = netns_unavailable_reason()
    if reason is not None:
        pytest.skip(reason)
    with private_netns() as ns:
        done = ns.run(
            [sys.executable, "-m", "ecu", "-i", "udp_multicast", "-c", "10.0.0.1"],
            capture_output=True,
            text=True,
            check=False,
            cwd=ROOT,
            timeout=60,
        )
    assert done.returncode == 1
    assert done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(
        "brake-ecu: error: cannot open udp_multicast bus channel '10.0.0.1': "
    )
    assert "not properly shut down" not in done.stderr


def test_a_lower_source_about_the_same_adapter_fills_in(tmp_path: Path) -> None:
    canrc = _ini(tmp_path / "canrc", "[default]\ninterface = pcan\nchannel = PCAN_USBBUS1\n")
    # -i pcan: the pcan file's channel is the user's pcan channel
    interface, channel, _ = _resolve("pcan", config_files=[str(canrc)])
    assert (interface, channel) == ("pcan", "PCAN_USBBUS1")
    # a source naming no interface is about whichever adapter is chosen
    interface, channel, _ = _resolve("socketcan", environ={"CAN_CHANNEL": "vcan1"})
    assert (interface, channel) == ("socketcan", "vcan1")
    # ...but never one naming another adapter
    interface, channel, _ = _resolve("udp_multicast", config_files=[str(canrc)])
    assert (interface, channel) == ("udp_multicast", None)
