"""Deep Q-learning (DQN) over the same local features: the paper's first open question.

Section 6.2 asks whether a deep Q-network does better than linear Q. Here the
network replaces the dot product ``w . phi(s, a)``: a small multilayer
perceptron maps the F features of one action to its Q-value and is applied to
all 91 actions of every bird at once, so the learner sees exactly what the
linear one sees, acts through the same :class:`Policy` interface and trains in
the same experiments (``learner=`` of ``train_follow``, ``train_flock`` and
``train_maze``). It learns off-policy from a replay buffer of transitions
``(phi(s, a), r, phi(s', .))``, against a target network copied from the online
one every ``target_every`` gradient steps (Mnih et al., 2015), with the Huber
loss and Adam.

Needs PyTorch: ``pip install 'boidlab[deep]'``. Torch runs on
``DQNConfig.threads`` threads (default 1), set when a learner is made, so that
the same seed gives the same network bit for bit and parallel runs share the
cores.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab import __version__
from boidlab.core.actions import N_ACTIONS
from boidlab.core.config import (
    check_fields,
    doc,
    from_dict,
    require_positive,
    require_probability,
    to_dict,
)
from boidlab.core.errors import BoidlabError, ConfigError
from boidlab.features import get_feature_set
from boidlab.features.base import FeatureSet
from boidlab.io.atomic import write_text
from boidlab.policies.qlearning import FeatureLearner

FORMAT = "boidlab-dqn"
FORMAT_VERSION = 1


def require_torch() -> Any:
    """The torch module, or one clear error saying how to install it."""
    try:
        import torch
    except ImportError:
        raise BoidlabError(
            "the deep Q-learner needs PyTorch, which is not installed: pip install 'boidlab[deep]'"
        ) from None
    return torch


def torch_available() -> bool:
    """Whether PyTorch can be imported."""
    try:
        require_torch()
    except BoidlabError:
        return False
    return True


@dataclass(frozen=True)
class DQNConfig:
    """Settings of the deep Q-learner."""

    hidden: tuple[int, ...] = doc("Widths of the hidden layers (ReLU).", (64, 64))
    learning_rate: float = doc("Adam's step size.", 1e-3)
    gamma: float = doc("Discount factor (the linear learner's 0.75).", 0.75)
    epsilon: float = doc("Exploration rate while training (the linear learner's 0.2).", 0.2)
    batch_size: int = doc("Transitions per gradient step.", 32)
    buffer_size: int = doc("Transitions the replay buffer keeps (oldest dropped first).", 20_000)
    warmup: int = doc("Transitions in the buffer before the first gradient step.", 500)
    train_every: int = doc("Steps of the learner between gradient steps.", 2)
    target_every: int = doc("Gradient steps between copies into the target network.", 250)
    grad_clip: float = doc("Largest gradient norm of a step.", 10.0)
    threads: int = doc("Threads torch may use.", 1)

    def __post_init__(self) -> None:
        if isinstance(self.hidden, list):  # as read back from JSON
            object.__setattr__(self, "hidden", tuple(self.hidden))
        check_fields(self, "dqn")
        if not self.hidden or not all(h > 0 for h in self.hidden):
            raise ConfigError(f"dqn.hidden must be positive whole numbers, got {self.hidden!r}")
        require_positive("dqn", learning_rate=self.learning_rate, grad_clip=self.grad_clip)
        require_probability("dqn", gamma=self.gamma, epsilon=self.epsilon)
        for name in ("batch_size", "buffer_size", "train_every", "target_every", "threads"):
            value = getattr(self, name)
            if value < 1:
                raise ConfigError(f"dqn.{name} must be a whole number of at least 1, got {value!r}")
        if self.warmup < 0:
            raise ConfigError(
                f"dqn.warmup must be a whole number of 0 or more, got {self.warmup!r}"
            )


def _f32(torch: Any, a: NDArray[np.float64]) -> Any:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))


def _network(torch: Any, n_features: int, hidden: tuple[int, ...]) -> Any:
    layers: list[Any] = []
    width = n_features
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
        width = h
    layers.append(torch.nn.Linear(width, 1))
    return torch.nn.Sequential(*layers)


class DQNPolicy(FeatureLearner):
    """Epsilon-greedy over Q(s, a) = MLP(phi(s, a)); learns from replay when ``learning``.

    Several birds may share one learner: each step adds one transition per bird.
    ``n_updates_`` counts gradient steps, ``n_transitions_`` transitions seen.
    """

    name = "dqn"

    def __init__(
        self,
        feature_set: FeatureSet,
        config: DQNConfig | None = None,
        *,
        seed: int = 0,
        epsilon: float = 0.0,
        learning: bool = False,
        state: dict[str, Any] | None = None,
    ) -> None:
        torch = require_torch()
        self._torch = torch
        self.feature_set = feature_set
        self.config = config or DQNConfig()
        self.epsilon = epsilon
        self.learning = learning
        self.seed = seed
        torch.set_num_threads(self.config.threads)
        generator = torch.Generator().manual_seed(int(seed))
        self.online = _network(torch, feature_set.n_features, self.config.hidden)
        with torch.no_grad():
            for layer in self.online:
                if isinstance(layer, torch.nn.Linear):
                    bound = 1.0 / np.sqrt(layer.in_features)
                    torch.nn.init.uniform_(layer.weight, -bound, bound, generator=generator)
                    torch.nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
        if state is not None:
            self.online.load_state_dict(state)
        self.target = _network(torch, feature_set.n_features, self.config.hidden)
        self.target.load_state_dict(self.online.state_dict())
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=self.config.learning_rate)
        self._rng = np.random.default_rng(np.random.SeedSequence(entropy=int(seed), spawn_key=(7,)))
        cap, f = self.config.buffer_size, feature_set.n_features
        rows = cap if learning else 0
        self._buf_phi = np.zeros((rows, f), dtype=np.float32)
        self._buf_next = np.zeros((rows, N_ACTIONS, f), dtype=np.float32)
        self._buf_reward = np.zeros(rows, dtype=np.float32)
        self._size = 0
        self._pos = 0
        self._steps = 0
        self.n_updates_ = 0
        self.n_transitions_ = 0
        self.reset_td_stats()

    # -- acting ---------------------------------------------------------------

    def q_from_features(self, phi: NDArray[np.float64]) -> NDArray[np.float64]:
        """(M, 91) Q-values from the features phi (M, 91, F)."""
        torch = self._torch
        with torch.no_grad():
            q = self.online(torch.from_numpy(np.ascontiguousarray(phi, dtype=np.float32)))
        return q.squeeze(-1).numpy().astype(np.float64)

    # -- learning -------------------------------------------------------------

    def _learn_from(self, next_phi: NDArray[np.float64], final: bool) -> None:
        """Store the transitions; every ``train_every`` steps (not at an episode's
        end) take a gradient step on a batch from the buffer."""
        self._remember(next_phi)
        if not final:
            self._steps += 1
            if self._steps % self.config.train_every == 0:
                self._gradient_step()

    def _remember(self, next_phi: NDArray[np.float64]) -> None:
        assert self._pending_phi is not None and self._pending_rewards is not None
        m = next_phi.shape[0]
        cap = self.config.buffer_size
        idx = (self._pos + np.arange(m)) % cap
        self._buf_phi[idx] = self._pending_phi
        self._buf_next[idx] = next_phi
        self._buf_reward[idx] = self._pending_rewards
        self._pos = int((self._pos + m) % cap)
        self._size = min(cap, self._size + m)
        self.n_transitions_ += m

    def _gradient_step(self) -> None:
        c = self.config
        if self._size < max(c.warmup, c.batch_size):
            return
        idx = self._rng.integers(0, self._size, size=c.batch_size)
        self.train_on(self._buf_phi[idx], self._buf_reward[idx], self._buf_next[idx])

    def _targets_and_q(
        self, phi: NDArray[np.float64], rewards: NDArray[np.float64], next_phi: NDArray[np.float64]
    ) -> tuple[Any, Any]:
        torch = self._torch
        with torch.no_grad():
            best_next = self.target(_f32(torch, next_phi)).squeeze(-1).max(dim=1).values
            target = _f32(torch, rewards) + self.config.gamma * best_next
        return target, self.online(_f32(torch, phi)).squeeze(-1)

    def loss_on(
        self,
        phi: NDArray[np.float64],
        rewards: NDArray[np.float64],
        next_phi: NDArray[np.float64],
    ) -> float:
        """The Huber loss of the online network on a batch of transitions."""
        torch = self._torch
        with torch.no_grad():
            target, q = self._targets_and_q(phi, rewards, next_phi)
            return float(torch.nn.functional.smooth_l1_loss(q, target))

    def train_on(
        self,
        phi: NDArray[np.float64],
        rewards: NDArray[np.float64],
        next_phi: NDArray[np.float64],
    ) -> None:
        """One gradient step on a batch: phi (B, F), rewards (B,), next_phi (B, 91, F)."""
        torch = self._torch
        target, q = self._targets_and_q(phi, rewards, next_phi)
        loss = torch.nn.functional.smooth_l1_loss(q, target)
        self.optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.online.parameters(), self.config.grad_clip)
        self.optimizer.step()
        self.n_updates_ += 1
        if self.n_updates_ % self.config.target_every == 0:
            self.target.load_state_dict(self.online.state_dict())
        self._td_abs_sum += float((target - q.detach()).abs().sum())
        self._td_count += phi.shape[0]

    # -- the interface the training loops use -----------------------------------

    def frozen_copy(self) -> DQNPolicy:
        """A greedy copy of the current network that does not learn."""
        return DQNPolicy(
            self.feature_set, self.config, seed=self.seed, state=self.online.state_dict()
        )

    @property
    def n_parameters(self) -> int:
        """Weights and biases of the network."""
        return int(sum(p.numel() for p in self.online.parameters()))


# -- files ----------------------------------------------------------------------


def save_dqn(
    path: str | os.PathLike[str],
    policy: DQNPolicy,
    *,
    seed: int | None = None,
    config: dict[str, Any] | None = None,
) -> None:
    """Write the network, its shape and its settings as JSON (atomically)."""
    state = {k: v.tolist() for k, v in policy.online.state_dict().items()}
    data = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "boidlab_version": __version__,
        "task": policy.feature_set.task,
        "features": policy.feature_set.name,
        "n_features": policy.feature_set.n_features,
        "dqn": to_dict(policy.config),
        "n_updates": policy.n_updates_,
        "n_transitions": policy.n_transitions_,
        "seed": seed,
        "config": config or {},
        "state": state,
    }
    write_text(path, json.dumps(data) + "\n")


def load_dqn(path: str | os.PathLike[str], *, task: str | None = None) -> DQNPolicy:
    """A greedy DQN policy from ``path``; its shape is checked against its settings."""
    torch = require_torch()
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise BoidlabError(f"no DQN model file at {p}") from None
    except (OSError, ValueError) as exc:
        raise BoidlabError(f"{p} is not a readable DQN model file ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise BoidlabError(f"{p} is not a boidlab DQN model file (format {FORMAT!r})")
    if data.get("format_version") != FORMAT_VERSION:
        raise BoidlabError(
            f"{p} has DQN format version {data.get('format_version')!r}; "
            f"this boidlab reads {FORMAT_VERSION}"
        )
    try:
        fs = get_feature_set(str(data["features"]))
        config = from_dict(DQNConfig, data["dqn"])
        raw = data["state"]
        state = {k: torch.tensor(v, dtype=torch.float32) for k, v in raw.items()}
    except (KeyError, TypeError, ValueError) as exc:
        raise BoidlabError(f"{p} is a malformed DQN model file ({exc})") from None
    if task is not None and fs.task != task:
        raise BoidlabError(
            f"{p} holds a {fs.task} policy (features {fs.name}), but this run needs a {task} policy"
        )
    if data.get("n_features") != fs.n_features:
        raise BoidlabError(
            f"{p}: the network takes {data.get('n_features')!r} features, "
            f"but {fs.name} has {fs.n_features}"
        )
    expected = _network(torch, fs.n_features, config.hidden).state_dict()
    shapes = {k: tuple(v.shape) for k, v in state.items()}
    want = {k: tuple(v.shape) for k, v in expected.items()}
    if shapes != want:
        raise BoidlabError(
            f"{p}: the stored network's shapes {shapes} do not match hidden "
            f"layers {list(config.hidden)} over {fs.n_features} features"
        )
    policy = DQNPolicy(fs, config, seed=int(data.get("seed") or 0), state=state)
    policy.n_updates_ = int(data.get("n_updates", 0))
    policy.n_transitions_ = int(data.get("n_transitions", 0))
    return policy
