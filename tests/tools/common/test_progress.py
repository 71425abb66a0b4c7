"""Progress output: a bar on a terminal, plain lines (no carriage returns) elsewhere."""

from __future__ import annotations

import io

from tools.common.progress import Progress


def test_plain_output_prints_a_line_per_tenth_and_no_carriage_return() -> None:
    out = io.StringIO()
    progress = Progress("runs", "brake-study: ", stream=out, tty=False)
    for done in range(0, 201):
        progress(done, 200)
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 10
    assert lines[0].startswith("brake-study: 20/200 runs") and lines[-1].startswith(
        "brake-study: 200/200 runs"
    )


def test_few_items_each_get_their_line_once() -> None:
    out = io.StringIO()
    progress = Progress("cases", stream=out, tty=False)
    for done in (0, 1, 2, 3):
        progress(done, 3)
    assert [line.split(",")[0] for line in out.getvalue().splitlines()] == [
        "1/3 cases",
        "2/3 cases",
        "3/3 cases",
    ]


def test_a_terminal_gets_the_redrawn_bar() -> None:
    out = io.StringIO()
    progress = Progress("runs", stream=out, tty=True)
    for done in range(5):
        progress(done, 4)
    assert out.getvalue().count("\r") == 5 and out.getvalue().endswith("\n")


def test_the_stream_decides_when_not_forced() -> None:
    out = io.StringIO()  # not a TTY
    Progress("runs", stream=out)(1, 2)
    assert out.getvalue() and "\r" not in out.getvalue()
