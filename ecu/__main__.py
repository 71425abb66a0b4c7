"""`python -m ecu`: the ecu process; the command line lives in `tools.nodes.ecu_cli`."""

import sys

from tools.nodes.ecu_cli import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
