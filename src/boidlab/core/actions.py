"""The paper's 91 actions: 13 heading changes times 7 speed changes.

Action ``a`` turns by ``ACTION_TURNS[a]`` degrees and changes the speed by
``ACTION_SPEED_CHANGES[a]`` units per step; the index runs over speed changes
fastest (``a = 7 * turn_index + speed_index``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

TURNS: NDArray[np.float64] = np.array(
    [-45.0, -35.0, -20.0, -10.0, -5.0, -2.0, 0.0, 2.0, 5.0, 10.0, 20.0, 35.0, 45.0]
)
"""Heading changes in degrees (Section 4.2.2)."""

SPEED_CHANGES: NDArray[np.float64] = np.array([-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3])
"""Speed changes in world units per step (Section 4.2.2)."""

N_ACTIONS: int = TURNS.size * SPEED_CHANGES.size
ACTION_TURNS: NDArray[np.float64] = np.repeat(TURNS, SPEED_CHANGES.size)
ACTION_SPEED_CHANGES: NDArray[np.float64] = np.tile(SPEED_CHANGES, TURNS.size)
MAX_TURN: float = float(np.abs(TURNS).max())
MAX_SPEED_CHANGE: float = float(np.abs(SPEED_CHANGES).max())

for _table in (TURNS, SPEED_CHANGES, ACTION_TURNS, ACTION_SPEED_CHANGES):
    _table.flags.writeable = False


def action_index(turn: float, speed_change: float) -> int:
    """The index of the action with this exact turn (degrees) and speed change."""
    matches = np.flatnonzero(
        np.isclose(ACTION_TURNS, turn) & np.isclose(ACTION_SPEED_CHANGES, speed_change)
    )
    if matches.size != 1:
        raise ValueError(f"no action turns {turn} degrees and changes speed by {speed_change}")
    return int(matches[0])


def decode(actions: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Turns (degrees) and speed changes for action indices of any shape."""
    idx = np.asarray(actions, dtype=np.intp)
    return ACTION_TURNS[idx], ACTION_SPEED_CHANGES[idx]


def nearest_actions(turns: ArrayLike, speed_changes: ArrayLike) -> NDArray[np.intp]:
    """The action (same shape) nearest each turn (degrees) and speed change: each
    rounded to the nearest of the 13 turns and the 7 speed changes, the lower where two
    are equally near. A continuous controller flown through the paper's 91 actions."""
    t = np.asarray(turns, dtype=np.float64)
    s = np.asarray(speed_changes, dtype=np.float64)
    turn = np.abs(t[..., None] - TURNS).argmin(axis=-1)
    speed = np.abs(s[..., None] - SPEED_CHANGES).argmin(axis=-1)
    return (turn * SPEED_CHANGES.size + speed).astype(np.intp)
