"""The tasks: follow the leader, flock, follow through a maze, the obstacle course; each a
configuration, a task (rewards and metrics) and its setups, training and evaluation."""
