"""A brake-jitter flag the campaign would not use is an error before any case runs, never
silently ignored: ``--sample 50 --loss 0.2`` ran cases drawn from the envelope's 0-5 % loss, a
bus case given ``--load 0.3`` was named ``_load0.3`` and ran with no load, ``--max-s`` on the
sim target and ``--workers`` on the bus changed nothing."""

from __future__ import annotations

import pytest

from tests.helpers.cli import usage_error_lines
from tools.jitter import cli as jitter

SMALL = ["--roads", "dry", "--speeds", "50"]
BUS = ["--target", "bus", "-i", "virtual", "-c", "unused-flags", "--wait-ecu-s", "0"]


def _build(argv: list[str]) -> object:
    return jitter.build_cases(jitter.build_parser().parse_args([*SMALL, *argv]))


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--sample", "3", "--periods", "5"], "--periods: set the grid; --sample draws"),
        (["--sample", "3", "--loss", "0.1", "--load", "0.2"], "--loss, --load: set the grid"),
        (["--sample", "3", "--burst-frames", "2"], "--burst-frames: set the grid"),
        (["--attacks", "--jitters", "1"], "--jitters: not used by --attacks"),
        (["--attacks", "forge-demand", "--faults", "crc"], "--faults: not used by --attacks"),
        (["--attacks", "--fault-share", "0.5"], "--fault-share: not used by --attacks"),
        (["--fault-share", "0.5"], "--fault-share: only with --sample"),
        (["--max-s", "5"], "--max-s: for --target bus only"),
        (["--pause-s", "0", "--wait-ecu-s", "1"], "--pause-s, --wait-ecu-s: for --target bus"),
        ([*BUS, "--workers", "2"], "--workers: for the sim target only"),
        ([*BUS, "--dask", "tcp://127.0.0.1:1"], "--dask: for the sim target only"),
        ([*BUS, "--load", "0.3"], "--load: for the sim target only"),
    ],
)
def test_a_flag_the_campaign_would_not_use_is_refused(argv: list[str], message: str) -> None:
    with pytest.raises(ValueError, match=f"^{message}"):
        _build(argv)


@pytest.mark.parametrize(
    "argv",
    [
        ["--sample", "3", "--faults", "crc", "--fault-share", "0.5", "--workers", "2"],
        ["--attacks", "forge-demand"],
        ["--periods", "5", "--loss", "0.1", "--load", "0.2", "--workers", "2"],
        [*BUS, "--max-s", "5", "--pause-s", "0", "--latency", "1"],
        # The default given explicitly: what the flag says is what runs.
        ["--sample", "3", "--periods", "5,10,20", "--max-s", "30", "--fault-share", "0.2"],
    ],
)
def test_flags_the_campaign_uses_are_taken(argv: list[str]) -> None:
    assert _build(argv)


def test_the_refusal_is_a_usage_error_before_any_case(capsys: pytest.CaptureFixture[str]) -> None:
    err = usage_error_lines(capsys, jitter.main, [*SMALL, "--sample", "2", "--loss", "0.2"])
    assert err[-1] == (  # no case ran: no table (usage_error_lines)
        "brake-jitter: error: --loss: set the grid; --sample draws each case's timing and "
        "impairments from its own envelope: give one or the other"
    )
