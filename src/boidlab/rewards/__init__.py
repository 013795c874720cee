"""Rewards: local signals computed from the world before and after a step."""

from boidlab.rewards.flock import FlockReward
from boidlab.rewards.follow import FollowReward
from boidlab.rewards.maze import MazeReward

__all__ = ["FlockReward", "FollowReward", "MazeReward"]
