"""Files boidlab writes and reads: atomic writes, weights, trajectories."""
