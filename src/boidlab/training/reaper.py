"""Imported first by the server that boidlab's worker processes are forked from.

That server (multiprocessing's ``forkserver``) is a child of the command that started
the pools; this import asks the kernel to kill it when that command dies, however it
dies, so that it cannot live on with its workers after a ``kill -9``. In any other
process (the command itself included) importing this module does nothing.
"""

from __future__ import annotations

import os

from boidlab.training.parallel import DRIVER_ENV, die_with_parent

if os.environ.get(DRIVER_ENV) == str(os.getppid()):
    die_with_parent()
