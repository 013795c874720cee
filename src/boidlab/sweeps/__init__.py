"""Sweeps: a grid of settings times seeds, run locally or on a Ray cluster.

``boidlab sweep SPEC.toml [--backend local|ray] [--workers K] [--out DIR]``;
the file format is in :mod:`boidlab.sweeps.spec`.
"""

from boidlab.sweeps.runner import run_sweep, summary_markdown, write_tables
from boidlab.sweeps.spec import SweepSpec, Trial, load_spec, parse_spec
from boidlab.sweeps.trials import run_trial

__all__ = [
    "SweepSpec",
    "Trial",
    "load_spec",
    "parse_spec",
    "run_sweep",
    "run_trial",
    "summary_markdown",
    "write_tables",
]
