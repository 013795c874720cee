"""Q-learning with a linear function approximator (Section 4.2.1).

Q(s, a; w) = w . phi(s, a). After each transition (s, a, r, s') the weights
move by equation (7)::

    w <- w - eta_t [Q(s, a; w) - (r + gamma max_a' Q(s', a'; w))] phi(s, a)

with eta_t = eta0 / sqrt(t), t the number of updates so far (docs/paper.md: the
text's "0.1 sqrt(t)" is a misprint). Actions are epsilon-greedy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from boidlab.core.actions import N_ACTIONS, decode
from boidlab.core.config import doc, require_positive, require_probability
from boidlab.features.base import FeatureSet, Snapshot
from boidlab.policies.base import Controls, Policy


@dataclass(frozen=True)
class QConfig:
    """Settings of the linear Q-learner."""

    gamma: float = doc("Discount factor gamma (Section 4.2.1: 0.75).", 0.75)
    eta0: float = doc("Step size scale: eta_t = eta0 / sqrt(t), t = updates so far.", 0.1)
    epsilon: float = doc("Exploration rate while training (epsilon-greedy).", 0.2)

    def __post_init__(self) -> None:
        require_probability("q", gamma=self.gamma, epsilon=self.epsilon)
        require_positive("q", eta0=self.eta0)


def greedy_actions(q_values: NDArray[np.float64]) -> NDArray[np.intp]:
    """argmax over the last axis of (M, 91) Q-values; ties go to the lowest index."""
    return np.argmax(q_values, axis=-1)


def epsilon_greedy(
    q_values: NDArray[np.float64], epsilon: float, rng: np.random.Generator
) -> NDArray[np.intp]:
    """Greedy actions, each replaced by a uniform one with probability ``epsilon``.

    Draws exactly 2 M numbers from ``rng`` whatever ``epsilon`` is, so runs at
    different epsilons consume the generator alike.
    """
    explore, uniform = exploration_draws(q_values.shape[0], epsilon, rng)
    return np.where(explore, uniform, greedy_actions(q_values))


def exploration_draws(
    m: int,
    epsilon: float,
    rng: np.random.Generator,
    out: tuple[NDArray[np.bool_], NDArray[np.intp]] | None = None,
    n_actions: int = N_ACTIONS,
) -> tuple[NDArray[np.bool_], NDArray[np.intp]]:
    """The random part of epsilon-greedy for M birds: who explores (M,) and the uniform
    action each would take (M,), out of ``n_actions``; always 2 M draws, in this order.
    ``out``: two arrays (M,) to write them into (a batch's rows), returned."""
    if m == 1:  # the same two numbers as the size-1 draws, at a third of their cost
        explore, uniform = out if out is not None else (np.empty(1, bool), np.empty(1, np.intp))
        explore[0] = rng.random() < epsilon
        uniform[0] = rng.integers(0, n_actions)
        return explore, uniform
    drawn = rng.random(m) < epsilon, rng.integers(0, n_actions, size=m)
    if out is None:
        return drawn
    out[0][:], out[1][:] = drawn
    return out


def td_update(
    weights: NDArray[np.float64],
    phi_sa: NDArray[np.float64],
    rewards: NDArray[np.float64],
    next_values: NDArray[np.float64],
    gamma: float,
    step_sizes: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Equation (7) for M transitions that share the weights, or for B learners at once.

    weights: (F,); phi_sa: (M, F) features of the actions taken; rewards: (M,);
    next_values: (M,) max_a' Q(s', a'); step_sizes: (M,) eta for each transition.
    All TD errors are taken with the same weights (the birds moved at once).
    Returns the new weights (F,) and the TD errors Q(s, a) - target (M,). With
    leading axes (weights (B, F), the others (B, M, ...)) each of B learners learns
    from its own M transitions, as each would alone.
    """
    if weights.ndim == 1:
        td = phi_sa @ weights - (rewards + gamma * next_values)
        return weights - (step_sizes * td) @ phi_sa, td
    td = (phi_sa @ weights[..., None])[..., 0] - (rewards + gamma * next_values)
    return weights - ((step_sizes * td)[..., None, :] @ phi_sa)[..., 0, :], td


class FeatureLearner(Policy):
    """A policy that picks epsilon-greedily over Q-values of per-action features phi
    (M, 91, F) and, while ``learning``, learns from each transition as it goes.

    The protocol every learner shares: :meth:`act_on_features` first learns from
    the last step's transition (its features, the rewards :meth:`observe` got,
    and these features as the next state's), then acts; :meth:`end_episode`
    closes the episode from its final features (episodes end on time, so the
    last transition bootstraps). Subclasses give :meth:`q_from_features` and
    :meth:`_learn_from`, and set ``feature_set``, ``epsilon`` and ``learning``.
    """

    feature_set: FeatureSet
    epsilon: float
    learning: bool
    _pending_phi: NDArray[np.float64] | None = None
    _pending_rewards: NDArray[np.float64] | None = None

    def q_from_features(self, phi: NDArray[np.float64]) -> NDArray[np.float64]:
        """(M, 91) Q-values from the features phi (M, 91, F)."""
        raise NotImplementedError

    def _learn_from(self, next_phi: NDArray[np.float64], final: bool) -> None:
        """Learn from the pending transitions, ``next_phi`` (M, 91, F) being where they
        led (``final``: the episode's last)."""
        raise NotImplementedError

    def q_values(self, snapshot: Snapshot, birds: NDArray[np.intp]) -> NDArray[np.float64]:
        """(M, 91) Q-values of every action for every bird."""
        return self.q_from_features(self.feature_set(snapshot, birds))

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        return self.act_on_features(self.feature_set(snapshot, birds), rng)

    def act_on_features(self, phi: NDArray[np.float64], rng: np.random.Generator) -> Controls:
        """Controls from the features phi (M, 91, F) of the birds' actions.

        What :meth:`act` does once the features are computed; an environment
        loop (``boidlab.envs``) calls it with the features the environment reports.
        """
        if self.learning and self._pending_rewards is not None:
            self._learn_from(phi, final=False)
        self._pending_phi = self._pending_rewards = None
        actions = epsilon_greedy(self.q_from_features(phi), self.epsilon, rng)
        if self.learning:
            self._pending_phi = phi[np.arange(phi.shape[0]), actions]
        turns, speed_changes = decode(actions)
        return Controls(turns, speed_changes, actions)

    def observe(self, rewards: NDArray[np.float64]) -> None:
        if self.learning:
            self._pending_rewards = np.asarray(rewards, dtype=np.float64)

    def end_episode(self, snapshot: Snapshot, birds: NDArray[np.intp]) -> None:
        self.end_episode_on_features(self.feature_set(snapshot, birds))

    def end_episode_on_features(self, phi: NDArray[np.float64]) -> None:
        """Close the episode from the final features phi (M, 91, F)."""
        if self.learning and self._pending_rewards is not None:
            self._learn_from(phi, final=True)
        self._pending_phi = self._pending_rewards = None

    def reset_td_stats(self) -> None:
        """Forget the TD errors collected so far (call at the start of an episode)."""
        self._td_abs_sum = 0.0
        self._td_count = 0

    @property
    def mean_abs_td(self) -> float:
        """Mean |TD error| since the last :meth:`reset_td_stats` (nan if none)."""
        return self._td_abs_sum / self._td_count if self._td_count else float("nan")


class LinearQPolicy(FeatureLearner):
    """Epsilon-greedy over w . phi(s, a); learns online when ``learning`` is True.

    What training learns carries a trailing underscore: ``weights_`` (F,) and
    ``n_updates_``. Several birds may share one learner: their transitions of a
    step are applied together, counting one update each.
    """

    name = "q"

    def __init__(
        self,
        feature_set: FeatureSet,
        weights: ArrayLike | None = None,
        *,
        epsilon: float = 0.0,
        config: QConfig | None = None,
        learning: bool = False,
        n_updates: int = 0,
    ) -> None:
        self.feature_set = feature_set
        self.config = config or QConfig()
        self.epsilon = epsilon
        self.learning = learning
        f = feature_set.n_features
        self.weights_ = np.zeros(f) if weights is None else np.array(weights, dtype=np.float64)
        if self.weights_.shape != (f,):
            raise ValueError(f"{feature_set.name} has {f} features, got weights {weights!r}")
        self.n_updates_ = int(n_updates)
        self._kept: NDArray[np.float64] | None = None  # scratch of the compiled kernel
        self.reset_td_stats()

    def q_from_features(self, phi: NDArray[np.float64]) -> NDArray[np.float64]:
        return phi @ self.weights_

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        """As :meth:`FeatureLearner.act`; where the feature set has a compiled decision
        kernel, features, choice and the TD target come from it without the (M, 91, F)
        array (one pass, or two while learning: the target with the weights before the
        update, the choice with the weights after it, as the reference does)."""
        decide = self._fast_decide()
        if decide is None:
            return super().act(snapshot, birds, rng)
        from boidlab.features.fast import decide_again

        learn = self.learning and self._pending_rewards is not None
        explore, uniform = exploration_draws(birds.shape[0], self.epsilon, rng)
        override = np.where(explore, uniform, -1)
        if learn:
            _, _, best, kept = decide(
                snapshot, birds, self.weights_, override, keep=True, out=self._kept
            )
            self._kept = kept
            self._learn(best)
            greedy, chosen, _ = decide_again(kept, self.weights_, override)
        else:
            greedy, chosen, _, _ = decide(snapshot, birds, self.weights_, override)
        self._pending_phi = self._pending_rewards = None
        actions = np.where(explore, uniform, greedy)
        if self.learning:
            self._pending_phi = chosen
        turns, speed_changes = decode(actions)
        return Controls(turns, speed_changes, actions)

    def _fast_decide(self) -> Callable[..., Any] | None:
        """The compiled decision kernel of this feature set, or None."""
        if self.feature_set.kernel != "flock_v1" or self.feature_set.fast is None:
            return None
        from boidlab.features.fast import flock_v1_decide

        return flock_v1_decide

    def _learn_from(self, next_phi: NDArray[np.float64], final: bool) -> None:
        self._learn((next_phi @ self.weights_).max(axis=1))

    def _learn(self, next_values: NDArray[np.float64]) -> None:
        assert self._pending_phi is not None and self._pending_rewards is not None
        m = next_values.shape[0]
        t = self.n_updates_ + 1 + np.arange(m)
        steps = self.config.eta0 / np.sqrt(t)
        self.weights_, td = td_update(
            self.weights_,
            self._pending_phi,
            self._pending_rewards,
            next_values,
            self.config.gamma,
            steps,
        )
        self.n_updates_ += m
        self._td_abs_sum += float(np.abs(td).sum())
        self._td_count += m

    def frozen_copy(self) -> LinearQPolicy:
        """A greedy copy of the current weights that does not learn."""
        return LinearQPolicy(self.feature_set, self.weights_.copy(), n_updates=self.n_updates_)
