"""`python -m tools.bench`: the same as `brake-bench`."""

import sys

from tools.bench.cli import main

sys.exit(main())
