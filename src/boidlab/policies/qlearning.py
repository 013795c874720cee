"""Q-learning with a linear function approximator (Section 4.2.1).

Q(s, a; w) = w . phi(s, a). After each transition (s, a, r, s') the weights
move by equation (7)::

    w <- w - eta_t [Q(s, a; w) - (r + gamma max_a' Q(s', a'; w))] phi(s, a)

with eta_t = eta0 / sqrt(t), t the number of updates so far (docs/paper.md: the
text's "0.1 sqrt(t)" is a misprint). Actions are epsilon-greedy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from boidlab.core.actions import ACTION_SPEED_CHANGES, ACTION_TURNS, N_ACTIONS, decode
from boidlab.core.batch import FlockBatch
from boidlab.core.config import check_fields, doc, require_positive, require_probability
from boidlab.core.errors import ConfigError
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig
from boidlab.features import get_feature_set
from boidlab.features.base import BatchFeatures, FeatureSet, Snapshot
from boidlab.policies.base import BatchTeam, Controls, Policy


@dataclass(frozen=True)
class QConfig:
    """Settings of the linear Q-learner."""

    gamma: float = doc("Discount factor gamma (Section 4.2.1: 0.75).", 0.75)
    eta0: float = doc("Step size scale: eta_t = eta0 / sqrt(t), t = updates so far.", 0.1)
    epsilon: float = doc("Exploration rate while training (epsilon-greedy).", 0.2)

    def __post_init__(self) -> None:
        check_fields(self, "q")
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


def learning_step(
    weights: NDArray[np.float64],
    n_updates: int | NDArray[np.int64],
    phi_sa: NDArray[np.float64],
    rewards: NDArray[np.float64],
    next_values: NDArray[np.float64],
    config: QConfig,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One learner's step from its M pending transitions (:func:`td_update` with
    eta_t = eta0 / sqrt(t), t counting on from ``n_updates``, one per transition), or B
    learners' at once (weights (B, F), ``n_updates`` (B,), the others (B, M, ...)).
    Returns the new weights and the TD errors."""
    m = next_values.shape[-1]
    t = np.asarray(n_updates)[..., None] + 1 + np.arange(m)
    steps = config.eta0 / np.sqrt(t)
    return td_update(weights, phi_sa, rewards, next_values, config.gamma, steps)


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

    @property
    def td_finite(self) -> bool:
        """Whether every TD error since the last :meth:`reset_td_stats` was finite."""
        return bool(np.isfinite(self._td_abs_sum))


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

    @classmethod
    def fresh(cls, features: str, q: QConfig) -> LinearQPolicy:
        """A learner that has learned nothing yet: zero weights over the feature set
        called ``features``, learning with the settings ``q`` and exploring at their
        epsilon (what training starts from)."""
        return cls(get_feature_set(features), epsilon=q.epsilon, config=q, learning=True)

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
        from boidlab.policies.linear_kernels import decide_again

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
        if not _fused(self.feature_set):
            return None
        from boidlab.policies.linear_kernels import flock_v1_decide

        return flock_v1_decide

    def _learn_from(self, next_phi: NDArray[np.float64], final: bool) -> None:
        self._learn((next_phi @ self.weights_).max(axis=1))

    def _learn(self, next_values: NDArray[np.float64]) -> None:
        assert self._pending_phi is not None and self._pending_rewards is not None
        self.weights_, td = learning_step(
            self.weights_,
            self.n_updates_,
            self._pending_phi,
            self._pending_rewards,
            next_values,
            self.config,
        )
        m = next_values.shape[0]
        self.n_updates_ += m
        self._td_abs_sum += float(np.abs(td).sum())
        self._td_count += m

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """Linear Q-learners on one feature set with a batched form, in every world at
        once (:class:`LinearQTeam`); else world by world."""
        team = LinearQTeam.of(policies, birds, maze)
        return team if team is not None else super().batched(policies, birds, roles, maze)

    def frozen_copy(self) -> LinearQPolicy:
        """A greedy copy of the current weights that does not learn."""
        return LinearQPolicy(self.feature_set, self.weights_.copy(), n_updates=self.n_updates_)


class TailAverage:
    """Polyak-Ruppert averaging of a linear learner's weights over a stage's last episodes.

    The last iterate of a stochastic approximation carries the noise of its last few
    episodes. That matters for a small weight: flock-v5's leader weight swings by about
    its own size over the crowd stage (a standard deviation of 0.2 to 0.33 over the last
    40 episodes, about a mean of -0.3 to -0.7), so the value a seed ends with is a draw
    from that swing; the mean of the iterates over many episodes is not.

    Of a stage of ``episodes`` episodes, the weights each of the last
    ``ceil(share * episodes)`` leaves ``learner`` with are summed (:meth:`add`, after
    every episode); :meth:`apply` gives the learner their mean. It changes nothing the
    learner does while it trains: only the weights it ends with. ``share`` 0 averages
    nothing; a share for a learner that is not a :class:`LinearQPolicy` is a
    ConfigError before the stage trains.
    """

    def __init__(self, episodes: int, share: float, learner: Policy) -> None:
        if share and not isinstance(learner, LinearQPolicy):
            raise ConfigError(
                "averaging the weights (flock.average_last) needs the linear Q-learner, "
                f"not {learner.name}"
            )
        self.first = episodes - math.ceil(share * episodes)
        self.learner = learner
        self._sum: NDArray[np.float64] | None = None
        self._count = 0

    def add(self, episode: int) -> None:
        """After the stage's episode ``episode`` (from 0): count the learner's weights if
        it is one of the last."""
        if episode < self.first:  # never, with a share of 0
            return
        w = self.learner.weights_
        self._sum = w.copy() if self._sum is None else self._sum + w
        self._count += 1

    def apply(self) -> NDArray[np.float64] | None:
        """Give the learner the mean of the weights counted (none counted: as it is).
        Returns the weights it had before, which the same training without the average
        ends with (None where nothing was counted)."""
        if self._sum is None:
            return None
        last = self.learner.weights_.copy()
        self.learner.weights_ = self._sum / self._count
        return last


def _fused(feature_set: FeatureSet) -> bool:
    """Whether the set's features, Q-values and choice run as one compiled decision
    (:mod:`boidlab.policies.linear_kernels`: flock-v1 on the fast path)."""
    return feature_set.name == "flock-v1" and feature_set.fast is not None


@dataclass
class LinearQTeam:
    """:class:`LinearQPolicy` learners of one feature set in every world of a batch,
    each world's own (weights (B, F), its update count and pending transition): what
    :meth:`LinearQPolicy.act`, ``observe`` and ``end_episode`` do alone, with the set's
    batched features (:attr:`FeatureSet.batch`) and :func:`learning_step` over the
    worlds. ``features``: the batched form it decides on (the set's own, or a sensed
    one: :class:`boidlab.policies.noisy.NoisyPolicy`); ``sensors``: those to reset when
    the episode ends (a sensor senses the final state even where nothing learns)."""

    birds: NDArray[np.intp]
    policies: list[LinearQPolicy]
    features: BatchFeatures
    maze: Maze | None
    fused: bool
    learning: bool
    weights: NDArray[np.float64]
    n_updates: NDArray[np.int64]
    sensors: list[Any] = field(default_factory=list)
    pending_phi: NDArray[np.float64] | None = None
    pending_rewards: NDArray[np.float64] | None = None
    td_sums: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    td_counts: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    @classmethod
    def of(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        maze: Maze | None,
        features: BatchFeatures | None = None,
        sensors: Sequence[Any] = (),
    ) -> LinearQTeam | None:
        """The team of ``policies`` (one a world), or None where they cannot act as one
        (not all linear Q-learners of one feature set, config and learning; or the set
        has no batched form on this path and no ``features`` are given)."""
        first = policies[0]
        if not isinstance(first, LinearQPolicy):
            return None
        for p in policies:
            if not (
                type(p) is type(first)
                and p.feature_set.name == first.feature_set.name
                and p.config == first.config
                and p.learning == first.learning
            ):
                return None
        learners: list[LinearQPolicy] = list(policies)  # type: ignore[arg-type]
        fused = features is None and _fused(first.feature_set)
        features = features if features is not None else first.feature_set.batch
        if features is None:
            return None
        b = len(learners)
        return cls(
            birds,
            learners,
            features,
            maze,
            fused,
            first.learning,
            np.stack([p.weights_ for p in learners]),
            np.array([p.n_updates_ for p in learners], np.int64),
            list(sensors),
            td_sums=np.zeros(b),  # |TD| summed update by update, as alone
            td_counts=np.zeros(b, np.int64),
        )

    def _learn(self, next_values: NDArray[np.float64]) -> None:
        """:meth:`LinearQPolicy._learn` in every world (next values (B, M))."""
        assert self.pending_phi is not None and self.pending_rewards is not None
        config = self.policies[0].config
        self.weights, td = learning_step(
            self.weights,
            self.n_updates,
            self.pending_phi,
            self.pending_rewards,
            next_values,
            config,
        )
        m = next_values.shape[1]
        self.n_updates += m
        self.td_sums += np.abs(td).sum(axis=1)
        self.td_counts += m

    def controls(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        actions = self.actions(batch, predicted, rngs, world)
        return ACTION_TURNS[actions], ACTION_SPEED_CHANGES[actions]

    def actions(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        rngs: Sequence[np.random.Generator],
        world: WorldConfig,
    ) -> NDArray[np.intp]:
        """The actions (B, M) in every world, each world's draws from its own stream,
        learning first where the policies learn: :meth:`LinearQPolicy.act` world by
        world."""
        b, m = batch.shape[0], self.birds.shape[0]
        explore = np.empty((b, m), bool)
        uniform = np.empty((b, m), np.intp)
        for w, (p, rng) in enumerate(zip(self.policies, rngs, strict=True)):
            exploration_draws(m, p.epsilon, rng, out=(explore[w], uniform[w]))
        if self.fused:
            return self._fused_actions(batch, predicted, world, explore, uniform)
        # FeatureLearner.act_on_features on the (M, 91, F) features of each world
        phi = self.features(batch, predicted, self.birds, world, self.maze)
        values = np.matmul(phi, self.weights[:, None, :, None])[..., 0]
        if self.learning and self.pending_rewards is not None:
            self._learn(values.max(axis=2))
            values = np.matmul(phi, self.weights[:, None, :, None])[..., 0]
        actions = np.where(explore, uniform, np.argmax(values, axis=-1))
        if self.learning:
            rows = np.arange(b)[:, None], np.arange(m)[None, :]
            self.pending_phi, self.pending_rewards = phi[rows[0], rows[1], actions], None
        return actions

    def _fused_actions(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        world: WorldConfig,
        explore: NDArray[np.bool_],
        uniform: NDArray[np.intp],
    ) -> NDArray[np.intp]:
        """:meth:`actions` through flock-v1's compiled decision (the fast path of
        :meth:`LinearQPolicy.act`): the target with the weights before the update, the
        choice with the weights after it."""
        from boidlab.policies import linear_kernels as k

        override = np.where(explore, uniform, -1)
        args = (batch.positions, batch.headings, batch.speeds, predicted, self.birds)
        args = (*args, batch.leader, world, self.weights, override)  # type: ignore[assignment]
        if not self.learning:
            return np.where(explore, uniform, k.batch_flock_v1_actions(*args))  # type: ignore[arg-type]
        if self.pending_rewards is not None:
            _, _, best, kept = k.batch_flock_v1_decide(*args, keep=True)  # type: ignore[arg-type]
            self._learn(best)
            greedy, chosen, _ = k.batch_decide_again(kept, self.weights, override)
        else:
            greedy, chosen, _, _ = k.batch_flock_v1_decide(*args)  # type: ignore[arg-type]
        self.pending_phi, self.pending_rewards = chosen, None
        return np.where(explore, uniform, greedy)

    def observe(self, rewards: NDArray[np.float64]) -> None:
        """The rewards (B, M) of the last controls."""
        if self.learning:
            self.pending_rewards = rewards

    def finish(self, batch: FlockBatch, predicted: NDArray[np.float64], world: WorldConfig) -> None:
        """``end_episode`` in every world: learn from the final state, then leave each
        policy as its episode alone would have left it."""
        learns = self.learning and self.pending_rewards is not None
        if learns or self.sensors:  # a sensor senses even to learn nothing
            phi = self.features(batch, predicted, self.birds, world, self.maze)
        if learns:  # FeatureLearner.end_episode: (phi @ w).max over the actions
            self._learn(np.matmul(phi, self.weights[:, None, :, None])[..., 0].max(axis=2))
        if self.learning:
            for w, p in enumerate(self.policies):
                p.weights_ = self.weights[w].copy()
                p.n_updates_ = int(self.n_updates[w])
                p._td_abs_sum, p._td_count = float(self.td_sums[w]), int(self.td_counts[w])
                p._pending_phi = p._pending_rewards = None
        for sensor in self.sensors:
            sensor.reset()
