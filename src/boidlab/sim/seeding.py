"""Seeds: one root per run, independent child streams for each purpose."""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from boidlab.core.errors import BoidlabError


class Purpose(IntEnum):
    """Separate streams, so that evaluating never replays a training episode."""

    TRAIN = 0
    EVAL = 1


class Streams:
    """The three generators of one episode: start state, leader path, policies.

    Keeping the leader's stream apart means every policy evaluated with the same
    seed meets the same leader flight.
    """

    def __init__(self, seed_sequence: np.random.SeedSequence) -> None:
        init, leader, policy = seed_sequence.spawn(3)
        self.init = np.random.default_rng(init)
        self.leader = np.random.default_rng(leader)
        self.policy = np.random.default_rng(policy)


def check_seed(seed: object) -> int:
    """``seed`` as an int if it is a whole number >= 0 (a NumPy integer too); else a
    BoidlabError naming it."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise BoidlabError(f"a seed must be a whole number of at least 0, got {seed!r}")
    return int(seed)


def episode_streams(seed: int, purpose: Purpose, n_episodes: int) -> list[Streams]:
    """Streams for ``n_episodes`` episodes of a run with root ``seed``."""
    seed = check_seed(seed)
    root = np.random.SeedSequence(entropy=seed, spawn_key=(int(purpose),))
    return [Streams(ss) for ss in root.spawn(n_episodes)]


def episode_stream(seed: int, purpose: Purpose, index: int) -> Streams:
    """The streams of episode ``index`` alone: ``episode_streams(seed, purpose, n)[index]``."""
    seed = check_seed(seed)
    return Streams(np.random.SeedSequence(entropy=seed, spawn_key=(int(purpose), int(index))))
