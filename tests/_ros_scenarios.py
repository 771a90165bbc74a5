"""The scenario header the ROS 2 test modules' small labs share: name, seed, time limit, a walled
room (and walls inside it)."""

from __future__ import annotations

from collections.abc import Sequence


def room(comment: str, name: str, width: float, depth: float, seed: int = 3,
         inner_walls: Sequence[tuple[tuple[float, float], tuple[float, float]]] = ()) -> str:
    """The YAML header of a ``width`` x ``depth`` m room with its four walls and ``inner_walls``
    (segments ``((x0, y0), (x1, y1))``); the rest of the scenario follows it."""
    walls = [((0.0, 0.0), (width, 0.0)), ((width, 0.0), (width, depth)),
             ((width, depth), (0.0, depth)), ((0.0, depth), (0.0, 0.0)), *inner_walls]
    lines = "".join(f"    - [[{a[0]}, {a[1]}], [{b[0]}, {b[1]}]]\n" for a, b in walls)
    return f"""\
# {comment}
name: {name}
seed: {seed}
limits:
  time_s: 120
room:
  thickness: 0.2
  height: 2.2
  walls:
{lines}"""
