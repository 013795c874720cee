"""Vicsek et al. (1995), "Novel type of phase transition in a system of self-driven
particles": the simplest model of collective motion.

Every bird flies at one constant speed ``v``. Each step it takes the mean direction of
the birds within radius ``r`` of it (itself included) and adds a uniform angular error
in [-eta/2, eta/2]; then all birds move at once, in a periodic square box of side ``L``.
The order parameter (the flock's polarization, |mean unit heading|) goes from 1 at no
noise to about 1/sqrt(N) at eta = 2 pi, through a transition that sharpens as N grows.

The birds are boidlab's arrays (positions, headings in degrees, the paper's convention)
and move synchronously, as every flock of boidlab does; :func:`vicsek_step` runs the
compiled kernel (:mod:`boidlab.policies.collective_kernels`) on the fast path and
:func:`vicsek_step_reference` otherwise. B worlds step at once, each with its own noise
and its own random stream, so a world flies the same alone or in any batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_positive
from boidlab.core.errors import ConfigError
from boidlab.core.geometry import heading_vectors, vector_headings, wrap_degrees
from boidlab.core.periodic import periodic_pairs, wrap
from boidlab.metrics.flock import polarization

MAX_NOISE = 2.0 * math.pi


@dataclass(frozen=True)
class VicsekConfig:
    """Vicsek's model; lengths in units of the interaction radius (the paper's r = 1)."""

    radius: float = doc("Interaction radius r: a bird aligns with those closer than it.", 1.0)
    speed: float = doc("Constant speed v, lengths per step (the paper's 0.03).", 0.03)
    noise: float = doc(
        "Noise amplitude eta, radians in [0, 2 pi]: the heading error is uniform in "
        "[-eta/2, eta/2].",
        2.0,
    )
    periodic: bool = doc(
        "Whether the box is periodic; Vicsek's model needs it (a bird leaving one side "
        "returns at the other), so false is refused.",
        True,
    )

    def __post_init__(self) -> None:
        check_fields(self, "vicsek")
        require_positive("vicsek", radius=self.radius, speed=self.speed)
        check_noise(self.noise)
        if not self.periodic:
            raise ConfigError(
                "vicsek.periodic must be true: Vicsek's model is defined in a periodic box"
            )


def check_noise(noise: float) -> None:
    """Refuse a Vicsek noise amplitude outside [0, 2 pi] in one sentence."""
    if not (isinstance(noise, int | float) and 0.0 <= noise <= MAX_NOISE):
        raise ConfigError(f"vicsek.noise must be in [0, 2 pi] radians, got {noise!r}")


def box_side(n: int, density: float) -> float:
    """The side L of the periodic box that holds ``n`` birds at ``density`` (birds per
    unit area): sqrt(n / density)."""
    if n < 1 or not density > 0:
        raise ConfigError(
            f"a Vicsek box needs at least 1 bird and a density > 0, got {n}, {density}"
        )
    return math.sqrt(n / density)


def random_start(
    rng: np.random.Generator, n: int, box: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Vicsek's start: positions uniform in the box (n, 2), headings uniform (n,)."""
    positions = rng.random((n, 2)) * box
    headings = rng.random(n) * 360.0
    return wrap(positions, box), wrap_degrees(headings)


def vicsek_step_reference(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    box: float,
    cfg: VicsekConfig,
    noise: NDArray[np.float64],
    draws: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One step of B worlds in NumPy (the reference).

    positions (B, N, 2) in [0, box); headings (B, N) degrees; noise (B,) each world's
    eta in radians; draws (B, N) uniform in [0, 1). Returns the new positions and
    headings.
    """
    new_pos = np.empty_like(positions)
    new_head = np.empty_like(headings)
    for b in range(positions.shape[0]):
        u = heading_vectors(headings[b])
        total = u.copy()
        i, j, _ = periodic_pairs(positions[b], cfg.radius, box)
        np.add.at(total, i, u[j])
        np.add.at(total, j, u[i])
        h = wrap_degrees(vector_headings(total) + math.degrees(noise[b]) * (draws[b] - 0.5))
        new_head[b] = np.where(h >= 360.0, 0.0, h)
        new_pos[b] = wrap(positions[b] + cfg.speed * heading_vectors(new_head[b]), box)
    return new_pos, new_head


def vicsek_step(
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    box: float,
    cfg: VicsekConfig,
    noise: NDArray[np.float64],
    draws: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One step of B worlds: the compiled kernel on the fast path, else the reference
    (:func:`vicsek_step_reference` gives the arguments)."""
    from boidlab.core import backend

    if cfg.radius > box / 2 or not backend.fast_path():
        return vicsek_step_reference(positions, headings, box, cfg, noise, draws)
    from boidlab.policies.collective_kernels import vicsek_batch

    out_pos = np.empty_like(positions)
    out_head = np.empty_like(headings)
    vicsek_batch(
        np.ascontiguousarray(positions),
        np.ascontiguousarray(headings),
        float(box),
        float(cfg.radius),
        float(cfg.speed),
        np.degrees(np.asarray(noise, dtype=np.float64)),
        np.ascontiguousarray(draws),
        out_pos,
        out_head,
    )
    return out_pos, out_head


def order_parameter(headings: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vicsek's v_a, the flock's polarization (:func:`boidlab.metrics.flock.polarization`),
    of each world: headings (..., N) -> (...)."""
    flat = np.asarray(headings, dtype=np.float64).reshape(-1, headings.shape[-1])
    return np.array([polarization(h) for h in flat]).reshape(headings.shape[:-1])


class VicsekFlight:
    """B worlds of Vicsek's model flying in lockstep, world w with its own random stream
    (seeded by ``seeds[w]``, n and ``streams[w]``), so a world flies the same in any batch.

    positions (B, N, 2) and headings (B, N) are the state now; noise (B,) each world's
    eta, radians.
    """

    def __init__(
        self,
        cfg: VicsekConfig,
        n: int,
        box: float,
        noise: list[float],
        seeds: list[int],
        streams: list[int],
    ) -> None:
        if cfg.radius > box / 2:
            raise ConfigError(
                f"the Vicsek box of side {box:.3g} is too small for radius {cfg.radius:g}: "
                "it must be at least twice the radius"
            )
        for eta in noise:
            check_noise(float(eta))
        self.cfg, self.n, self.box = cfg, n, box
        self.noise = np.array(noise, dtype=np.float64)
        self.rngs = [
            np.random.default_rng(np.random.SeedSequence(s, spawn_key=(1995, n, k)))
            for s, k in zip(seeds, streams, strict=True)
        ]
        starts = [random_start(rng, n, box) for rng in self.rngs]
        self.positions = np.stack([p for p, _ in starts])
        self.headings = np.stack([h for _, h in starts])

    def step(self) -> None:
        """One step of every world."""
        draws = np.stack([rng.random(self.n) for rng in self.rngs])
        self.positions, self.headings = vicsek_step(
            self.positions, self.headings, self.box, self.cfg, self.noise, draws
        )


def simulate_vicsek(
    cfg: VicsekConfig,
    n: int,
    box: float,
    noises: NDArray[np.float64],
    seeds: list[int],
    steps: int,
    average_last: int,
) -> NDArray[np.float64]:
    """Fly one world per (noise, seed), all as one batch, from Vicsek's random start;
    return each world's order parameter averaged over its last ``average_last`` steps,
    shape (len(noises), len(seeds)).

    A world's random stream depends on its seed, its noise's index in ``noises`` and n
    only, so it flies the same in any batch.
    """
    worlds = [(k, s) for k in range(len(noises)) for s in seeds]
    flight = VicsekFlight(
        cfg,
        n,
        box,
        [float(noises[k]) for k, _ in worlds],
        [s for _, s in worlds],
        [k for k, _ in worlds],
    )
    kept = np.zeros(len(worlds))
    for t in range(steps):
        flight.step()
        if t >= steps - average_last:
            kept += order_parameter(flight.headings)
    return (kept / max(average_last, 1)).reshape(len(noises), len(seeds))
