"""``brake-keygen FILE`` (also ``python -m tools.nodes.secoc_keygen``): a new SecOC key file.

Writes one random AES-128 key as 32 hex digits to FILE with mode 0600, and refuses to
overwrite an existing file (a key replaced under a running pair of nodes would make every
frame fail authentication). A key is not written into a directory that ``brake-ecu`` and
``brake-plant`` would refuse to keep its freshness state in (one that group or others can
write, or owned by another user, or under such a directory:
:func:`vbus.secoc_store.check_state_directory`): the same one ``error:`` line, now. Give the
same file (or a copy, mode 0600) to ``--secoc-key`` of ``brake-ecu`` and ``brake-plant``; a
new key starts every freshness value at 0.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from vbus.secoc_store import (
    SecOcError,
    check_state_directory,
    create_key_file,
    fingerprint,
    state_path,
)

PROG = "brake-keygen"


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``brake-keygen``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Create a SecOC key file (32 hex digits, mode 0600) for --secoc-key.",
        epilog="e.g. brake-keygen brake.key && brake-ecu --secoc-key brake.key ...",
    )
    parser.add_argument("file", metavar="FILE", help="the key file to create (must not exist)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Create the key file; 1 with one ``error:`` line if it cannot."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    try:
        # The directory the freshness state will be kept in: refused now, not at first use.
        check_state_directory(state_path(args.file).parent)
        key = create_key_file(args.file)
    except SecOcError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    print(
        f"{PROG}: wrote {args.file} (key fingerprint {fingerprint(key)[:16]}; freshness "
        f"state will be kept in {state_path(args.file)})",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
