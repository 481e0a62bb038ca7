"""``python -m sims.bench``: the controllers' benchmark (:mod:`sims.bench.controllers`)."""

import sys

from .controllers import main

sys.exit(main())
