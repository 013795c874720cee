"""Sensor noise: what a bird senses of the others, degraded by name and strength.

The paper's Section 6.2 asks how robust the learned flock is to imperfect
sensing. Here each bird (observer) gets its own view of the others each step,
built for all observers at once as arrays (M observers, N birds):

- ``gaussian``: the distance and bearing of each other bird are off by Gaussian
  errors, the distance by ``strength`` times itself (relative), the bearing by
  ``strength`` radians (standard deviations);
- ``dropout``: each other bird is missed with probability ``strength``, anew
  each step and for each observer;
- ``delay``: the others are seen as they were ``strength`` steps ago (rounded
  down; the bird's own state is current);
- ``fov``: a blind sector of ``strength`` degrees behind the bird (0: sees all
  round; 180: only the front half).

The leader is a beacon: it is never missed (dropout and the blind sector spare
it), but its position is as noisy and as late as the others'. With strength 0
every model leaves the view exact, and the features and rules computed from it
equal the noiseless ones.

A bird may also **track** what it senses (``track=True``, written
``KIND:STRENGTH:track``): it keeps, for every other bird, an estimate of where that
bird is and how it moves, carried forward a step at a time by the velocity last
sensed, and it acts on the estimates rather than on each step's raw view
(:func:`track`). A fresh sighting replaces the estimate, except under ``gaussian``,
where the estimate moves :data:`TRACK_GAIN` of the way to it (a constant-gain filter
that averages the errors out); a bird missed (``dropout``, ``fov``) is remembered at
its carried-forward place for :data:`TRACK_MEMORY` steps; under ``delay`` the bird
knows its own lag and carries each sighting forward by it. With strength 0, tracking
leaves the exact view as it is.

:class:`NoisyPolicy` puts a noise model between the world and a policy: the
linear Q-learner (its ``flock-v1`` or ``flock-v3`` to ``flock-v7``
features are computed from the noisy view, so it can also learn under noise) or the Reynolds
flock (its urges use the noisy view).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.config import check_fields, doc, require_choice
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import distances, heading_vectors, vector_headings
from boidlab.core.maze import Maze
from boidlab.core.world import WorldConfig, candidate_moves, moves_of
from boidlab.features import get_feature_set
from boidlab.features.base import MIN_DISTANCE, Snapshot, inverse_distance
from boidlab.features.flock import (
    FLOCK_V8,
    FLOW_NEAREST,
    NEAREST,
    PULL_FEATURE,
    Neighbourhood,
    grow_pull,
    headings_after,
    leader_margin,
    local_flow,
    local_terms,
    neighbourhood,
    soft_columns,
    soften,
    turn_towards,
    with_leader_closeness,
)
from boidlab.policies.base import BatchTeam, Controls, Policy
from boidlab.policies.flock_rules import FlockRulesPolicy, desired_velocity, rules_controls
from boidlab.policies.qlearning import LinearQPolicy, LinearQTeam

NOISE_KINDS = ("gaussian", "dropout", "delay", "fov")
TRACK_GAIN = 0.3
"""How far a tracking bird moves its estimate of a bird towards each gaussian sighting
of it (1: the sighting replaces it; smaller averages more sightings and lags more)."""
TRACK_MEMORY = 20
"""How many steps a tracking bird remembers a bird it no longer senses."""


@dataclass(frozen=True)
class NoiseConfig:
    """One noise model: its name and its strength (0: none)."""

    kind: str = doc("gaussian, dropout, delay or fov (see boidlab.policies.noisy).", "gaussian")
    strength: float = doc("How strong: its meaning depends on the kind.", 0.0)
    track: bool = doc(
        "The bird tracks what it senses over time and acts on its estimates "
        "(see boidlab.policies.noisy.track).",
        False,
    )

    def __post_init__(self) -> None:
        check_fields(self, "noise")
        require_choice("noise", "kind", self.kind, NOISE_KINDS)
        s = self.strength
        if s < 0:
            raise ConfigError(f"noise.strength must be a number of 0 or more, got {s!r}")
        if self.kind == "dropout" and s > 1:
            raise ConfigError(f"noise.strength of dropout is a probability, got {s!r}")
        if self.kind == "fov" and s > 360:
            raise ConfigError(f"noise.strength of fov is a blind angle of 0 to 360, got {s!r}")

    def __str__(self) -> str:
        return f"{self.kind}:{self.strength:g}" + (":track" if self.track else "")


NOISE_FORMAT = "KIND:STRENGTH[:track]"
"""How a noise model is written on the command line and in a sweep, e.g. gaussian:0.25,
or dropout:0.5:track for a bird that tracks what it senses."""


def parse_noise(text: str) -> NoiseConfig | None:
    """The noise model written ``text`` (:data:`NOISE_FORMAT`), or None for 'none' or ''
    (exact sensing); a ConfigError in one sentence where it is neither."""
    text = str(text).strip()
    if text in ("", "none"):
        return None
    kind, sep, rest = text.partition(":")
    strength, _, tracking = rest.partition(":")
    try:
        value = float(strength)
    except ValueError:
        value = float("nan")
    if (
        not sep
        or kind not in NOISE_KINDS
        or not np.isfinite(value)
        or tracking not in ("", "track")
    ):
        raise ConfigError(
            f"noise must be none or {NOISE_FORMAT} with KIND one of {', '.join(NOISE_KINDS)} "
            f"and STRENGTH a number (e.g. gaussian:0.25 or dropout:0.5:track), got {text!r}"
        )
    return NoiseConfig(kind, value, tracking == "track")


@dataclass
class View:
    """What M observers sense of N birds: positions now and one step on (M, N, 2),
    velocities (M, N, 2), headings (M, N, degrees), and which birds each sees (M, N;
    never itself); with a leading axis B, in each of B worlds. A heading is sensed as
    late as a position (``delay``) and otherwise exactly."""

    positions: NDArray[np.float64]
    predicted: NDArray[np.float64]
    velocities: NDArray[np.float64]
    seen: NDArray[np.bool_]
    headings: NDArray[np.float64]


@dataclass
class Estimates:
    """What a tracking bird holds of the others (:func:`track`), for M observers and N
    birds: where each is now (M, N, 2), its velocity (M, N, 2) and heading (M, N) as
    last sensed, and the steps since it was last sensed (M, N)."""

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    headings: NDArray[np.float64]
    unseen_for: NDArray[np.int64]


class Sensor:
    """One world's sensing under one noise model: its generator, the past it keeps for a
    delay, and a tracking bird's estimates. Builds each step's :class:`View`
    (:func:`sense`)."""

    def __init__(self, noise: NoiseConfig, seed: int = 0) -> None:
        self.noise = noise
        self.rng = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(11,)))
        self.past: deque[tuple[NDArray[np.float64], ...]] = deque(maxlen=int(noise.strength) + 1)
        self.estimates: Estimates | None = None

    def reset(self) -> None:
        """Forget the past and the estimates (a new episode)."""
        self.past.clear()
        self.estimates = None

    def view(self, snapshot: Snapshot, birds: NDArray[np.intp]) -> View:
        """The observers ``birds``' view of every bird, this step: :func:`sense` of one
        world."""
        state = snapshot.state
        view = sense(
            [self],
            state.positions[None],
            state.headings[None],
            state.speeds[None],
            birds,
            snapshot.leader,
            snapshot.world,
        )
        return View(
            view.positions[0], view.predicted[0], view.velocities[0], view.seen[0], view.headings[0]
        )


def sense(
    sensors: Sequence[Sensor],
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
) -> View:
    """What the observers ``birds`` (M,) of each of B worlds sense of its N birds this
    step, world ``w`` through ``sensors[w]`` (its draws and its past; all of one noise
    model): a :class:`View` with arrays (B, M, N, ...). positions (B, N, 2), headings
    and speeds (B, N): the worlds now."""
    noise = sensors[0].noise
    kind, s = noise.kind, float(noise.strength)
    velocities = speeds[..., None] * heading_vectors(headings)
    for w, sensor in enumerate(sensors):
        sensor.past.append((positions[w], velocities[w], headings[w]))
    if kind == "delay":
        seen_positions = np.stack([sensor.past[0][0] for sensor in sensors])
        seen_velocities = np.stack([sensor.past[0][1] for sensor in sensors])
        seen_headings = np.stack([sensor.past[0][2] for sensor in sensors])
    else:
        seen_positions, seen_velocities, seen_headings = positions, velocities, headings
    (b, n), m = headings.shape, birds.shape[0]
    rows = np.arange(m)
    own = positions[:, birds]
    vel = np.broadcast_to(seen_velocities[:, None], (b, m, n, 2)).copy()
    rel = seen_positions[:, None, :, :] - own[:, :, None, :]  # (B, M, N, 2)
    seen = np.ones((b, m, n), dtype=bool)
    seen[:, rows, birds] = False
    if kind == "gaussian" and s > 0:
        d = np.hypot(rel[..., 0], rel[..., 1])
        angle = np.arctan2(rel[..., 1], rel[..., 0])
        scale, turn = np.empty((b, m, n)), np.empty((b, m, n))
        for w, sensor in enumerate(sensors):
            scale[w] = sensor.rng.standard_normal((m, n))
            turn[w] = sensor.rng.standard_normal((m, n))
        d = np.maximum(d * (1.0 + s * scale), 0.0)
        angle = angle + s * turn
        rel = np.stack([d * np.cos(angle), d * np.sin(angle)], axis=-1)
    elif kind == "dropout" and s > 0:
        missed = np.empty((b, m, n))
        for w, sensor in enumerate(sensors):
            missed[w] = sensor.rng.random((m, n))
        seen &= missed >= s
        seen[:, :, leader] = True
    elif kind == "fov" and s > 0:
        ahead = heading_vectors(headings[:, birds])  # (B, M, 2)
        d = np.maximum(np.hypot(rel[..., 0], rel[..., 1]), MIN_DISTANCE)
        cos = np.einsum("bmk,bmnk->bmn", ahead, rel) / d
        behind = np.rad2deg(np.arccos(np.clip(cos, -1.0, 1.0)))  # 0 ahead, 180 behind
        seen &= (behind <= 180.0 - s / 2) & (s < 360.0)  # 360: blind all round
        seen[:, :, leader] = True
    seen[:, rows, birds] = False
    sensed = own[:, :, None, :] + rel
    heads = np.broadcast_to(seen_headings[:, None], (b, m, n))
    if noise.track:
        return track(sensors, View(sensed, sensed, vel, seen, heads), birds, world)
    predicted = sensed + vel if world.predict_others != "current" else sensed
    return View(sensed, predicted, vel, seen, heads)


def track(
    sensors: Sequence[Sensor], raw: View, birds: NDArray[np.intp], world: WorldConfig
) -> View:
    """What tracking observers ``birds`` make of this step's raw view ``raw`` (B, M, N,
    ...), world ``w`` by ``sensors[w]``'s estimates, which it updates: each estimate is
    carried a step forward by the velocity last sensed, then a fresh sighting replaces
    it (gaussian: moves it :data:`TRACK_GAIN` of the way there, unless it was
    forgotten); under a delay of d steps each sighting is first carried d steps
    forward. A bird unsensed for more than :data:`TRACK_MEMORY` steps is not seen. A
    sensor without estimates (a new episode, or another flock) starts from the
    sighting itself."""
    noise = sensors[0].noise
    lag = int(noise.strength) if noise.kind == "delay" else 0
    gain = TRACK_GAIN if noise.kind == "gaussian" and noise.strength > 0 else 1.0
    sighted = raw.positions + lag * raw.velocities if lag else raw.positions
    shape = raw.seen.shape[1:]

    def prior(w: int, e: Estimates | None) -> tuple[NDArray[Any], ...]:
        """World ``w``'s guess of this step, carried forward, and what goes with it."""
        if e is None or e.unseen_for.shape != shape:  # start from the sighting itself
            return sighted[w], raw.velocities[w], raw.headings[w], np.full(shape, TRACK_MEMORY)
        return e.positions + e.velocities, e.velocities, e.headings, e.unseen_for

    priors = zip(*(prior(w, s.estimates) for w, s in enumerate(sensors)), strict=True)
    guess, velocities, headings, unseen_for = (np.stack(a) for a in priors)
    fresh = raw.seen[..., None]
    gain = np.where(unseen_for > TRACK_MEMORY, 1.0, gain)[..., None]  # forgotten: start anew
    positions = np.where(fresh, guess + gain * (sighted - guess), guess)
    velocities = np.where(fresh, raw.velocities, velocities)
    headings = np.where(raw.seen, raw.headings, headings)
    unseen_for = np.where(raw.seen, 0, unseen_for + 1)
    for w, sensor in enumerate(sensors):
        sensor.estimates = Estimates(positions[w], velocities[w], headings[w], unseen_for[w])
    seen = unseen_for <= TRACK_MEMORY
    seen[:, np.arange(birds.shape[0]), birds] = False
    predicted = positions + velocities if world.predict_others != "current" else positions
    return View(positions, predicted, velocities, seen, headings)


def perceived_headings(
    own_positions: NDArray[np.float64],
    own_headings: NDArray[np.float64],
    view: View,
    leader: int,
    neighbour_radius: float,
) -> NDArray[np.float64]:
    """flock-v3's two heading features (..., M, 91, 2) from what each bird senses: the
    change, under each action, of its angle to the mean heading of the birds it sees
    within ``neighbour_radius`` (0 with none; flock-v2's heading delta), and of its
    angle to the leader's sensed heading. own_positions (..., M, 2), own_headings
    (..., M); ``view`` with the same leading axes. With no noise, what
    :data:`boidlab.features.flock.FLOCK_V3` computes from the world."""
    rel = view.positions - own_positions[..., None, :]
    near = view.seen & (np.hypot(rel[..., 0], rel[..., 1]) < neighbour_radius)
    units = heading_vectors(view.headings) * near[..., None]
    mean_heading = vector_headings(units.sum(axis=-2))  # (..., M)
    after = headings_after(own_headings)  # (..., M, 91)
    heading = turn_towards(own_headings, after, mean_heading, near.any(axis=-1))
    return np.stack([heading, perceived_leader_turn(own_headings, view, leader)], axis=-1)


def perceived_leader_turn(
    own_headings: NDArray[np.float64], view: View, leader: int
) -> NDArray[np.float64]:
    """The change, under each action (..., M, 91), of each bird's angle to the heading
    it senses of the leader: flock-v3's and flock-v4's last feature from a view."""
    after = headings_after(own_headings)  # (..., M, 91)
    lead = view.headings[..., np.arange(own_headings.shape[-1]), leader]  # (..., M): each its own
    return turn_towards(own_headings, after, lead, np.ones(lead.shape, dtype=bool))


def perceived_flock_v3(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """``flock-v3`` (M, 91, 6) from each bird's own view: :func:`perceived_flock_v1`
    and :func:`perceived_headings`."""
    state = snapshot.state
    extra = perceived_headings(
        state.positions[birds],
        state.headings[birds],
        view,
        snapshot.leader,
        snapshot.world.neighbour_radius,
    )
    return np.concatenate([perceived_flock_v1(snapshot, birds, view), extra], axis=-1)


def perceived_neighbourhood(
    own_positions: NDArray[np.float64],
    own_headings: NDArray[np.float64],
    candidate_positions: NDArray[np.float64],
    candidate_headings: NDArray[np.float64],
    view: View,
) -> NDArray[np.float64]:
    """flock-v4's neighbourhood features (..., M, 91, 2) from what each bird senses:
    :func:`boidlab.features.flock.local_terms` over the :data:`NEAREST` birds it sees
    nearest (by sensed distance, ties to the lower index; fewer where it sees fewer).
    own_positions (..., M, 2), own_headings (..., M), the candidates (..., M, 91, ...);
    ``view`` with the same leading axes."""
    hood = sensed_neighbourhood(own_positions, view, NEAREST)
    return local_terms(own_positions, own_headings, candidate_positions, candidate_headings, hood)


def sensed_neighbourhood(own_positions: NDArray[np.float64], view: View, k: int) -> Neighbourhood:
    """The :class:`~boidlab.features.flock.Neighbourhood` of the ``k`` birds each bird at
    ``own_positions`` (..., M, 2) sees nearest (by sensed distance, ties to the lower
    index; fewer where it sees fewer), at their sensed places now and after the step."""
    rel = view.positions - own_positions[..., None, :]
    d = np.where(view.seen, np.hypot(rel[..., 0], rel[..., 1]), np.inf)
    k = min(k, d.shape[-1] - 1)
    ranked = np.argsort(d, axis=-1, kind="stable")[..., :k]  # (..., M, k)
    valid = np.take_along_axis(view.seen, ranked, axis=-1)
    return neighbourhood(
        np.take_along_axis(view.positions, ranked[..., None], axis=-2),
        np.take_along_axis(view.predicted, ranked[..., None], axis=-2),
        np.take_along_axis(view.headings, ranked, axis=-1),
        valid,
    )


def perceived_flow(own_positions: NDArray[np.float64], view: View) -> NDArray[np.float64]:
    """flock-v7's local flow (..., M, 2) from what each bird at ``own_positions`` (..., M,
    2) senses: :func:`boidlab.features.flock.local_flow` over the :data:`FLOW_NEAREST`
    birds it sees nearest (compiled where it can be, the same numbers to the bit)."""
    if get_feature_set("flock-v4").fast is not None:  # numba works and the fast path is on
        from boidlab.features import fast

        one = own_positions.ndim == 2
        lift = (lambda a: a[None]) if one else (lambda a: a)
        flow = fast.sensed_local_flow(
            lift(own_positions),
            *(lift(a) for a in (view.positions, view.predicted, view.headings, view.seen)),
            FLOW_NEAREST,
        )
        return flow[0] if one else flow
    return local_flow(sensed_neighbourhood(own_positions, view, FLOW_NEAREST))


def flowed_start(
    positions: NDArray[np.float64], birds: NDArray[np.intp], view: View
) -> tuple[NDArray[np.float64], View]:
    """Where flock-v7 measures its sensed crash features from and to: the birds'
    ``positions`` (..., N, 2) with each of ``birds`` moved back by the local flow it
    senses, and ``view`` with the others placed where the bird senses them now (so the
    distance from an action's outcome to one of them is the distance after the step to
    that bird moved by the flow)."""
    start = np.array(positions, dtype=np.float64, copy=True)
    start[..., birds, :] -= perceived_flow(start[..., birds, :], view)
    still = View(view.positions, view.positions, view.velocities, view.seen, view.headings)
    return start, still


def perceived_flock_v7(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """``flock-v7`` (M, 91, 7) from each bird's own view: :func:`perceived_flock_v5`,
    crash-bird 1 and 2 measured from each action's outcome with the sensed local flow
    taken off to the others where the bird senses them now (:func:`flowed_start`)."""
    v5 = perceived_flock_v5(snapshot, birds, view)
    start, still = flowed_start(snapshot.state.positions, birds, view)
    flowed = replace(snapshot, state=replace(snapshot.state, positions=start))
    crash = perceived_flock_v1(flowed, birds, still)[..., :2]
    return np.concatenate([crash, v5[..., 2:]], axis=-1)


V8_SOFT = soft_columns(FLOCK_V8.feature_names)
"""Where flock-v8's soft features are among its (and flock-v7's) columns."""


def softened_view(
    v7: NDArray[np.float64], own: NDArray[np.float64], view: View, leader: int, world: WorldConfig
) -> NDArray[np.float64]:
    """flock-v8 from flock-v7's sensed features ``v7`` (..., M, 91, 7): its closeness
    features soft (:func:`boidlab.features.flock.soften`); alone and batched (the step
    of :data:`DERIVED_SENSED`)."""
    return soften(v7, V8_SOFT)


def perceived_flock_v8(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """``flock-v8`` (M, 91, 7) from each bird's own view: :func:`perceived_flock_v7`,
    softened (:func:`softened_view`)."""
    return _derived_perceived("flock-v8", snapshot, birds, view)


V9_PULL = FLOCK_V8.feature_names.index(PULL_FEATURE)
"""Where flock-v9's grown pull is among its (and flock-v8's) columns."""


def pulled_to_sensed_leader(
    v8: NDArray[np.float64], own: NDArray[np.float64], view: View, leader: int, world: WorldConfig
) -> NDArray[np.float64]:
    """flock-v9 from flock-v8's sensed features ``v8`` (..., M, 91, 7): its pull to the
    leader grown (:func:`boidlab.features.flock.grow_pull`) by each bird's distance from
    where it is (``own``, (..., M, 2)) to where it senses its leader (bird ``leader`` of
    its own ``view``), in too-close radii; alone and batched (the step of
    :data:`DERIVED_SENSED`)."""
    lead = view.positions[..., np.arange(own.shape[-2]), leader, :]
    return grow_pull(v8, distances(own, lead), world.too_close_radius, V9_PULL)


def perceived_flock_v9(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """``flock-v9`` (M, 91, 7) from each bird's own view: :func:`perceived_flock_v8`,
    pulled to where the bird senses its leader (:func:`pulled_to_sensed_leader`)."""
    return _derived_perceived("flock-v9", snapshot, birds, view)


DERIVED_SENSED: dict[str, tuple[str, Callable[..., NDArray[np.float64]]]] = {
    "flock-v8": ("flock-v7", softened_view),
    "flock-v9": ("flock-v8", pulled_to_sensed_leader),
}
"""The sensed feature sets that are another's followed by one step: name -> (the set it
is derived from, the step, called with that set's features, the birds' own positions,
their view, the leader and the world). One world's form and the batched one both go
through it."""


def _derived_perceived(
    name: str, snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """One world's sensed features of the :data:`DERIVED_SENSED` set ``name``."""
    base, step = DERIVED_SENSED[name]
    phi = PERCEIVED[base](snapshot, birds, view)
    return step(phi, snapshot.state.positions[birds], view, snapshot.leader, snapshot.world)


def perceived_flock_v4(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """``flock-v4`` (M, 91, 6) from each bird's own view: :func:`sensed_flock_v4` after
    :func:`perceived_flock_v1`."""
    s = snapshot.state
    v1 = perceived_flock_v1(snapshot, birds, view)
    now = (s.positions, s.headings, s.speeds)
    return sensed_flock_v4(v1, *now, birds, view, snapshot.leader, snapshot.world.max_speed)


def perceived_flock_v5(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """``flock-v5`` (M, 91, 7) from each bird's own view: :func:`sensed_flock_v5` after
    :func:`perceived_flock_v1`."""
    s = snapshot.state
    v1 = perceived_flock_v1(snapshot, birds, view)
    now = (s.positions, s.headings, s.speeds)
    return sensed_flock_v5(v1, *now, birds, view, snapshot.leader, snapshot.world)


def sensed_flock_v5(
    v1: NDArray[np.float64],
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    view: View,
    leader: int,
    world: WorldConfig,
) -> NDArray[np.float64]:
    """flock-v5 (..., M, 91, 7): :func:`sensed_flock_v4` and the leader's closeness to
    where each bird senses the leader will be (one world or a batch, as there)."""
    return sensed_flock_v4(
        v1, positions, headings, speeds, birds, view, leader, world.max_speed,
        too_close_radius=world.too_close_radius,
    )  # fmt: skip


def sensed_flock_v4(
    v1: NDArray[np.float64],
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    birds: NDArray[np.intp],
    view: View,
    leader: int,
    max_speed: float,
    *,
    too_close_radius: float | None = None,
) -> NDArray[np.float64]:
    """flock-v4 (..., M, 91, 6) from the sensed flock-v1 features ``v1`` (..., M, 91, 4) of
    ``birds``: its crash and leader features, :func:`perceived_neighbourhood` and
    :func:`perceived_leader_turn`. One world (positions (N, 2), headings and speeds
    (N,), a view (M, N, ...)) or a batch (a leading axis B on all); compiled where it
    can be (:func:`boidlab.features.fast.sensed_flock_v4_local_features`, the same
    numbers to the bit). With ``too_close_radius``, flock-v5 (..., M, 91, 7): these and
    the leader's closeness (:func:`boidlab.features.flock.leader_closeness`) to where
    each bird senses the leader will be."""
    margin = None if too_close_radius is None else leader_margin(too_close_radius)
    if get_feature_set("flock-v4").fast is not None:  # numba works and the fast path is on
        from boidlab.features import fast

        one = np.ndim(headings) == 1
        lift = (lambda a: a[None]) if one else (lambda a: a)
        local = fast.sensed_flock_v4_local_features(
            *(lift(a) for a in (positions, headings, speeds)),
            birds,
            *(lift(a) for a in (view.positions, view.predicted, view.headings, view.seen)),
            leader,
            max_speed,
            NEAREST,
            margin,
        )
        return np.concatenate([v1[..., :3], local[0] if one else local], axis=-1)
    own_positions, own_headings = positions[..., birds, :], headings[..., birds]
    cand = moves_of(own_positions, own_headings, speeds[..., birds], max_speed)
    local = perceived_neighbourhood(
        own_positions, own_headings, cand.positions, cand.headings, view
    )
    lead = perceived_leader_turn(own_headings, view, leader)
    v4 = np.concatenate([v1[..., :3], local, lead[..., None]], axis=-1)
    if too_close_radius is None:
        return v4
    lead_after = view.predicted[..., leader, :][..., None, :]  # (..., M, 1, 2): each bird's
    return with_leader_closeness(v4, cand.positions, lead_after, too_close_radius)


def perceived_flock_v1(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """``flock-v1`` (M, 91, 4) computed from each bird's own view of the others
    (compiled where it can be, the operations of :func:`perceived_flock_v1_reference`
    in its order)."""
    if get_feature_set("flock-v1").fast is not None:  # numba works and the fast path is on
        from boidlab.features.fast import perceived_flock_v1 as compiled

        return compiled(snapshot, birds, view.positions, view.predicted, view.seen)
    return perceived_flock_v1_reference(snapshot, birds, view)


def perceived_flock_v1_reference(
    snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> NDArray[np.float64]:
    """:func:`perceived_flock_v1` in NumPy: every candidate against every bird at once."""
    state, world = snapshot.state, snapshot.world
    cand = candidate_moves(state, birds, world.max_speed)
    radius = world.too_close_radius
    gap = cand.positions[:, :, None, :] - view.predicted[:, None, :, :]  # (M, 91, N, 2)
    d = np.where(view.seen[:, None, :], np.hypot(gap[..., 0], gap[..., 1]), np.inf)
    d = np.where(d < radius, d, np.inf)
    two = np.sort(d, axis=-1)[..., :2]
    if two.shape[-1] < 2:
        two = np.concatenate([two, np.full((*two.shape[:-1], 2 - two.shape[-1]), np.inf)], -1)
    crash = np.where(
        np.isfinite(two), inverse_distance(np.where(np.isfinite(two), two, 1.0), radius), 0.0
    )
    own = state.positions[birds]
    leader = snapshot.leader
    rows = np.arange(birds.size)
    lead_now = np.linalg.norm(view.positions[rows, leader] - own, axis=-1)
    lead_next = np.linalg.norm(cand.positions - view.predicted[rows, leader][:, None, :], axis=-1)
    count = view.seen.sum(axis=1)
    safe = np.maximum(count, 1)[:, None]
    weights = view.seen[..., None]
    centre_now = (view.positions * weights).sum(axis=1) / safe
    centre_next = (view.predicted * weights).sum(axis=1) / safe
    to_now = np.linalg.norm(own - centre_now, axis=-1)
    to_next = np.linalg.norm(cand.positions - centre_next[:, None, :], axis=-1)
    centroid_delta = np.where(count[:, None] > 0, to_next - to_now[:, None], 0.0)
    return np.concatenate(
        [crash, (lead_next - lead_now[:, None])[..., None], centroid_delta[..., None]], axis=-1
    )


def perceived_rules(
    policy: FlockRulesPolicy, snapshot: Snapshot, birds: NDArray[np.intp], view: View
) -> Controls:
    """The Reynolds flock's controls from each bird's own view: the rule of
    :func:`boidlab.policies.flock_rules.desired_velocity`, its neighbours gathered from
    what the bird senses (its own motion exact)."""
    cfg = policy.config
    state, world = snapshot.state, snapshot.world
    rows = np.arange(birds.size)
    leader = snapshot.leader
    own_vel = state.velocities[birds]
    own = state.positions[birds] + (own_vel if world.predict_others != "current" else 0.0)
    rel = view.predicted - own[:, None, :]  # (M, N, 2)
    dist = np.maximum(np.hypot(rel[..., 0], rel[..., 1]), MIN_DISTANCE)
    if cfg.topological:  # the k nearest of the birds it sees, whatever their distance
        k = min(cfg.topological, view.seen.shape[1])
        ranked = np.argsort(np.where(view.seen, dist, np.inf), axis=1, kind="stable")[:, :k]
        near = np.zeros_like(view.seen)
        near[rows[:, None], ranked] = True
        near &= view.seen
    else:
        near = view.seen & (dist <= world.neighbour_radius)
    flock = near.copy()
    flock[:, leader] = False
    crowd = near & (dist < cfg.separation_distance)
    push = np.where(crowd, cfg.separation_weight * (cfg.separation_distance / dist - 1.0), 0.0)
    desired = desired_velocity(
        cfg,
        own,
        flock.sum(axis=1),
        (view.velocities * flock[..., None]).sum(axis=1),
        (view.predicted * flock[..., None]).sum(axis=1),
        (-rel / dist[..., None] * push[..., None]).sum(axis=1),
        rel[rows, leader],
        view.velocities[rows, leader],
    )
    return policy.on_actions(rules_controls(state, birds, desired, world))


def learner_of(policy: Policy) -> Policy:
    """The policy that decides behind ``policy``'s noise model (``policy`` itself where it
    senses exactly)."""
    return policy.base if isinstance(policy, NoisyPolicy) else policy


PERCEIVED = {
    "flock-v1": perceived_flock_v1,
    "flock-v3": perceived_flock_v3,
    "flock-v4": perceived_flock_v4,
    "flock-v5": perceived_flock_v5,
    "flock-v6": perceived_flock_v5,
    "flock-v7": perceived_flock_v7,
    "flock-v8": perceived_flock_v8,
    "flock-v9": perceived_flock_v9,
}
"""The feature sets a learner can sense through noise, and how each is computed."""

PERCEIVED_NAMES = f"{', '.join(list(PERCEIVED)[:-1])} or {list(PERCEIVED)[-1]}"
"""The names of :data:`PERCEIVED`, for messages: 'flock-v1, ... or flock-v9'."""


class NoisyPolicy(Policy):
    """A flock policy that senses through a noise model.

    ``base``: a :class:`LinearQPolicy` over ``flock-v1`` or ``flock-v3`` to ``flock-v9``
    (it may be learning: it learns from what it senses) or a
    :class:`FlockRulesPolicy`. The learner's attributes (learning, epsilon, weights_, the
    TD statistics) are the base's.
    """

    def __init__(self, base: Policy, noise: NoiseConfig, seed: int = 0) -> None:
        if isinstance(base, LinearQPolicy):
            if base.feature_set.name not in PERCEIVED:
                raise ConfigError(
                    f"noisy sensing computes {PERCEIVED_NAMES} features, not "
                    f"{base.feature_set.name}"
                )
        elif not isinstance(base, FlockRulesPolicy):
            raise ConfigError(f"noisy sensing works with q and rules, not {base.name}")
        self.base = base
        self.noise = noise
        self.seed = seed
        self.sensor = Sensor(noise, seed)
        self.name = base.name

    def __getattr__(self, name: str) -> Any:  # learning, epsilon, weights_, mean_abs_td, ...
        if name in ("base", "noise", "sensor", "seed"):
            raise AttributeError(name)
        return getattr(self.base, name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in ("learning", "epsilon"):
            setattr(self.base, name, value)
        else:
            super().__setattr__(name, value)

    def act(
        self, snapshot: Snapshot, birds: NDArray[np.intp], rng: np.random.Generator
    ) -> Controls:
        view = self.sensor.view(snapshot, birds)
        if isinstance(self.base, FlockRulesPolicy):
            return perceived_rules(self.base, snapshot, birds, view)
        perceived = PERCEIVED[self.base.feature_set.name]
        return self.base.act_on_features(perceived(snapshot, birds, view), rng)

    def observe(self, rewards: NDArray[np.float64]) -> None:
        self.base.observe(rewards)

    def end_episode(self, snapshot: Snapshot, birds: NDArray[np.intp]) -> None:
        if isinstance(self.base, LinearQPolicy):
            view = self.sensor.view(snapshot, birds)
            perceived = PERCEIVED[self.base.feature_set.name]
            self.base.end_episode_on_features(perceived(snapshot, birds, view))
        self.sensor.reset()

    def frozen_copy(self) -> NoisyPolicy:
        """Greedy copies sense through the same noise (their own draws)."""
        assert isinstance(self.base, LinearQPolicy)
        return NoisyPolicy(self.base.frozen_copy(), self.noise, self.seed + 1)

    @classmethod
    def batched(
        cls,
        policies: Sequence[Policy],
        birds: NDArray[np.intp],
        roles: NDArray[np.int8],
        maze: Maze | None,
    ) -> BatchTeam:
        """Linear Q-learners sensing through noise models (any mix, each world its own
        sensor) as one :class:`LinearQTeam` on the compiled sensed features
        (:func:`boidlab.features.fast.batch_perceived_flock_v1`, and flock-v3's to
        flock-v9's features for all worlds at once); else world by world."""
        if get_feature_set("flock-v1").batch is not None and all(
            isinstance(p, NoisyPolicy)
            and isinstance(p.base, LinearQPolicy)
            and p.base.feature_set == policies[0].base.feature_set  # type: ignore[attr-defined]
            for p in policies
        ):
            noisy: list[NoisyPolicy] = list(policies)  # type: ignore[arg-type]
            team = LinearQTeam.of(
                [p.base for p in noisy],
                birds,
                maze,
                features=SensedFeatures.of(noisy),
                sensors=[p.sensor for p in noisy],
            )
            if team is not None:
                return team
        return super().batched(policies, birds, roles, maze)


@dataclass(frozen=True)
class SensedFeatures:
    """flock-v1 (B, M, 91, 4), or flock-v3 or flock-v4 (B, M, 91, 6) or flock-v5 to
    flock-v9 (7), of every world of a batch as its birds sense it, world ``w`` through
    its own sensor: the worlds grouped by noise model (``groups``: each model's worlds,
    in batch order, and their sensors), each group sensed at once by :func:`sense`; the
    batched form :class:`LinearQTeam` decides on."""

    groups: tuple[tuple[NDArray[np.intp], tuple[Sensor, ...]], ...]
    feature_set: str = "flock-v1"

    @classmethod
    def of(cls, policies: Sequence[NoisyPolicy]) -> SensedFeatures:
        """The sensed features of ``policies`` (one a world, one feature set), grouped by
        noise model in the order the models first appear."""
        groups = []
        for noise in dict.fromkeys(p.noise for p in policies):
            worlds = [w for w, p in enumerate(policies) if p.noise == noise]
            sensors = tuple(policies[w].sensor for w in worlds)
            groups.append((np.array(worlds, dtype=np.intp), sensors))
        return cls(tuple(groups), policies[0].base.feature_set.name)

    def __call__(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        birds: NDArray[np.intp],
        world: WorldConfig,
        maze: Maze | None,
    ) -> NDArray[np.float64]:
        return self.from_view(self.view(batch, birds, world), batch, birds, world)

    def view(self, batch: FlockBatch, birds: NDArray[np.intp], world: WorldConfig) -> View:
        """What the birds of every world sense (each world through its own sensor)."""
        (b, n), m = batch.shape, birds.shape[0]
        now = batch.positions, batch.headings, batch.speeds
        if len(self.groups) == 1:
            view = sense(self.groups[0][1], *now, birds, batch.leader, world)
        else:
            view = View(
                np.empty((b, m, n, 2)),
                np.empty((b, m, n, 2)),
                np.empty((b, m, n, 2)),
                np.empty((b, m, n), dtype=bool),
                np.empty((b, m, n)),
            )
            for worlds, sensors in self.groups:
                group = tuple(a[worlds] for a in now)
                v = sense(sensors, *group, birds, batch.leader, world)
                for name in ("positions", "predicted", "velocities", "seen", "headings"):
                    getattr(view, name)[worlds] = getattr(v, name)
        return view

    def from_view(
        self, view: View, batch: FlockBatch, birds: NDArray[np.intp], world: WorldConfig
    ) -> NDArray[np.float64]:
        """The features of every world from what its birds sense (:meth:`view`)."""
        from boidlab.features import fast

        if self.feature_set in DERIVED_SENSED:  # another set's, then one step
            base, step = DERIVED_SENSED[self.feature_set]
            phi = replace(self, feature_set=base).from_view(view, batch, birds, world)
            return step(phi, batch.positions[:, birds], view, batch.leader, world)
        now = batch.positions, batch.headings, batch.speeds
        phi = fast.batch_perceived_flock_v1(
            *now, birds, view.positions, view.predicted, view.seen, batch.leader, world
        )
        sensed_as = PERCEIVED[self.feature_set]  # flock-v6 senses as flock-v5 does
        if sensed_as is perceived_flock_v1:
            return phi
        if sensed_as is perceived_flock_v4:
            return sensed_flock_v4(phi, *now, birds, view, batch.leader, world.max_speed)
        if sensed_as is perceived_flock_v5:
            return sensed_flock_v5(phi, *now, birds, view, batch.leader, world)
        if sensed_as is perceived_flock_v7:
            v5 = sensed_flock_v5(phi, *now, birds, view, batch.leader, world)
            start, still = flowed_start(batch.positions, birds, view)
            crash = fast.batch_perceived_flock_v1(
                start, *now[1:], birds, still.positions, still.predicted, still.seen,
                batch.leader, world,
            )  # fmt: skip
            return np.concatenate([crash[..., :2], v5[..., 2:]], axis=-1)
        own, heads = batch.positions[:, birds], batch.headings[:, birds]
        extra = perceived_headings(own, heads, view, batch.leader, world.neighbour_radius)
        return np.concatenate([phi, extra], axis=-1)
