"""The ``boidlab`` command-line program."""
