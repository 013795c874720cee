"""The mazes that ship with boidlab: ``train`` and ``test`` (50 x 30 cells of 20 units)."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from boidlab.core.maze import Maze, load_maze, parse_maze

BUILTIN = ("train", "test")


def builtin_maze(name: str) -> Maze:
    """One of the shipped mazes by name."""
    text = files(__package__).joinpath(f"{name}.txt").read_text(encoding="utf-8")
    return parse_maze(text, f"{name}.txt")


def resolve_maze(spec: str) -> Maze:
    """A shipped maze (``train``, ``test``) or a maze file's path."""
    if spec in BUILTIN and not Path(spec).exists():
        return builtin_maze(spec)
    return load_maze(spec)
