"""The authors' linear Q-learner: one learning bird in each of B worlds.

It differs from boidlab's :class:`boidlab.policies.LinearQPolicy` in the choices
their code made, not in the update itself (equation 7, :func:`td_update`): the
greedy choice breaks ties towards the largest action (their ``max`` over
(Q, action) pairs), the step size eta0 / sqrt(t) counts t in actions chosen (their
counter ticks in ``getAction``), and weights are kept by feature name. Exploration
draws come from each world's own generator as boidlab's do
(:func:`exploration_draws`), so a world flies the same in any batch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from boidlab.core.errors import BoidlabError
from boidlab.policies.qlearning import exploration_draws, td_update


class AuthorsLearners:
    """B learners (one a world) epsilon-greedy over w . phi(s, a), learning by
    :meth:`update`. What training learns: ``weights_`` (B, F) and ``n_choices_``."""

    def __init__(
        self,
        feature_names: Sequence[str],
        weights: Sequence[Mapping[str, float] | None],
        *,
        epsilon: float = 0.0,
        gamma: float = 0.0,
        eta0: float = 0.1,
    ) -> None:
        self.feature_names = tuple(feature_names)
        self.epsilon = epsilon
        self.gamma = gamma
        self.eta0 = eta0
        rows = []
        for w in weights:
            w = w or {}
            unknown = sorted(set(w) - set(self.feature_names))
            if unknown:
                raise BoidlabError(
                    f"no feature {unknown[0]!r} here; the features are "
                    f"{', '.join(self.feature_names)}"
                )
            rows.append([float(w.get(f, 0.0)) for f in self.feature_names])
        self.weights_ = np.array(rows, dtype=np.float64).reshape(len(rows), -1)
        self.n_choices_ = 0

    def draws(
        self, rngs: Sequence[np.random.Generator], deciders: int, n_actions: int
    ) -> tuple[NDArray[np.bool_], NDArray[np.intp]]:
        """Each world's exploration draws for a step in which ``deciders`` of its birds
        decide (this learner's and any other's that shares the world's stream): who
        explores and the uniform action each would take, (B, deciders)."""
        b = len(rngs)
        explore = np.empty((b, deciders), dtype=bool)
        uniform = np.empty((b, deciders), dtype=np.intp)
        for w, rng in enumerate(rngs):
            exploration_draws(
                deciders, self.epsilon, rng, out=(explore[w], uniform[w]), n_actions=n_actions
            )
        return explore, uniform

    def choose(
        self, phi: NDArray[np.float64], explore: NDArray[np.bool_], uniform: NDArray[np.intp]
    ) -> NDArray[np.intp]:
        """(B,) actions from features phi (B, A, F): the uniform one where ``explore``
        (B,), else the greedy one, ties going to the highest index."""
        self.n_choices_ += 1
        greedy = greedy_last((phi @ self.weights_[:, :, None])[..., 0])
        return np.where(explore, uniform, greedy)

    def update(
        self,
        phi_sa: NDArray[np.float64],
        rewards: NDArray[np.float64],
        next_phi: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Equation (7) for each world's transition: phi_sa (B, F) the features scored
        for the action taken, rewards (B,), ``next_phi`` (B, A, F) the next state's.
        Returns the TD errors (B,)."""
        b = phi_sa.shape[0]
        next_values = (next_phi @ self.weights_[:, :, None])[..., 0].max(axis=-1)
        steps = np.full((b, 1), self.eta0 / np.sqrt(max(self.n_choices_, 1)))
        self.weights_, td = td_update(
            self.weights_,
            phi_sa[:, None, :],
            rewards[:, None],
            next_values[:, None],
            self.gamma,
            steps,
        )
        return td[:, 0]  # type: ignore[no-any-return]

    def weights_of(self, world: int) -> dict[str, float]:
        """World ``world``'s weights as their code keeps them: feature name -> weight."""
        return dict(zip(self.feature_names, map(float, self.weights_[world]), strict=True))


def greedy_last(q_values: NDArray[np.float64]) -> NDArray[np.intp]:
    """The index of the largest Q-value along the last axis, the last one on a tie."""
    a = q_values.shape[-1]
    return a - 1 - np.argmax(q_values[..., ::-1], axis=-1)  # type: ignore[no-any-return]
