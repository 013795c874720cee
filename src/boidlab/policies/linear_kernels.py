"""The linear Q-learner's decisions compiled (numba): flock-v1's features, Q-values and
the epsilon-greedy choice in one pass over the birds, never the (M, 91, 4) array.

The features are flock-v1's own (:mod:`boidlab.features.fast`, bird by bird); these
kernels add what a linear Q-function makes of them: the greedy action (lowest index
among ties), its value, the features of the action taken. One world or B worlds, each
with its own weights, as :class:`boidlab.policies.LinearQPolicy` decides alone (the
tests hold them to the reference's actions and weights).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from boidlab.core.actions import N_ACTIONS
from boidlab.core.world import WorldConfig
from boidlab.features.base import Snapshot
from boidlab.features.fast import (
    CHUNK,
    _flock_v1_bird,
    _flock_v1_scratch,
    _flock_v1_world,
    flock_v1_inputs,
    snapshot_inputs,
)


@njit(cache=True, inline="always")
def _linear_greedy(phi, weights, q):
    """The greedy action (lowest index among ties) of w . phi for flock-v1 phi (4, 91);
    the values go into ``q``."""
    n_actions = q.shape[0]
    for a in range(n_actions):
        q[a] = (
            weights[0] * phi[0, a]
            + weights[1] * phi[1, a]
            + weights[2] * phi[2, a]
            + weights[3] * phi[3, a]
        )
    best = 0
    for a in range(1, n_actions):
        if q[a] > q[best]:
            best = a
    return best


@njit(cache=True, inline="always")
def _flock_v1_choice(
    b, pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t, dspeeds, grid, sums,
    weights, scratch,
):  # fmt: skip
    """Bird ``b``'s flock-v1 features (into the scratch's ``phi`` (4, 91)) and Q-values
    (its ``q``), and its greedy action; returns the action and the scratch (near, qx and
    qy replaced when they were too short)."""
    near, qx, qy, cx, cy, m1, m2, phi, q = scratch
    near, qx, qy = _flock_v1_bird(
        b, pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t, dspeeds, grid,
        sums, near, qx, qy, cx, cy, m1, m2, phi,
    )  # fmt: skip
    return _linear_greedy(phi, weights, q), (near, qx, qy, cx, cy, m1, m2, phi, q)


@njit(cache=True, inline="always")
def _write_choice(phi, q, best, override, out_max, out_arg, out_chosen, out_phi, m):
    """A bird's greedy value and action into ``out_max[m]`` and ``out_arg[m]``, the
    features of the action taken (``override`` when >= 0) into ``out_chosen[m]`` and,
    when ``out_phi`` has rows, all its features into ``out_phi[m]``."""
    out_max[m] = q[best]
    out_arg[m] = best
    taken = override if override >= 0 else best
    for f in range(4):
        out_chosen[m, f] = phi[f, taken]
    if out_phi.shape[0] > 0:
        for f in range(4):
            for a in range(phi.shape[1]):
                out_phi[m, f, a] = phi[f, a]


@njit(cache=True)
def _flock_v1_decide_birds(
    lo, hi, birds, pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t, dspeeds,
    grid, sums, weights, override, actions_only, out_phi, out_chosen, out_max, out_arg,
):  # fmt: skip
    """The decisions of the birds ``birds[lo:hi]`` of one world, one after another, into
    rows ``lo:hi`` of the outputs (as :func:`_flock_v1_all` says; ``actions_only``: only
    ``out_arg``, the override where there is one, its features left uncomputed): the
    serial body of :func:`_batch_flock_v1`'s worlds. It is called, not inlined, so that
    parallel loop stays small: numba's parallel passes cost with the size of the loop's
    body (a cold compile of the batched kernel: about 8 s less on 2 cores), and one call
    a world costs nothing measurable. :func:`_flock_v1_all` keeps its body inlined: a
    call for each chunk of its birds made one world of 4,096 about 10% slower."""
    scratch = _flock_v1_scratch(dspeeds.shape[0])
    for m in range(lo, hi):
        if actions_only and override[m] >= 0:
            out_arg[m] = override[m]
            continue
        best, scratch = _flock_v1_choice(
            birds[m], pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t,
            dspeeds, grid, sums, weights, scratch,
        )  # fmt: skip
        if actions_only:
            out_arg[m] = best
        else:
            phi, q = scratch[7], scratch[8]
            _write_choice(phi, q, best, override[m], out_max, out_arg, out_chosen, out_phi, m)


@njit(cache=True, parallel=True)
def _flock_v1_all(
    pos,
    head,
    speed,
    pred,
    birds,
    leader,
    radius,
    max_speed,
    sin_t,
    cos_t,
    dspeeds,
    weights,
    override,
    out_phi,
    out_chosen,
    out_max,
    out_arg,
):
    """flock-v1 of every bird in ``birds`` and each of its actions, and what a linear
    Q-function with ``weights`` makes of them: the best value into ``out_max``, the best
    action (lowest index among ties) into ``out_arg``, the features of the action taken
    (``override[m]`` when that is >= 0, else the best) into ``out_chosen`` (M, 4), and,
    when ``out_phi`` has rows, all features into it (M, 4, 91)."""
    grid, sums = _flock_v1_world(pos, pred, radius, max_speed)
    m_birds = birds.shape[0]
    for c in prange((m_birds + CHUNK - 1) // CHUNK):
        scratch = _flock_v1_scratch(dspeeds.shape[0])
        for m in range(c * CHUNK, min((c + 1) * CHUNK, m_birds)):
            best, scratch = _flock_v1_choice(
                birds[m], pos, head, speed, pred, leader, radius, max_speed, sin_t, cos_t,
                dspeeds, grid, sums, weights, scratch,
            )  # fmt: skip
            phi, q = scratch[7], scratch[8]
            _write_choice(phi, q, best, override[m], out_max, out_arg, out_chosen, out_phi, m)


def _run_flock_v1(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    weights: NDArray[np.float64],
    override: NDArray[np.intp] | None,
    keep_all: bool,
    out: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    m = birds.shape[0]
    if not keep_all:
        out_phi = np.empty((0, 4, N_ACTIONS))
    elif out is not None and out.shape == (m, 4, N_ACTIONS):
        out_phi = out
    else:
        out_phi = np.empty((m, 4, N_ACTIONS))
    out_chosen = np.empty((m, 4))
    out_max = np.empty(m)
    out_arg = np.empty(m, np.int64)
    _flock_v1_all(
        *snapshot_inputs(snapshot, birds),
        np.ascontiguousarray(weights, dtype=np.float64),
        np.full(m, -1, np.int64) if override is None else override.astype(np.int64),
        out_phi,
        out_chosen,
        out_max,
        out_arg,
    )
    return out_phi, out_chosen, out_max, out_arg.astype(np.intp)


def flock_v1_decide(
    snapshot: Snapshot,
    birds: NDArray[np.intp],
    weights: NDArray[np.float64],
    override: NDArray[np.intp] | None = None,
    keep: bool = False,
    out: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """What a linear Q-function on flock-v1 decides, in one pass over the birds:
    the greedy actions (M,) (lowest index among ties), the features (M, 4) of the action
    taken (``override[m]`` where that is >= 0, else the greedy one), the greedy values
    max_a Q (M,), and, with ``keep``, every feature (M, 4, 91) for :func:`decide_again`
    (else an empty array: nothing of size M x 91 is built), written into ``out`` when
    that has the shape."""
    phi, chosen, best, greedy = _run_flock_v1(snapshot, birds, weights, override, keep, out)
    return greedy, chosen, best, phi


@njit(cache=True, parallel=True)
def _batch_flock_v1(
    pos,
    head,
    speed,
    pred,
    birds,
    leader,
    radius,
    max_speed,
    sin_t,
    cos_t,
    dspeeds,
    weights,
    override,
    actions_only,
    out_phi,
    out_chosen,
    out_max,
    out_arg,
):
    """:func:`_flock_v1_all` in each of B worlds (arrays (B, N, ...)), world ``w`` with
    its own ``weights[w]`` and ``override[w]``; outputs (B, M, ...). In parallel over
    worlds; in each world the arithmetic of :func:`_flock_v1_all`, so a world decides
    as it would alone. ``actions_only``: only ``out_arg``, the action taken (the
    override where there is one, its features left uncomputed, else the greedy one)."""
    m_birds = birds.shape[0]
    for w in prange(pos.shape[0]):
        grid, sums = _flock_v1_world(pos[w], pred[w], radius, max_speed)
        _flock_v1_decide_birds(
            0, m_birds, birds, pos[w], head[w], speed[w], pred[w], leader, radius, max_speed,
            sin_t, cos_t, dspeeds, grid, sums, weights[w], override[w], actions_only,
            out_phi[w], out_chosen[w], out_max[w], out_arg[w],
        )  # fmt: skip


def _run_batch_flock_v1(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    weights: NDArray[np.float64],
    override: NDArray[np.intp],
    actions_only: bool,
    keep_all: bool,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    b, m = override.shape
    out_phi = np.empty((b, m if keep_all else 0, 4, N_ACTIONS))  # each world's (0, 4, 91): none
    out_chosen = np.empty((b, m, 4))
    out_max = np.empty((b, m))
    out_arg = np.empty((b, m), np.int64)
    _batch_flock_v1(
        *flock_v1_inputs(positions, headings, speeds, predicted, birds, leader, world),
        np.ascontiguousarray(weights, dtype=np.float64),
        np.ascontiguousarray(override, dtype=np.int64),
        actions_only,
        out_phi,
        out_chosen,
        out_max,
        out_arg,
    )
    return out_phi if keep_all else out_phi[:0], out_chosen, out_max, out_arg.astype(np.intp)


def batch_flock_v1_decide(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    weights: NDArray[np.float64],
    override: NDArray[np.intp],
    keep: bool = False,
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`flock_v1_decide` in each of B worlds (positions and predicted places
    (B, N, 2), headings and speeds (B, N)), each with its weights (B, 4) and overrides
    (B, M): the greedy actions (B, M), the taken actions' features (B, M, 4), the
    greedy values (B, M) and, with ``keep``, every feature (B, M, 4, 91)."""
    phi, chosen, best, greedy = _run_batch_flock_v1(
        positions, headings, speeds, predicted, birds, leader, world, weights, override, False, keep
    )
    return greedy, chosen, best, phi


def batch_flock_v1_actions(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    speeds: NDArray[np.float64],
    predicted: NDArray[np.float64],
    birds: NDArray[np.intp],
    leader: int,
    world: WorldConfig,
    weights: NDArray[np.float64],
    override: NDArray[np.intp],
) -> NDArray[np.intp]:
    """The actions (B, M) of ``birds`` in B worlds (positions and predicted places
    (B, N, 2), headings and speeds (B, N)), each world's linear Q-function on flock-v1
    with its weights (B, 4): ``override`` (B, M) where that is >= 0 (the explorers'
    actions), else the greedy one, as :func:`flock_v1_decide` chooses it."""
    return _run_batch_flock_v1(
        positions, headings, speeds, predicted, birds, leader, world, weights, override, True, False
    )[3]


@njit(cache=True, parallel=True)
def _decide_again(phi, weights, override, out_chosen, out_max, out_arg):
    """The greedy action, its value and the taken action's features from kept features
    phi (M, F, 91) and (new) weights (F,)."""
    m_birds, n_features, n_actions = phi.shape
    for c in prange((m_birds + CHUNK - 1) // CHUNK):
        q = np.empty(n_actions)
        for m in range(c * CHUNK, min((c + 1) * CHUNK, m_birds)):
            for a in range(n_actions):
                q[a] = 0.0
            for f in range(n_features):
                for a in range(n_actions):
                    q[a] += weights[f] * phi[m, f, a]
            best = 0
            for a in range(1, n_actions):
                if q[a] > q[best]:
                    best = a
            out_max[m] = q[best]
            out_arg[m] = best
            taken = override[m] if override[m] >= 0 else best
            for f in range(n_features):
                out_chosen[m, f] = phi[m, f, taken]


def decide_again(
    phi: NDArray[np.float64], weights: NDArray[np.float64], override: NDArray[np.intp]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`flock_v1_decide`'s answer for other weights, from the features it kept."""
    m, f, _ = phi.shape
    out_chosen = np.empty((m, f))
    out_max = np.empty(m)
    out_arg = np.empty(m, np.int64)
    _decide_again(
        phi,
        np.ascontiguousarray(weights, dtype=np.float64),
        override.astype(np.int64),
        out_chosen,
        out_max,
        out_arg,
    )
    return out_arg.astype(np.intp), out_chosen, out_max


@njit(cache=True, parallel=True)
def _batch_decide_again(phi, weights, override, out_chosen, out_max, out_arg):
    """:func:`_decide_again` in each of B worlds: phi (B, M, F, 91), weights (B, F),
    override (B, M); the same loops, world ``w`` with ``weights[w]``."""
    n_worlds, m_birds, n_features, n_actions = phi.shape
    for w in prange(n_worlds):
        q = np.empty(n_actions)
        for m in range(m_birds):
            for a in range(n_actions):
                q[a] = 0.0
            for f in range(n_features):
                for a in range(n_actions):
                    q[a] += weights[w, f] * phi[w, m, f, a]
            best = 0
            for a in range(1, n_actions):
                if q[a] > q[best]:
                    best = a
            out_max[w, m] = q[best]
            out_arg[w, m] = best
            taken = override[w, m] if override[w, m] >= 0 else best
            for f in range(n_features):
                out_chosen[w, m, f] = phi[w, m, f, taken]


def batch_decide_again(
    phi: NDArray[np.float64], weights: NDArray[np.float64], override: NDArray[np.intp]
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`decide_again` in each of B worlds: kept features (B, M, F, 91), each
    world's weights (B, F) and overrides (B, M)."""
    b, m, f, _ = phi.shape
    out_chosen = np.empty((b, m, f))
    out_max = np.empty((b, m))
    out_arg = np.empty((b, m), np.int64)
    _batch_decide_again(
        phi,
        np.ascontiguousarray(weights, dtype=np.float64),
        np.ascontiguousarray(override, dtype=np.int64),
        out_chosen,
        out_max,
        out_arg,
    )
    return out_arg.astype(np.intp), out_chosen, out_max
