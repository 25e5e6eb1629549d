"""The live view's region map: which map fits the twin, the operating point's trail, and
when to draw it again (no rclpy here, so it is tested without ROS).

The map is the one the advisor uses: for a torque-driven twin the Fig. 8 boundaries of its
pipe count (:class:`~drillstring_twin.analysis.advice.BoundaryLibrary`, interpolated
between files where needed), for a speed-driven one the closed-loop map of its rig, pipe
count and controller (:class:`~drillstring_twin.analysis.speed_advice.SpeedBoundaryLibrary`).
Both are picked from the twin's ``model parameters`` status, so the map is drawn for the
model the twin runs; until that status has been seen, or when no file fits, the map says why
in :attr:`LiveMap.status` and nothing is drawn. The picture itself is
:class:`~drillstring_twin.region_map.RegionMap` (background once per map, overlays cheap).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

from drillstring_twin.analysis.advice import AdviceError, BoundaryLibrary
from drillstring_twin.analysis.speed_advice import SpeedBoundaryLibrary
from drillstring_twin.analysis.twin_inputs import published_drive_mode, published_model, speed_twin
from drillstring_twin.model import ModelParameters, ParameterError
from drillstring_twin.region_map import RegionMap

Point = tuple[float, float]
"""A command-plane point ``(wob_n, drive value)``: surface torque (N m) or setpoint (rad/s)."""

TRAIL_POINTS = 2000
"""At most this many trail points are kept (the oldest go first)."""


@dataclass(frozen=True)
class MapSettings:
    """Where the maps come from, the picture's size, and how much trail it shows."""

    boundaries_path: Path
    width: int = 800
    height: int = 600
    trail_s: float = 600.0  # simulated seconds of trail
    min_interval_s: float = 0.5  # wall seconds between two drawings, at least


class LiveMap:
    """The map for the twin's current model, drive and pipe count, with its trail."""

    def __init__(self, settings: MapSettings) -> None:
        self.settings = settings
        self.status = "waiting for the twin's model parameters (/diagnostics)"
        self.drive_mode = "torque"
        self.n_pipes: int | None = None
        self._published: Mapping[str, str] | None = None
        self._torque_libraries: dict[ModelParameters, BoundaryLibrary] = {}
        self._speed_library: SpeedBoundaryLibrary | None = None
        self._picture: RegionMap | None = None
        self._drawn_for: Hashable = None
        self._trail: deque[tuple[float, Point]] = deque(maxlen=TRAIL_POINTS)
        self._recommended: Point | None = None
        self._changed = True
        self._last_drawn_wall = -math.inf
        self.drawings = 0

    # -- inputs --------------------------------------------------------------------------
    def observe_twin(self, published: Mapping[str, str]) -> None:
        """The twin's ``model parameters`` status (every value as text)."""
        if published != self._published:
            self._published = dict(published)
            self.drive_mode = published_drive_mode(published)
            self._changed = True

    def set_pipe_count(self, n_pipes: int) -> None:
        """The twin's pipe count (from its joint names)."""
        if n_pipes != self.n_pipes:
            self.n_pipes = n_pipes
            self._changed = True

    def move(self, time_s: float, point: Point) -> None:
        """The operating point at simulated time ``time_s``; older trail beyond ``trail_s``
        is dropped."""
        if self._trail and self._trail[-1][1] == point:
            return
        self._trail.append((time_s, point))
        while self._trail and self._trail[0][0] < time_s - self.settings.trail_s:
            self._trail.popleft()
        self._changed = True

    def recommend(self, point: Point | None) -> None:
        """The advisor's recommended point (None: no recommendation)."""
        if point != self._recommended:
            self._recommended = point
            self._changed = True

    @property
    def trail(self) -> list[Point]:
        """The trail's points, oldest first (the last is the current operating point)."""
        return [point for _, point in self._trail]

    # -- drawing -------------------------------------------------------------------------
    def due(self, wall_s: float) -> bool:
        """Whether something changed and the last drawing is old enough."""
        return self._changed and wall_s - self._last_drawn_wall >= self.settings.min_interval_s

    def draw(self, wall_s: float) -> bytes | None:
        """The map as PNG, or None when there is none (the reason in :attr:`status`)."""
        self._changed = False
        self._last_drawn_wall = wall_s
        picture = self._current_picture()
        if picture is None:
            return None
        trail = self.trail
        current = trail[-1] if trail else None
        self.drawings += 1
        return picture.png(trail, current, self._recommended)

    def _current_picture(self) -> RegionMap | None:
        """The picture for the twin as it is now, rebuilt when its model, drive or pipe
        count changed."""
        published, n_pipes = self._published, self.n_pipes
        if published is None:
            return None
        if n_pipes is None:
            self.status = "waiting for the twin's pipe count (joint_states)"
            return None
        key = (tuple(sorted(published.items())), n_pipes)
        if key == self._drawn_for:
            return self._picture
        self._drawn_for, self._picture = key, None
        size = (self.settings.width, self.settings.height)
        try:
            if self.drive_mode == "speed":
                twin = speed_twin(published)
                if self._speed_library is None:
                    self._speed_library = SpeedBoundaryLibrary(self.settings.boundaries_path)
                selection = self._speed_library.select(twin)
                self._picture = RegionMap.for_speed(selection.boundaries, size=size)
            elif self.drive_mode == "torque":
                params, scale = published_model(published)
                chosen = self._torque_library(replace(params, n_pipes=1)).select(n_pipes)
                note = "interpolated between pipe counts" if chosen.interpolated else ""
                self._picture = RegionMap.for_torque(
                    chosen.boundaries, scale, size=size, note=note
                )
            else:
                self.status = f"no map for drive mode {self.drive_mode!r}"
                return None
        except (AdviceError, ParameterError) as error:
            self.status = f"no map: {error}"
            return None
        self.status = f"{self.drive_mode}-driven twin, n = {n_pipes}: {self._picture.title}"
        return self._picture

    def _torque_library(self, params: ModelParameters) -> BoundaryLibrary:
        """The boundary files read for one set of model parameters (cached; the pipe count
        is not theirs to check)."""
        if params not in self._torque_libraries:
            self._torque_libraries[params] = BoundaryLibrary(self.settings.boundaries_path,
                                                             params)
        return self._torque_libraries[params]
