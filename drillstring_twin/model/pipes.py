"""Changing the number of pipes of a running string, as when a pipe is added at the surface.

Pipes are added and removed at the top, right below the rotary table:

- **Adding** ``k`` pipes: each new pipe turns at the table's speed and its link to the disk
  above has zero twist; every existing link keeps its twist (the former table-pipe link is
  now the link below the new pipes). So every existing disk keeps its absolute angle and
  speed, and each new pipe sits at the table's angle.
- **Removing** ``k`` pipes (the top ones): their links are merged into one, the table-pipe
  link of the shorter string, whose twist is the sum of the merged twists. So the remaining
  disks keep their absolute angles and speeds; the removed pipes' kinetic energy and the
  elastic energy difference are lost. Removing is the exact inverse of adding.

The bit angle, the mode and the work integrals carry over unchanged; so does the time, and
so do a speed loop's states and setpoint (both strings must have the same drive).

:func:`pipe_count` is the inverse of :func:`~.chain.disk_names`: the pipe count of a
string from its disk (joint) names.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .chain import disk_names
from .hybrid import DrillString, HybridState
from .parameters import ParameterError


class DiskNamesError(ParameterError):
    """Names that are not :func:`~.chain.disk_names` of any pipe count."""


def pipe_count(names: Sequence[str]) -> int:
    """The pipe count ``n`` with ``disk_names(n) == names``; DiskNamesError if there is none.

    The names beside the pipes are the rotary table, the collar and the bit, so
    ``n = len(names) - 3``; the names themselves are checked too (order included).
    """
    n_pipes = len(names) - 3
    if n_pipes < 1:
        raise DiskNamesError(
            f"{len(names)} joint names {list(names)!r}: a drill string has at least 4 "
            "(rotary_table, pipe_1, collar, bit)"
        )
    expected = disk_names(n_pipes)
    if list(names) != expected:
        wrong = next(k for k, (a, b) in enumerate(zip(names, expected, strict=True)) if a != b)
        raise DiskNamesError(
            f"joint names are not a drill string's: name {wrong} is {names[wrong]!r}, "
            f"expected {expected[wrong]!r} (rotary_table, pipe_1 ... pipe_{n_pipes}, "
            "collar, bit)"
        )
    return n_pipes


def change_pipe_count(old: DrillString, state: HybridState, new: DrillString) -> HybridState:
    """``state`` of ``old`` carried over to ``new`` (another pipe count, see the module doc)."""
    if state.y.shape != (old.state_size,):
        raise ValueError(f"state has shape {state.y.shape}, expected ({old.state_size},)")
    if old.drive_mode != new.drive_mode:
        raise ValueError(f"a {old.drive_mode}-driven state cannot become {new.drive_mode}-driven")
    added = new.params.n_pipes - old.params.n_pipes
    twists = old.twists(state.y)
    speeds = old.speeds(state.y)
    if added >= 0:
        new_twists = np.concatenate([np.zeros(added), twists])
        new_speeds = np.concatenate([np.full(added + 1, speeds[0]), speeds[1:]])
    else:
        removed = -added
        merged = float(np.sum(twists[: removed + 1]))
        new_twists = np.concatenate([[merged], twists[removed + 1 :]])
        new_speeds = np.concatenate([speeds[:1], speeds[removed + 1 :]])
    loop = old.layout.loop_slice
    y = new.make_state(
        new_twists,
        new_speeds,
        float(old.bit_angle(state.y)),
        loop_states=state.y[loop] if old.layout.has_speed_loop else None,
        setpoint=float(state.y[old.layout.setpoint]) if old.layout.has_speed_loop else 0.0,
    )
    new.set_work_integrals(y, old.work_integrals(state.y))
    return HybridState(y, state.mode, state.time)

