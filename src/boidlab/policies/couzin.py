"""Couzin et al. (2002), "Collective memory and spatial sorting in animal groups", in 2D.

Each bird sees others in three zones around it: *repulsion* (closer than r_r), then
*orientation* (closer than r_o), then *attraction* (closer than r_a), and nothing in a
blind angle behind it (360 - field_of_view degrees). With any neighbour in its repulsion
zone it turns away from them and ignores the rest; otherwise it heads for the mean of
its orientation neighbours' headings (its own included) and the directions to its
attraction neighbours (half each, as unit vectors, when both zones hold birds). The
wanted direction gets a Gaussian error (``noise`` radians, standard deviation), and the
bird turns towards it by at most ``turning_rate * tau`` degrees a step, then moves
``speed * tau``. Over the width of the orientation zone Couzin found (in 3D) four
states: swarm, torus (a mill), dynamic parallel and highly parallel, and that which one
a group reaches depends on where it came from (collective memory); docs/biology.md says
which of them this 2D model shows.

``topological=k`` (Ballerini et al. 2008): the orientation and attraction zones hold the
bird's k nearest visible birds outside its repulsion zone, whatever their distance
(those closer than r_o orient, the others attract); repulsion stays metric.

:func:`couzin_step` runs the compiled kernel (:mod:`boidlab.policies.collective_kernels`)
on the fast path, :func:`couzin_step_reference` otherwise; B worlds at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_positive
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import heading_vectors, signed_turn, vector_headings, wrap_degrees
from boidlab.core.neighbours import check_topological


@dataclass(frozen=True)
class CouzinConfig:
    """Couzin's model in 2D; lengths in units of the repulsion radius (the paper's r_r = 1),
    times in seconds. The defaults are the paper's (its Table 1) with a torus-forming
    orientation zone."""

    repulsion: float = doc("Radius of the zone of repulsion r_r.", 1.0)
    orientation: float = doc("Outer radius of the zone of orientation r_o (> r_r).", 3.0)
    attraction: float = doc("Outer radius of the zone of attraction r_a (> r_o).", 15.0)
    field_of_view: float = doc(
        "Field of perception alpha, degrees in (0, 360]; the rest, behind, is blind.", 270.0
    )
    turning_rate: float = doc("Largest turn theta, degrees per second.", 40.0)
    speed: float = doc("Speed s, lengths per second.", 3.0)
    noise: float = doc("Standard deviation of the heading error, radians.", 0.05)
    tau: float = doc("Time step tau, seconds.", 0.1)
    topological: int = doc(
        "0: metric zones; k > 0: orientation and attraction over the k nearest visible "
        "birds outside the repulsion zone, whatever their distance.",
        0,
    )

    def __post_init__(self) -> None:
        check_fields(self, "couzin")
        require_positive(
            "couzin",
            repulsion=self.repulsion,
            field_of_view=self.field_of_view,
            turning_rate=self.turning_rate,
            speed=self.speed,
            tau=self.tau,
        )
        if not self.repulsion < self.orientation < self.attraction:
            raise ConfigError(
                "couzin's zone radii must be ordered repulsion < orientation < attraction, "
                f"got {self.repulsion:g}, {self.orientation:g}, {self.attraction:g}"
            )
        if self.field_of_view > 360.0:
            raise ConfigError(
                f"couzin.field_of_view must be at most 360 degrees, got {self.field_of_view:g}"
            )
        if not 0.0 <= self.noise <= 2.0 * math.pi:
            raise ConfigError(f"couzin.noise must be in [0, 2 pi] radians, got {self.noise!r}")
        if self.topological < 0:
            raise ConfigError(f"couzin.topological must be 0 or more, got {self.topological}")

    @property
    def max_turn(self) -> float:
        """The largest turn in one step, degrees."""
        return self.turning_rate * self.tau

    @property
    def step(self) -> float:
        """The distance flown in one step."""
        return self.speed * self.tau

    def with_orientation_width(self, width: float) -> CouzinConfig:
        """This model with r_o = r_r + ``width`` (Couzin's delta r_o), the attraction
        zone's width kept."""
        return replace(
            self,
            orientation=self.repulsion + width,
            attraction=self.attraction - self.orientation + self.repulsion + width,
        )


def couzin_step_reference(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    cfg: CouzinConfig,
    noise_deg: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One step of B worlds in NumPy (the reference).

    positions (B, N, 2); headings (B, N) degrees; noise_deg (B, N) each bird's heading
    error this step in degrees. Returns the new positions and headings.
    """
    n = positions.shape[1]
    u = heading_vectors(headings)  # (B, N, 2)
    d = positions[:, None, :, :] - positions[:, :, None, :]  # (B, i, j, 2): j seen from i
    dist = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])
    eye = np.eye(n, dtype=bool)[None]
    facing = u[:, :, None, 0] * d[..., 0] + u[:, :, None, 1] * d[..., 1]
    cos_half = math.cos(math.radians(cfg.field_of_view / 2))
    seen = ~eye & (dist > 0) & ~(facing < cos_half * dist)
    safe = np.where(dist > 0, dist, 1.0)
    unit = d / safe[..., None]
    rep = seen & (dist < cfg.repulsion)
    if cfg.topological == 0:
        ori = seen & ~rep & (dist < cfg.orientation)
        att = seen & ~rep & ~ori & (dist < cfg.attraction)
    else:
        outer = seen & ~rep
        ranked = np.where(outer, dist, np.inf)
        # stable sort: ties to the lower index, as the kernel keeps them
        nearest = np.argsort(ranked, axis=2, kind="stable")[:, :, : cfg.topological]
        chosen = np.zeros_like(outer)
        np.put_along_axis(chosen, nearest, True, axis=2)
        chosen &= outer
        ori = chosen & (dist < cfg.orientation)
        att = chosen & ~ori
    nr, no, na = rep.sum(2), ori.sum(2), att.sum(2)
    d_r = -(unit * rep[..., None]).sum(2)
    d_o = (u[:, None, :, :] * ori[..., None]).sum(2) + u * (no > 0)[..., None]
    d_a = (unit * att[..., None]).sum(2)
    lo = np.linalg.norm(d_o, axis=-1, keepdims=True)
    la = np.linalg.norm(d_a, axis=-1, keepdims=True)
    both_ok = (lo > 0) & (la > 0)
    both = np.where(
        both_ok, 0.5 * (d_o / np.where(lo > 0, lo, 1) + d_a / np.where(la > 0, la, 1)), 0.0
    )
    want_vec = np.where(
        (nr > 0)[..., None],
        d_r,
        np.where(
            ((no > 0) & (na > 0))[..., None],
            both,
            np.where((no > 0)[..., None], d_o, np.where((na > 0)[..., None], d_a, 0.0)),
        ),
    )
    moving = (want_vec * want_vec).sum(-1) > 0
    want = np.where(moving, vector_headings(want_vec), headings) + noise_deg
    turn = np.clip(signed_turn(headings, want), -cfg.max_turn, cfg.max_turn)
    new_head = wrap_degrees(headings + turn)
    new_head = np.where(new_head >= 360.0, 0.0, new_head)
    return positions + cfg.step * heading_vectors(new_head), new_head


def couzin_step(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    cfg: CouzinConfig,
    noise_deg: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One step of B worlds: the compiled kernel on the fast path, else the reference
    (:func:`couzin_step_reference` gives the arguments)."""
    from boidlab.core import backend

    if cfg.topological:
        check_topological(cfg.topological, positions.shape[1])
    if not backend.fast_path():
        return couzin_step_reference(positions, headings, cfg, noise_deg)
    from boidlab.policies.collective_kernels import couzin_batch

    out_pos = np.empty_like(positions)
    out_head = np.empty_like(headings)
    couzin_batch(
        np.ascontiguousarray(positions, dtype=np.float64),
        np.ascontiguousarray(headings, dtype=np.float64),
        float(cfg.repulsion),
        float(cfg.orientation),
        float(cfg.attraction),
        math.cos(math.radians(cfg.field_of_view / 2)),
        int(cfg.topological),
        float(cfg.max_turn),
        float(cfg.step),
        np.ascontiguousarray(noise_deg, dtype=np.float64),
        out_pos,
        out_head,
    )
    return out_pos, out_head


def disc_start(
    rng: np.random.Generator, n: int, radius: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A start as Couzin's: positions uniform in a disc of ``radius`` about the origin
    (n, 2), headings uniform (n,)."""
    r = radius * np.sqrt(rng.random(n))
    a = rng.random(n) * 2 * np.pi
    positions = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    return positions, rng.random(n) * 360.0


class CouzinFlight:
    """B worlds of Couzin's model flying in lockstep, each with its own random stream
    (seeded by its seed and ``stream``), so a world flies the same in any batch.

    positions (B, N, 2) and headings (B, N) are the state now; :meth:`run` moves them on
    and returns the per-step states a caller asks to keep.
    """

    def __init__(self, seeds: list[int], n: int, start_radius: float, stream: int = 0) -> None:
        self.rngs = [
            np.random.default_rng(np.random.SeedSequence(s, spawn_key=(2002, n, stream)))
            for s in seeds
        ]
        starts = [disc_start(rng, n, start_radius) for rng in self.rngs]
        self.positions = np.stack([p for p, _ in starts])
        self.headings = np.stack([h for _, h in starts])

    def step(self, cfg: CouzinConfig) -> None:
        """One step of every world under ``cfg``."""
        n = self.headings.shape[1]
        noise = np.stack([rng.standard_normal(n) for rng in self.rngs])
        self.positions, self.headings = couzin_step(
            self.positions, self.headings, cfg, np.degrees(cfg.noise * noise)
        )
