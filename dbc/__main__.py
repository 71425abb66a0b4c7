"""``python -m dbc``: print the shipped ``brake.dbc`` so any tool can read the wire contract.

An installed package has no repository path to point ``cantools decode`` at; this prints the
file's text (default) or, with ``--path``, where it lies on disk::

    candump -L vcan0 | python -m cantools decode "$(python -m dbc --path)"
    python -m dbc > brake.dbc
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib import resources


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``python -m dbc``."""
    parser = argparse.ArgumentParser(
        prog="python -m dbc",
        description="Print the shipped brake.dbc (the wire contract), or its path.",
        epilog='e.g. candump -L vcan0 | python -m cantools decode "$(python -m dbc --path)"',
    )
    parser.add_argument(
        "--path", action="store_true", help="print the file's path instead of its text"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Print the DBC (or its path); 1 with one line on stderr when it cannot be read."""
    args = build_parser().parse_args(argv)
    dbc_file = resources.files("dbc").joinpath("brake.dbc")
    if args.path:
        with resources.as_file(dbc_file) as path:
            if not path.is_file():
                print(f"python -m dbc: error: {path} is not a file", file=sys.stderr)
                return 1
            print(path)
        return 0
    try:
        sys.stdout.write(dbc_file.read_text(encoding="utf-8"))
    except OSError as exc:
        print(f"python -m dbc: error: cannot read brake.dbc: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
