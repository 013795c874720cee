"""``python -m boidlab``: the same program as ``boidlab``."""

import sys

from boidlab.cli.main import main

if __name__ == "__main__":  # not when a worker process imports it
    sys.exit(main())
