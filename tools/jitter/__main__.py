"""`python -m tools.jitter`: the same as `brake-jitter`."""

import sys

from tools.jitter.cli import main

sys.exit(main())
