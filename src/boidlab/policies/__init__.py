"""Policies: learned (linear Q), rule-based (Reynolds) and random, behind one interface."""

from boidlab.policies.base import Controls, Policy
from boidlab.policies.qlearning import LinearQPolicy, QConfig
from boidlab.policies.random import RandomPolicy
from boidlab.policies.rules import FollowerRulesConfig, FollowerRulesPolicy

POLICY_NAMES = ("q", "rules", "random")

__all__ = [
    "POLICY_NAMES",
    "Controls",
    "FollowerRulesConfig",
    "FollowerRulesPolicy",
    "LinearQPolicy",
    "Policy",
    "QConfig",
    "RandomPolicy",
]
