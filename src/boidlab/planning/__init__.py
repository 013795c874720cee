"""Planning: uniform cost search through mazes and the leader that flies the plan."""
