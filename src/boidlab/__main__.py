"""``python -m boidlab``: the same program as ``boidlab``."""

import sys

from boidlab.cli.main import main

sys.exit(main())
