"""`brake-bench`: how fast in simulated time, how faithful on the wall clock, against what.

Writes ``BENCHMARKS.md`` and ``benchmarks.json`` into ``--out`` (``make bench``: ``docs``) with
the machine, the date and the rows below, each a median with its spread over repeats and
a ratio to its baseline measured in the same run. No benchmark is a test. A SIGINT, SIGTERM,
SIGHUP or SIGQUIT stops it (its subprocesses and what they started ended): one line, exit
code 128 + the signal (130 SIGINT, 143 SIGTERM: ``vbus.cli_common``), nothing written. A flag
of no row that runs is argparse's usage error, exit code 2 (:func:`unused_row_flag`); any other
error, a ``--run-in-vcan`` script that is not there among them, is one ``error:`` line, exit
code 1; both before the first row.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import importlib.machinery
import importlib.util
import logging
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dbc.specialise import BUILT_MODULE
from tools.bench.codec import bench_codec
from tools.bench.instructions import bench_instructions
from tools.bench.profiling import bench_profile
from tools.bench.records import BenchResults, Machine, StudyBench, Unavailable, WallBench
from tools.bench.report import keep_notes, render
from tools.bench.secoc import bench_secoc
from tools.bench.sim import StopCase, bench_stops
from tools.bench.stats import summary
from tools.bench.wall import RT_PRIORITY, rt_priority_or_none
from tools.common.children import run_child
from tools.common.cli_args import positive_int, positive_seconds
from tools.common.netns import netns_unavailable_reason, private_netns
from tools.common.output import write_text_atomic
from tools.common.records import RecordError, load, write_json
from tools.common.versions import versions
from vbus.cli_common import StopSignalError, add_debug_argument, parse_checked, stop_signals_raise
from vbus.errors import VbusError
from vbus.input_file import read_regular_text
from vbus.log import check_output_file

LOG = logging.getLogger(__name__)
#: The vcan VM script, where ``make test`` looks for it too (``tests/vcan_tier.sh``): beside the
#: checkout, or ``$RUN_IN_VCAN``.
RUN_IN_VCAN = Path(
    os.environ.get("RUN_IN_VCAN")
    or Path(__file__).resolve().parents[3] / "shared/tools/vcan-vm/run-in-vcan"
)
VCAN_UNAVAILABLE = 125
UDP_GROUP = "239.74.163.77"
ROWS = ("sim", "codec", "udp", "vcan", "study", "profile", "secoc", "instructions")
#: The largest previous ``BENCHMARKS.md`` read for its notes (the page is some 50 KiB).
PAGE_MAX_BYTES = 1 << 20


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``brake-bench`` (pure)."""
    p = argparse.ArgumentParser(prog="brake-bench", description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs", help="directory for BENCHMARKS.md (default docs)")
    p.add_argument("--repeats", type=positive_int, default=5, help="repeats of the timed rows")
    p.add_argument("--wall-repeats", type=positive_int, default=3, help="repeats of rows 4-5")
    p.add_argument(
        "--wall-span-s", type=positive_seconds, default=3.0, help="seconds per process, rows 4-5"
    )
    p.add_argument(
        "--rt-priority",
        type=rt_priority_or_none,
        default=RT_PRIORITY,
        help=f"rows 4-5 also under SCHED_FIFO at N, both sides alike (0: not; {RT_PRIORITY})",
    )
    p.add_argument(
        "--codec-number", type=positive_int, default=5000, help="frames per codec repeat"
    )
    p.add_argument("--only", nargs="+", choices=ROWS, default=None, help="rows to run (all)")
    p.add_argument(
        "--quick-study",
        action="store_true",
        help="row 6 times brake-study --quick instead of the default study (make study)",
    )
    p.add_argument("--run-in-vcan", default=str(RUN_IN_VCAN), help="the vcan VM script")
    add_debug_argument(p)
    return p


#: The rows each row-setting flag (its dest) changes: one given for none of the rows run would
#: change nothing, and benchmarks.json's settings would claim it.
FLAG_ROWS: dict[str, tuple[str, ...]] = {
    "repeats": ("sim", "codec", "secoc"),
    "codec_number": ("codec", "secoc"),
    "wall_repeats": ("udp", "vcan"),
    "wall_span_s": ("udp", "vcan"),
    "rt_priority": ("udp", "vcan"),
    "quick_study": ("study",),
    "run_in_vcan": ("vcan",),
}


def unused_row_flag(args: argparse.Namespace, parser: argparse.ArgumentParser) -> str | None:
    """``brake-bench``'s check (:func:`vbus.cli_common.parse_checked`): the usage error of a
    flag given (not its default) for none of the rows ``--only`` runs, None if there is none:
    ``"--quick-study: sets row(s) study, not run by --only codec"`` and the like."""
    only = set(args.only) if args.only is not None else set(ROWS)
    for dest, rows in FLAG_ROWS.items():
        if getattr(args, dest) != parser.get_default(dest) and not only & set(rows):
            flag = "--" + dest.replace("_", "-")
            return f"{flag}: sets row(s) {', '.join(rows)}, not run by --only {' '.join(args.only)}"
    return None


def check_vcan_script(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Refuse a ``--run-in-vcan`` script given that is not there, for a run of the vcan row:
    the user asked for that VM.

    Raises
    ------
    ValueError
        ``"--run-in-vcan PATH: no such file"``.
    """
    only = set(args.only) if args.only is not None else set(ROWS)
    given = args.run_in_vcan != parser.get_default("run_in_vcan")
    if given and "vcan" in only and not Path(args.run_in_vcan).is_file():
        raise ValueError(f"--run-in-vcan {args.run_in_vcan}: no such file")


def machine() -> Machine:
    """CPU, cores, interpreter and package versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    data = {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "compiled": compiled_modules(),
        **versions(),
    }
    return Machine.from_json(data, "machine")


# The core packages, whose modules tools/native may compile.
_CORE_PACKAGES = ("dbc", "plant", "ecu", "vbus")


def compiled_modules() -> list[str]:
    """The core modules this process imports compiled (``tools/native``; none: interpreted),
    and the codec's generated module (:data:`dbc.specialise.BUILT_MODULE`) if it is served.

    Asked of the import system module by module (the compiled build's finder answers first), so
    the list is what runs, whatever the build compiled.
    """
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    found = []
    for package in _CORE_PACKAGES:
        spec = importlib.util.find_spec(package)
        if spec is None or spec.origin is None:
            continue
        root = Path(spec.origin).parent
        for path in sorted(root.rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__" or parts[-1] == "__main__":
                continue
            name = ".".join((package, *parts))
            module = importlib.util.find_spec(name)
            if module is not None and (module.origin or "").endswith(suffixes):
                found.append(name)
    generated = importlib.util.find_spec(BUILT_MODULE)
    if generated is not None and (generated.origin or "").endswith(suffixes):
        found.append(BUILT_MODULE)
    return found


def _wall_cmd(args: argparse.Namespace, interface: str, channel: str, out: Path) -> list[str]:
    return [
        sys.executable, "-m", "tools.bench.wall", "-i", interface, "-c", channel,
        "--out", str(out), "--repeats", str(args.wall_repeats), "--span-s", str(args.wall_span_s),
        "--rt-priority", str(args.rt_priority),
    ]  # fmt: skip


def bench_udp(args: argparse.Namespace, tmp: Path) -> WallBench | Unavailable:
    """Rows 4-5 on udp_multicast inside a private network namespace."""
    reason = netns_unavailable_reason()
    if reason is not None:
        return Unavailable(reason)
    out = tmp / "udp.json"
    with private_netns() as ns:
        run_child(ns.command(_wall_cmd(args, "udp_multicast", UDP_GROUP, out)), check=True)
    return load(WallBench, out)


def bench_vcan(args: argparse.Namespace, tmp: Path) -> WallBench | Unavailable:
    """Rows 4-5 on SocketCAN vcan0 inside the User-Mode Linux VM (exit 125: unavailable)."""
    script = Path(args.run_in_vcan)
    if not script.is_file():
        return Unavailable(f"no {script}")
    # The VM writes only below the current directory: the result goes there, then moves.
    out = Path.cwd() / f".bench-vcan-{os.getpid()}.json"
    cmd = ["bash", str(script), *_wall_cmd(args, "socketcan", "vcan0", out)]
    proc = run_child(cmd)
    try:
        if proc.returncode == VCAN_UNAVAILABLE:
            return Unavailable("the vcan VM could not boot (exit 125)")
        if proc.returncode != 0:
            raise RuntimeError(f"vcan benchmark failed with exit {proc.returncode}")
        return load(WallBench, out)
    finally:
        out.unlink(missing_ok=True)


def bench_study(args: argparse.Namespace, tmp: Path) -> StudyBench:
    """Row 6: wall time of ``brake-study`` (the default study of ``make study``, or
    ``--quick`` with ``--quick-study``) with 1 and 2 workers."""
    times: dict[int, float] = {}
    for workers in (1, 2):
        cmd = [sys.executable, "-m", "tools.study.cli", "--out", str(tmp / f"study{workers}"),
               "--workers", str(workers), "--no-figures"]  # fmt: skip
        if args.quick_study:
            cmd.append("--quick")
        start = time.perf_counter()
        run_child(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times[workers] = time.perf_counter() - start
    return StudyBench(
        mode="--quick" if args.quick_study else "default",
        workers_1_s=summary([times[1]]),
        workers_2_s=summary([times[2]]),
        speedup_2_vs_1=times[1] / times[2],
        figures="skipped (--no-figures): the simulation, not matplotlib, is measured",
    )


def run(args: argparse.Namespace) -> BenchResults:
    """Every selected row; the JSON document."""
    only = set(args.only) if args.only is not None else set(ROWS)
    doc: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="brake-bench-") as tmpdir:
        tmp = Path(tmpdir)
        if "sim" in only:
            LOG.info("rows 1-2: simulated time")
            cases = [StopCase.on(r, p) for p in (0.01, 0.001) for r in ("dry", "icy")]
            doc["stops"] = bench_stops(cases, args.repeats)
        if "codec" in only:
            LOG.info("row 3: codec")
            doc["codec"] = bench_codec(args.repeats, args.codec_number)
        if "udp" in only:
            LOG.info("rows 4-5: udp_multicast in a private namespace")
            doc["udp_multicast"] = bench_udp(args, tmp)
        if "vcan" in only:
            LOG.info("rows 4-5: vcan in the VM")
            doc["vcan"] = bench_vcan(args, tmp)
        if "study" in only:
            LOG.info("row 6: brake-study")
            doc["study"] = bench_study(args, tmp)
        if "profile" in only:
            LOG.info("row 7: where the time goes (cProfile)")
            doc["profile"] = bench_profile()
        if "secoc" in only:
            LOG.info("row 8: SecOC per frame and per stop")
            doc["secoc"] = bench_secoc(args.repeats, args.codec_number)
        if "instructions" in only:
            LOG.info("row 9: instructions per stop (valgrind)")
            doc["instructions"] = bench_instructions()
    return BenchResults(
        date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        machine=machine(),
        settings={k: v for k, v in vars(args).items() if k not in ("out", "debug")},
        **doc,
    )


def previous_page(page: Path) -> str | None:
    """The ``BENCHMARKS.md`` at ``page`` that the run replaces, whose notes it keeps
    (:func:`tools.bench.report.keep_notes`); None if there is none.

    Raises
    ------
    OSError
        It cannot be read (or is not a regular file, or is larger than
        :data:`PAGE_MAX_BYTES`) or is not UTF-8: :func:`main` checks it before the first row.
    """
    try:
        return read_regular_text(page, PAGE_MAX_BYTES)
    except FileNotFoundError:
        return None
    except OSError as exc:
        reason = exc.strerror or exc
        raise OSError(f"--out {page}: {reason}: its notes cannot be kept; move it away") from None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmarks and write ``BENCHMARKS.md`` and ``benchmarks.json``."""
    parser = build_parser()
    args = parse_checked(parser, argv, lambda parsed: unused_row_flag(parsed, parser))
    logging.basicConfig(level=logging.DEBUG if args.debug else logging.INFO, format="%(message)s")
    out = Path(args.out)
    try:
        check_vcan_script(args, parser)
    except ValueError as exc:  # before any benchmark: each row takes minutes
        print(f"brake-bench: error: {exc}", file=sys.stderr)
        return 1
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OSError(f"--out {args.out}: cannot create it ({exc.strerror or exc})") from exc
        page = out / "BENCHMARKS.md"
        # A name in the way (a directory benchmarks.json) is found now, not after minutes.
        for path in (out / "benchmarks.json", page):
            check_output_file(path, "--out", replaced=True)  # both replaced whole
        # A previous page whose notes cannot be kept is refused now; read again at the end, so notes
        # edited during the run are kept.
        previous_page(page)
        # Its subprocesses and what they started ended (run_child), its temporary files removed.
        with stop_signals_raise():
            doc = run(args)
        # The page first: one whose notes can no longer be kept leaves both files as they were.
        text = keep_notes(previous_page(page), render(doc))
        write_json(out / "benchmarks.json", doc)
        write_text_atomic(page, text)
    except StopSignalError as exc:
        print(f"brake-bench: {exc}: BENCHMARKS.md and benchmarks.json not written", file=sys.stderr)
        return exc.exit_code
    except (OSError, RuntimeError, RecordError, VbusError, subprocess.CalledProcessError) as exc:
        if args.debug:
            raise
        print(f"brake-bench: error: {exc}", file=sys.stderr)
        return 1
    print(
        f"brake-bench: wrote {out / 'BENCHMARKS.md'} and {out / 'benchmarks.json'}", file=sys.stderr
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
