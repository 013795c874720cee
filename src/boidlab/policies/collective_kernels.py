"""Compiled steps of the classic models of collective motion (numba).

Each kernel does what its NumPy reference does (:func:`boidlab.policies.vicsek.
vicsek_step_reference`, :func:`boidlab.policies.couzin.couzin_step_reference`), bird by
bird, over B worlds at once; neighbours are summed in another order (Vicsek: the
periodic cell grid's), so the two agree to rounding, which the tests check.

Headings are degrees in boidlab's convention (north 0, east 90): heading ``h`` points
along ``(sin h, -cos h)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from boidlab.core.cells import _keep_nearest


@njit(cache=True, inline="always")
def _heading_of(x, y):
    h = math.degrees(math.atan2(x, -y)) % 360.0
    return h if h < 360.0 else 0.0


@njit(cache=True)
def _unit_vectors(head):
    """x and y of each heading's unit vector (N,), (N,)."""
    n = head.shape[0]
    ux = np.empty(n)
    uy = np.empty(n)
    for i in range(n):
        rad = math.radians(head[i])
        ux[i] = math.sin(rad)
        uy[i] = -math.cos(rad)
    return ux, uy


@njit(cache=True, inline="always")
def _wrapped(x, box):
    x = x % box
    return x if x < box else 0.0


@njit(cache=True)
def _vicsek_world(pos, head, box, radius, speed, noise_deg, draws, out_pos, out_head):
    """One world of Vicsek's step: each bird takes the mean direction of the birds within
    ``radius`` (itself included, minimum image) plus uniform noise, then moves."""
    n = pos.shape[0]
    ux, uy = _unit_vectors(head)
    sx = ux.copy()
    sy = uy.copy()
    r2 = radius * radius
    half = 0.5 * box
    nc = int(box / radius)
    if nc < 3:  # too few cells for the 3 x 3 neighbourhood to be distinct: every pair
        for i in range(n):
            for j in range(i + 1, n):
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                dx -= box * np.round(dx / box)
                dy -= box * np.round(dy / box)
                if dx * dx + dy * dy < r2:
                    sx[i] += ux[j]
                    sy[i] += uy[j]
                    sx[j] += ux[i]
                    sy[j] += uy[i]
    else:
        width = box / nc
        cell = np.empty(n, np.int64)
        counts = np.zeros(nc * nc + 1, np.int64)
        for i in range(n):
            cx = min(int(pos[i, 0] / width), nc - 1)
            cy = min(int(pos[i, 1] / width), nc - 1)
            cell[i] = cy * nc + cx
            counts[cell[i] + 1] += 1
        for c in range(nc * nc):
            counts[c + 1] += counts[c]
        fill = counts[:-1].copy()
        order = np.empty(n, np.int64)
        for i in range(n):
            order[fill[cell[i]]] = i
            fill[cell[i]] += 1
        for i in range(n):
            cy, cx = divmod(cell[i], nc)
            for oy in range(cy - 1, cy + 2):
                row = (oy % nc) * nc
                for ox in range(cx - 1, cx + 2):
                    c = row + ox % nc
                    for b in range(counts[c], counts[c + 1]):
                        j = order[b]
                        if j == i:
                            continue
                        dx = pos[j, 0] - pos[i, 0]
                        dy = pos[j, 1] - pos[i, 1]
                        if dx > half:
                            dx -= box
                        elif dx < -half:
                            dx += box
                        if dy > half:
                            dy -= box
                        elif dy < -half:
                            dy += box
                        if dx * dx + dy * dy < r2:
                            sx[i] += ux[j]
                            sy[i] += uy[j]
    for i in range(n):
        h = (_heading_of(sx[i], sy[i]) + noise_deg * (draws[i] - 0.5)) % 360.0
        h = h if h < 360.0 else 0.0
        out_head[i] = h
        rad = math.radians(h)
        out_pos[i, 0] = _wrapped(pos[i, 0] + speed * math.sin(rad), box)
        out_pos[i, 1] = _wrapped(pos[i, 1] - speed * math.cos(rad), box)


@njit(cache=True, parallel=True)
def vicsek_batch(pos, head, box, radius, speed, noise_deg, draws, out_pos, out_head):
    """Vicsek's step for B worlds: pos (B, N, 2), head (B, N), noise_deg (B,) the full
    width of each world's noise in degrees, draws (B, N) uniform in [0, 1)."""
    for b in prange(pos.shape[0]):
        _vicsek_world(
            pos[b], head[b], box, radius, speed, noise_deg[b], draws[b], out_pos[b], out_head[b]
        )


@njit(cache=True)
def _couzin_world(
    pos, head, r_r, r_o, r_a, cos_half_fov, k, max_turn, step, noise_deg, out_pos, out_head
):
    """One world of Couzin's step (see :func:`boidlab.policies.couzin.couzin_step_reference`)."""
    n = pos.shape[0]
    ux, uy = _unit_vectors(head)
    near_d = np.empty(max(k, 1))
    near_j = np.empty(max(k, 1), np.int64)
    for i in range(n):
        nr = 0
        no = 0
        na = 0
        rx = ry = ox = oy = ax = ay = 0.0
        found = 0
        for j in range(n):
            if j == i:
                continue
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d == 0.0 or (ux[i] * dx + uy[i] * dy) < cos_half_fov * d:
                continue  # on top of it, or in its blind angle
            if d < r_r:
                nr += 1
                rx -= dx / d
                ry -= dy / d
            elif k == 0:
                if d < r_o:
                    no += 1
                    ox += ux[j]
                    oy += uy[j]
                elif d < r_a:
                    na += 1
                    ax += dx / d
                    ay += dy / d
            else:  # keep the k nearest, ties to the lower index
                found = _keep_nearest(d, j, near_d, near_j, found, k)
        if k > 0:
            for m in range(found):
                j = near_j[m]
                if near_d[m] < r_o:
                    no += 1
                    ox += ux[j]
                    oy += uy[j]
                else:
                    d = near_d[m]
                    na += 1
                    ax += (pos[j, 0] - pos[i, 0]) / d
                    ay += (pos[j, 1] - pos[i, 1]) / d
        if nr > 0:
            wx, wy = rx, ry
        else:
            if no > 0:  # the orientation zone's sum includes the bird itself
                ox += ux[i]
                oy += uy[i]
            if no > 0 and na > 0:
                lo = math.sqrt(ox * ox + oy * oy)
                la = math.sqrt(ax * ax + ay * ay)
                wx = 0.5 * (ox / lo + ax / la) if lo > 0.0 and la > 0.0 else 0.0
                wy = 0.5 * (oy / lo + ay / la) if lo > 0.0 and la > 0.0 else 0.0
            elif no > 0:
                wx, wy = ox, oy
            elif na > 0:
                wx, wy = ax, ay
            else:
                wx, wy = 0.0, 0.0
        if wx * wx + wy * wy > 0.0:
            want = _heading_of(wx, wy)
        else:
            want = head[i]
        want = want + noise_deg[i]
        turn = (want - head[i] + 180.0) % 360.0 - 180.0
        turn = min(max(turn, -max_turn), max_turn)
        h = (head[i] + turn) % 360.0
        h = h if h < 360.0 else 0.0
        out_head[i] = h
        rad = math.radians(h)
        out_pos[i, 0] = pos[i, 0] + step * math.sin(rad)
        out_pos[i, 1] = pos[i, 1] - step * math.cos(rad)


@njit(cache=True, parallel=True)
def couzin_batch(
    pos, head, r_r, r_o, r_a, cos_half_fov, k, max_turn, step, noise_deg, out_pos, out_head
):
    """Couzin's step for B worlds: pos (B, N, 2), head (B, N), noise_deg (B, N) each
    bird's heading error this step in degrees."""
    for b in prange(pos.shape[0]):
        _couzin_world(
            pos[b],
            head[b],
            r_r,
            r_o,
            r_a,
            cos_half_fov,
            k,
            max_turn,
            step,
            noise_deg[b],
            out_pos[b],
            out_head[b],
        )
