"""The leader seen by line of sight: ``flock-sight-v4``, beyond the paper.

Among obstacles a bird of ``flock-walls-v4`` is drawn straight at its leader even
when an obstacle stands between them: its only sense of the obstacle is the wall
feature, within the wall radius. Here a bird looks along the line to its leader, up
to :data:`SIGHT` ahead. When a wall (or an obstacle) blocks that line, the leader is
hidden and the bird steers by the way round instead: the nearest bearing, turning
from the leader's in steps of :data:`FAN_STEP` up to :data:`FAN` degrees either
side, whose line is clear for as far as the bird looks (the side its heading already
leans to first, at equal turns). Its two leader features then take the way point
(that far along the clear bearing as the leader is away) for the leader's place and
the clear bearing for the leader's heading. Where the line is clear, or no bearing
is, the features are flock-walls-v4's, to the bit.

A line is blocked where it passes within :data:`MARGIN` of a wall, or within half
the bird's own clearance when it is nearer a wall than that (so that a bird already
close to a wall can still see along it). Looking is sampled every
:data:`SIGHT_STEP` along each line, through :meth:`boidlab.core.maze.Maze.wall_distance`:
local sensing, never the map. Everything is NumPy over any leading axes, so one
world and a batch of worlds run the same code.

How a bird looks is a :class:`Look`: how far round (``flock-sight-v8``: all the way),
how much room it sees beside a wall, whether it looks a few units ahead too and which
side it tries first (``flock-sight-v9``: away from the walls it sees, so that birds
either side of an obstacle part to their own sides), how firmly it keeps to that side and
how steeply its way may close on a wall it is near (``flock-sight-v10``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.geometry import (
    distances,
    heading_vectors,
    signed_turn,
    vector_headings,
    wrap_degrees,
)
from boidlab.core.maze import Maze
from boidlab.core.world import Candidates, WorldConfig
from boidlab.features.base import FeatureSet, Snapshot
from boidlab.features.flock import pulled, softened, turn_towards
from boidlab.features.maze import FLOCK_WALLS_V4, FLOCK_WALLS_V7, WALL_RADIUS

SIGHT = 160.0
"""How far along a line a bird looks for walls, world units (twice the course's
obstacle radius)."""

SIGHT_STEP = 5.0
"""Spacing of the looks along a line, world units (a quarter of a maze cell)."""

MARGIN = WALL_RADIUS
"""A line passing nearer a wall than this is blocked, world units."""

CLEARANCE_SHARE = 0.5
"""Nearer a wall than :data:`MARGIN`, a line is blocked where it passes within this share
of the bird's own clearance."""

FAN = 90.0
"""The widest turn from the leader's bearing a bird looks along, degrees."""

FAN_STEP = 5.0
"""The step between the bearings a bird looks along, degrees."""

WIDE_FAN = 180.0
"""``flock-sight-v8``'s widest turn: every bearing round, so that a bird pressed on an
obstacle's face, with nothing clear within :data:`FAN` of the leader's bearing, still
finds a way off it."""

WIDE_CLEARANCE_SHARE = 0.75
"""``flock-sight-v8``'s share of the bird's own clearance that blocks a line nearer a
wall than :data:`MARGIN` (:data:`CLEARANCE_SHARE`: half): a bird close to a wall sees
less room along it."""

NEAR_LOOKS = (1.0, 2.0, 3.0, 4.0)
"""The looks a :class:`Look` with ``near`` adds before the first :data:`SIGHT_STEP`, world
units: a line that dips towards a wall in the bird's next steps (a corner of an
obstacle's rasterised face) is blocked."""

TOUCH_FLOOR = 0.5
"""``flock-sight-v9``'s least margin, world units: a line passing within this of a wall is
blocked however close to a wall the bird is, so that a bird stopped on a wall's face (a
fraction of a unit off it, whose share of that clearance is less) takes a way that leaves
the face rather than one grazing along it."""

SIDE_SLACK = 10.0
"""``flock-sight-v10``'s slack, degrees (two fan steps): a bird goes round its own side of
an obstacle unless the way round the other side turns more than this less from its
leader's bearing. A line along the face, tilted a degree towards it by where the leader
is, then no longer sends a bird beside the face across the axis into the birds coming
the other way."""

STEEPEST = 10.0
"""``flock-sight-v10``'s steepest closing on a wall, degrees: a bird within the wall
radius blocks every line that, at one of the :data:`NEAR_LOOKS`, is nearer a wall than
its own clearance less tan(10 degrees) a unit along. Its way then leaves the wall or
runs along it, never into a corner of the face's steps, where each step it took would
bring it nearer the wall."""

FAN_CHUNK = 12
"""Bearings the NumPy reference looks along at once (6 turns either side); the next
only for birds that saw no clear one in these (compiled, each bird stops at its first
clear one)."""


@dataclass(frozen=True)
class Look:
    """How a bird looks for its way round (``flock-sight-v4``'s look by default): up to
    ``fan`` degrees either side of its leader's bearing; nearer a wall than
    :data:`MARGIN` a line is blocked where it passes within ``share`` of the bird's
    clearance, and never less than ``floor`` (so that a bird stopped on a wall's face
    takes a way off it); ``near`` looks also at :data:`NEAR_LOOKS`; ``by_side`` turns first
    away from the walls the bird sees (:func:`obstacle_lean`), else the way its heading
    leans; ``side_slack`` keeps to that first side unless the other's way turns more than
    that many degrees less; ``steepest`` (degrees, None: no such limit) blocks the lines
    that close on a wall the bird is within the wall radius of faster than that
    (:func:`closing`)."""

    fan: float = FAN
    share: float = CLEARANCE_SHARE
    floor: float = 0.0
    near: bool = False
    by_side: bool = False
    side_slack: float = 0.0
    steepest: float | None = None

    def looks(self) -> NDArray[np.float64]:
        """How far along a line each look is: every :data:`SIGHT_STEP` up to
        :data:`SIGHT`, after :data:`NEAR_LOOKS` where ``near``."""
        along = np.arange(SIGHT_STEP, SIGHT + SIGHT_STEP, SIGHT_STEP)
        return np.concatenate([NEAR_LOOKS, along]) if self.near else along


class Way(NamedTuple):
    """Each bird's way to its leader (leading axes (...)): whether the leader is hidden
    and a clear bearing was found, that bearing (degrees) and the way point (..., 2)."""

    hidden: NDArray[np.bool_]
    bearing: NDArray[np.float64]
    point: NDArray[np.float64]


def _looks_of(along: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """``along``, or the default :meth:`Look.looks` where it is None."""
    return Look().looks() if along is None else along


def _walked(
    kernel: str,
    reference: Callable[..., NDArray[Any]],
    maze: Maze,
    positions: NDArray[np.float64],
    bearings: NDArray[np.float64],
    length: NDArray[np.float64],
    margin: NDArray[np.float64],
    along: NDArray[np.float64],
    **options: Any,
) -> NDArray[Any]:
    """The lines from ``positions`` along ``bearings``, looked along at ``along``, walked
    by the line walk ``kernel`` of :mod:`boidlab.core.walls` (their unit vectors computed
    in NumPy), or by its NumPy ``reference`` where the compiled path is off or numba does
    not work here; ``options`` go to either as they are."""
    from boidlab.core import backend, walls

    if not (backend.fast_path() and walls.usable()):
        return reference(maze, positions, bearings, length, margin, along, **options)
    units = heading_vectors(bearings)
    walk = getattr(walls, kernel)
    return walk(
        maze.walls, maze.cell_size, positions, units, along, length, margin, MARGIN, **options
    )


def _blocked(
    maze: Maze,
    positions: NDArray[np.float64],
    bearings: NDArray[np.float64],
    length: NDArray[np.float64],
    margin: NDArray[np.float64],
    along: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_]:
    """(M, K): whether the line from each of ``positions`` (M, 2) along each of its
    ``bearings`` (M, K) passes within ``margin`` (M,) of a wall in its first ``length``
    (M,), looked along at ``along`` (the default :meth:`Look.looks` if None). Compiled
    where it can be (:func:`boidlab.core.walls.lines_blocked`, each line left at its first
    blocked look; the same answers), else :func:`blocked_reference`."""
    looks = _looks_of(along)
    return _walked(
        "lines_blocked", blocked_reference, maze, positions, bearings, length, margin, looks
    )


def _first_clear(
    maze: Maze,
    positions: NDArray[np.float64],
    bearings: NDArray[np.float64],
    length: NDArray[np.float64],
    margin: NDArray[np.float64],
    along: NDArray[np.float64] | None = None,
    walked: NDArray[np.bool_] | None = None,
) -> NDArray[np.intp]:
    """(M,): the first of each bird's ``bearings`` (M, K), in order, whose line
    :func:`_blocked` finds clear, -1 where none is; the lines ``walked`` (M, K) marks
    False (None: none) are passed over, never walked and never the answer. Compiled
    where it can be (:func:`boidlab.core.walls.first_clear`: no line walked after the
    first clear one), else :func:`first_clear_reference`."""
    looks = _looks_of(along)
    return _walked(
        "first_clear",
        first_clear_reference,
        maze,
        positions,
        bearings,
        length,
        margin,
        looks,
        walked=walked,
    )


def first_clear_reference(
    maze: Maze,
    positions: NDArray[np.float64],
    bearings: NDArray[np.float64],
    length: NDArray[np.float64],
    margin: NDArray[np.float64],
    along: NDArray[np.float64] | None = None,
    walked: NDArray[np.bool_] | None = None,
) -> NDArray[np.intp]:
    """:func:`_first_clear` in NumPy: :data:`FAN_CHUNK` bearings at a time, the next
    chunk only for birds that found none clear in this one (most stop in the first)
    and have a line ``walked`` in it or after it."""
    first = np.full(bearings.shape[0], -1, dtype=np.intp)
    left = np.arange(bearings.shape[0])
    for start in range(0, bearings.shape[1], FAN_CHUNK):
        if walked is not None:
            left = left[walked[left, start:].any(axis=1)]
        if not left.size:
            break
        chunk = bearings[left, start : start + FAN_CHUNK]
        clear = ~blocked_reference(maze, positions[left], chunk, length[left], margin[left], along)
        if walked is not None:
            clear &= walked[left, start : start + FAN_CHUNK]
        seen = clear.any(axis=1)
        first[left[seen]] = start + np.argmax(clear[seen], axis=1)
        left = left[~seen]
    return first


def blocked_reference(
    maze: Maze,
    positions: NDArray[np.float64],
    bearings: NDArray[np.float64],
    length: NDArray[np.float64],
    margin: NDArray[np.float64],
    along: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_]:
    """:func:`_blocked` in NumPy: every look along every line at once."""
    along = _looks_of(along)  # (S,)
    points = (
        positions[:, None, None, :]
        + along[:, None] * heading_vectors(bearings)[:, :, None, :]  # (M, K, S, 2)
    )
    near = maze.wall_distance(points, MARGIN) < margin[:, None, None]
    return (near & (along <= length[:, None, None])).any(axis=-1)


def way_to_leader(
    maze: Maze,
    positions: NDArray[np.float64],
    leader: NDArray[np.float64],
    headings: NDArray[np.float64],
    look: Look = Look(),
) -> Way:
    """The :class:`Way` of birds at ``positions`` (..., 2), heading ``headings`` (...),
    to a leader at ``leader`` (broadcast to positions), looking as ``look`` says: the
    nearest clear bearing, the side it turns to first tried first at equal turns."""
    shape = np.shape(headings)
    p = np.broadcast_to(positions, (*shape, 2)).reshape(-1, 2)
    lead = np.broadcast_to(leader, (*shape, 2)).reshape(-1, 2)
    heading = np.reshape(headings, -1)
    away = distances(p, lead)
    bearing = vector_headings(lead - p)
    length = np.minimum(away, SIGHT)
    clearance = maze.wall_distance(p, MARGIN)  # inf beyond the margin
    margin = np.maximum(np.minimum(MARGIN, look.share * clearance), look.floor)
    along = look.looks()
    hidden = _blocked(maze, p, bearing[:, None], length, margin, along)[:, 0]
    way = bearing.copy()
    h = np.flatnonzero(hidden)
    hidden[h] = False  # until a clear bearing is seen
    lean = np.where(signed_turn(bearing[h], heading[h]) < 0, -1.0, 1.0)
    if look.by_side and h.size:
        lean = obstacle_lean(maze, p[h], bearing[h], lean)
    turns = np.arange(FAN_STEP, look.fan + FAN_STEP / 2, FAN_STEP)
    order = np.stack([turns, -turns], axis=-1).reshape(-1)  # +5, -5, +10, -10, ...
    if h.size:
        if look.side_slack or look.steepest is not None:
            lines = (p[h], bearing[h], lean, turns, length[h], margin[h])
            found, seen = _way_by_side(maze, *lines, look, clearance[h])
        else:
            tried = wrap_degrees(bearing[h, None] + lean[:, None] * order)  # (H, turns), in order
            first = _first_clear(maze, p[h], tried, length[h], margin[h], along)
            seen = first >= 0
            found = tried[np.arange(h.size), np.maximum(first, 0)]
        way[h[seen]] = found[seen]
        hidden[h[seen]] = True
    point = p + away[:, None] * heading_vectors(way)
    return Way(hidden.reshape(shape), way.reshape(shape), point.reshape(*shape, 2))


def _way_by_side(
    maze: Maze,
    positions: NDArray[np.float64],
    bearing: NDArray[np.float64],
    lean: NDArray[np.float64],
    turns: NDArray[np.float64],
    length: NDArray[np.float64],
    margin: NDArray[np.float64],
    look: Look,
    clearance: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(H,) the way's bearing and whether one is clear, for hidden birds at ``positions``
    (H, 2) whose leader bears ``bearing`` (H,), ``clearance`` (H,) off the walls: the
    least clear turn on the side ``lean`` (H,) says, unless the other side's is more than
    ``look.side_slack`` degrees less (at 0, :func:`way_to_leader`'s interleaved search, the
    same bearing); lines that :func:`closing` finds too steep (measuring the clearance if
    None) are not clear. Each side is one compiled search, the other side's only over
    the turns by which it could still win."""
    along = look.looks()
    rows = np.arange(bearing.shape[0])
    both = [wrap_degrees(bearing[:, None] + side[:, None] * turns) for side in (lean, -lean)]
    steep = np.zeros((bearing.shape[0], 2 * turns.size), dtype=bool)
    if look.steepest is not None:  # both sides' lines at once
        steep = closing(maze, positions, np.hstack(both), length, look.steepest, clearance)
    own_steep, other_steep = np.hsplit(steep, 2)
    # The first side, then the other only over the turns by which it could still win:
    # more than side_slack less than the first side's (all of them where it found none).
    own_first = _first_clear(maze, positions, both[0], length, margin, along, ~own_steep)
    own_seen = own_first >= 0
    own_turn = np.where(own_seen, turns[own_first], np.inf)
    winning = (turns + look.side_slack < own_turn[:, None]) & ~other_steep
    other_first = _first_clear(maze, positions, both[1], length, margin, along, winning)
    other_seen = other_first >= 0
    own = both[0][rows, np.maximum(own_first, 0)]
    other = both[1][rows, np.maximum(other_first, 0)]
    return np.where(own_seen & ~other_seen, own, other), own_seen | other_seen


def closing(
    maze: Maze,
    positions: NDArray[np.float64],
    tried: NDArray[np.float64],
    length: NDArray[np.float64],
    steepest: float,
    clearance: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_]:
    """(M, K): which of the lines from ``positions`` (M, 2) along ``tried`` (M, K) close on a
    wall faster than ``steepest`` degrees: for a bird within :data:`MARGIN` of a wall (its
    ``clearance`` c (M,), measured here if None), a line with a look k of
    :data:`NEAR_LOOKS` (within its ``length`` (M,)) nearer a wall than c - k tan(steepest).
    Birds farther off refuse none."""
    own = maze.wall_distance(positions, MARGIN) if clearance is None else clearance
    inside = np.flatnonzero(np.isfinite(own))
    out = np.zeros(tried.shape, dtype=bool)
    if not inside.size:
        return out
    slope = np.tan(np.deg2rad(steepest))
    at, lines, reach = positions[inside], tried[inside], length[inside]
    for k in NEAR_LOOKS:
        limit = own[inside] - k * slope
        out[inside] |= _blocked(maze, at, lines, np.minimum(reach, k), limit, np.array([k]))
    return out


def obstacle_lean(
    maze: Maze,
    positions: NDArray[np.float64],
    bearings: NDArray[np.float64],
    lean: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Which way (+1 clockwise, -1 anticlockwise) each bird at ``positions`` (M, 2)
    turns first from its leader's ``bearings`` (M,): away from the side of that line
    where the walls within :data:`SIGHT` lie (their centroid,
    :meth:`boidlab.core.maze.Maze.wall_centroid`), so that it goes round an obstacle on
    the side its line of sight already passes it; ``lean`` (M,) where it sees no wall
    or the centroid lies on the line. Birds either side of an obstacle's axis thus part
    to their own sides rather than cross in front of it."""
    centroid, seen = maze.wall_centroid(positions, SIGHT)
    side = signed_turn(bearings, vector_headings(centroid - positions))
    return np.where(seen & (side != 0), -np.sign(side), lean)


LEADER_COLUMNS = ("leader_delta", "leader_heading_delta")
"""The features the way replaces where the leader is hidden."""


def by_sight(
    phi: NDArray[np.float64],
    names: tuple[str, ...],
    way: Way,
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    leader: NDArray[np.float64],
    candidates: Candidates,
) -> NDArray[np.float64]:
    """``phi`` (..., M, 91, F) with its leader features (named in ``names``) taken from
    each hidden bird's ``way``: the change of distance to the way point and of the angle
    to the way's bearing under each action. Birds at ``positions`` (..., M, 2) heading
    ``headings`` (..., M), their leader at ``leader`` (..., 1, 2); ``candidates`` the
    actions' outcomes (..., M, 91)."""
    delta, heading = (names.index(n) for n in LEADER_COLUMNS)
    away = distances(positions, leader)
    to_way = distances(candidates.positions, way.point[..., None, :]) - away[..., None]
    turned = turn_towards(headings, candidates.headings, way.bearing, way.hidden)
    out = phi.copy()
    hide = way.hidden[..., None]
    out[..., delta] = np.where(hide, to_way, phi[..., delta])
    out[..., heading] = np.where(hide, turned, phi[..., heading])
    return out


@dataclass(frozen=True)
class _Sighted:
    """A set's features with its leader seen by sight (a class, so it pickles), looking
    as ``look`` says."""

    base: FeatureSet
    look: Look = Look()

    def __call__(self, snapshot: Snapshot, birds: NDArray[np.intp], cand: Candidates) -> np.ndarray:
        phi = self.base(snapshot, birds)  # its fastest form (the same arithmetic)
        if snapshot.maze is None:
            return phi
        s = snapshot.state
        at, facing = s.positions[birds], s.headings[birds]
        lead = s.positions[snapshot.leader][None]
        way = way_to_leader(snapshot.maze, at, lead, facing, self.look)
        if not way.hidden.any():
            return phi
        return by_sight(phi, self.base.feature_names, way, at, facing, lead, cand)


@dataclass(frozen=True)
class _SightedBatch:
    """The batched form of :class:`_Sighted`: every world at once."""

    base: FeatureSet
    look: Look = Look()

    def __call__(
        self,
        batch: FlockBatch,
        predicted: NDArray[np.float64],
        birds: NDArray[np.intp],
        world: WorldConfig,
        maze: Maze | None,
    ) -> NDArray[np.float64]:
        assert self.base.batched is not None
        phi = self.base.batched(batch, predicted, birds, world, maze)
        if maze is None:
            return phi
        at, facing = batch.positions[:, birds], batch.headings[:, birds]
        lead = batch.positions[:, batch.leader][:, None]
        way = way_to_leader(maze, at, lead, facing, self.look)
        if not way.hidden.any():
            return phi
        cand = batch.candidates(birds, world.max_speed)  # only where some bird needs them
        return by_sight(phi, self.base.feature_names, way, at, facing, lead, cand)


def with_sight(
    base: FeatureSet,
    name: str,
    description: str,
    look: Look = Look(),
) -> FeatureSet:
    """``base`` with its leader features taken from the way round where the leader is
    hidden (:func:`by_sight`), on both its paths, looking as ``look`` says."""
    return FeatureSet(
        name=name,
        task=base.task,
        feature_names=base.feature_names,
        compute=_Sighted(base, look),
        description=description,
        batched=_SightedBatch(base, look),
    )


FLOCK_SIGHT_V4 = with_sight(
    FLOCK_WALLS_V4,
    "flock-sight-v4",
    "flock-walls-v4 with its leader seen by line of sight: where a wall or obstacle hides "
    "the leader, its two leader features follow the nearest clear bearing round it; "
    "beyond the paper (docs/flock-v3.md)",
)

FLOCK_SIGHT_V7 = with_sight(
    FLOCK_WALLS_V7,
    "flock-sight-v7",
    "flock-walls-v7 with its leader seen by line of sight, as flock-sight-v4 sees it; "
    "beyond the paper (docs/flock-v3.md)",
)

FLOCK_SIGHT_V8 = with_sight(
    FLOCK_WALLS_V7,
    "flock-sight-v8",
    "flock-walls-v7 with its leader seen by line of sight, looking all the way round "
    "(flock-sight-v7: up to 90 degrees either side of the leader's bearing) and seeing "
    "less room beside a wall; beyond the paper (docs/flock-v3.md)",
    Look(fan=WIDE_FAN, share=WIDE_CLEARANCE_SHARE),
)

FLOCK_SIGHT_V9 = with_sight(
    FLOCK_WALLS_V7,
    "flock-sight-v9",
    "flock-sight-v8 turning first away from the walls it sees (so that birds either side "
    "of an obstacle part to their own sides), looking also a few units ahead and taking "
    "a way off a wall's face it is stopped on; beyond the paper (docs/flock-v3.md)",
    Look(fan=WIDE_FAN, share=WIDE_CLEARANCE_SHARE, floor=TOUCH_FLOOR, near=True, by_side=True),
)

FLOCK_SIGHT_V10 = with_sight(
    FLOCK_WALLS_V7,
    "flock-sight-v10",
    "flock-sight-v9 keeping to its own side of an obstacle unless the other side's way "
    "turns much less, and, within the wall radius, never taking a way that closes on the "
    "wall; beyond the paper (docs/flock-v3.md)",
    Look(
        fan=WIDE_FAN,
        share=WIDE_CLEARANCE_SHARE,
        floor=TOUCH_FLOOR,
        near=True,
        by_side=True,
        side_slack=SIDE_SLACK,
        steepest=STEEPEST,
    ),
)

FLOCK_SIGHT_V11 = softened(
    FLOCK_SIGHT_V10,
    "flock-sight-v11",
    "flock-sight-v10 with its closeness features soft at their radius, as flock-v8's, for "
    "flock-v8's recipe; beyond the paper (docs/flock-v3.md)",
)

FLOCK_SIGHT_V12 = pulled(
    FLOCK_SIGHT_V11,
    "flock-sight-v12",
    "flock-sight-v11 with its pull to the leader grown with the square root of the "
    "leader's distance, as flock-v9's, for flock-v9's recipe; beyond the paper "
    "(docs/flock-v3.md)",
)
