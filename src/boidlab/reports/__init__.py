"""``boidlab reproduce``: each experiment's run and report section, the report page, and
the committed run's pages."""
