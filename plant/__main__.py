"""`python -m plant`: the plant process; the command line lives in `tools.nodes.plant_cli`."""

import sys

from tools.nodes.plant_cli import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
