"""`python -m tools.study`: the same as `brake-study`."""

import sys

from tools.study.cli import main

sys.exit(main())
