"""What the advisor learns about the twin besides commands and regime (no ROS).

- :func:`check_twin_model`: whether the twin runs the model the advice is for. The twin
  publishes its model and SI-scale parameters as text (``repr`` of each value); they are
  compared, field by field, with the advisor's own and with those of its boundary files.
  The pipe count is not compared: it follows the joint names.
- :class:`PipeCountTracker`: the pipe count from the joint names of successive samples,
  which does not flip-flop when two twins publish on one topic (names alternating
  between pipe counts), and the number of publishers.
- :func:`published_drive_mode`, :func:`published_model` and :func:`speed_twin`: the twin's
  drive, model and SI scale, and a speed-driven twin's rig and top drive, from the same
  status, which pick its boundaries or its closed-loop map.
"""

from __future__ import annotations

import ast
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from ..model import ModelParameters, ParameterError, SIScale
from ..model.pipes import pipe_count
from ..model.top_drive import GAIN_NAMES, ControllerGains, TopDrive, check_controller

UNCHECKED_FIELDS = ("n_pipes",)
"""Model fields the comparison leaves out: the pipe count follows the joint names."""

DRIVE_MODE_FIELD = "drive_mode"
"""Published beside the parameters: the twin's drive. The advice (the paper's maps) is for
a torque-driven twin; a speed-driven one is a difference (closed-loop advice: issue 12)."""

Values = Mapping[str, int | float]

RIG_FIELD = "rig"
TOP_DRIVE_PREFIX = "top_drive_"
"""A speed-driven twin also publishes ``rig`` (its name, '' for none) and the top drive in
force: ``top_drive_controller``, ``top_drive_<gain>`` (``GAIN_NAMES``),
``top_drive_max_torque_nm`` and ``top_drive_speed_ramp_rad_s2``."""
TOP_DRIVE_LIMITS = ("max_torque_nm", "speed_ramp_rad_s2")


def model_values(params: ModelParameters, scale: SIScale | None = None) -> dict[str, int | float]:
    """Every compared model (and SI-scale) parameter by name."""
    groups: tuple[ModelParameters | SIScale, ...] = (params,) if scale is None else (params, scale)
    return {
        f.name: getattr(group, f.name)
        for group in groups
        for f in fields(group)
        if f.name not in UNCHECKED_FIELDS
    }


@dataclass(frozen=True)
class ModelCheck:
    """The outcome of comparing the twin's parameters with the advisor's references."""

    known: bool  # whether the twin's parameters have been received
    differences: tuple[str, ...] = ()  # one text per differing field
    source: str = ""  # where the twin's parameters came from

    @property
    def matches(self) -> bool:
        """The twin's parameters are known and equal to every reference."""
        return self.known and not self.differences

    def summary(self) -> str:
        """One line for the advisory: match, unknown, or the differences."""
        if not self.known:
            return "unknown"
        return "; ".join(self.differences) if self.differences else "match"


UNKNOWN_TWIN_MODEL = ModelCheck(known=False)


def _number(text: str) -> int | float | None:
    """The value of a ``repr`` of an int or float (None if it is not one)."""
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return value


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def check_twin_model(
    published: Mapping[str, str], source: str, references: Mapping[str, Values]
) -> ModelCheck:
    """Compare the twin's ``published`` parameters (name -> ``repr``) with each reference.

    ``references`` maps a label (``"advisor"``, ``"boundary files"``) to the values it
    assumes (:func:`model_values`); a field a reference lacks is not compared with it.
    Every field of the first reference must be published; a published field that no
    reference knows (besides :data:`UNCHECKED_FIELDS`) is a difference too, and so is a
    published :data:`DRIVE_MODE_FIELD` other than ``'torque'``.
    """
    differences: list[str] = []
    expected = next(iter(references.values()), {})
    for name in expected:
        if name not in published:
            differences.append(f"{name}: not published by the twin")
    known = {name for values in references.values() for name in values}
    for name, text in published.items():
        if name in UNCHECKED_FIELDS:
            continue
        if name == DRIVE_MODE_FIELD:
            if text != repr("torque"):
                differences.append(
                    f"drive_mode: the twin is driven by {text} (a top drive's speed loop), "
                    "the advice is for the torque-driven model"
                )
            continue
        if name not in known:
            differences.append(f"{name}: twin {text}, unknown to the advisor")
            continue
        value = _number(text)
        if value is None:
            differences.append(f"{name}: twin value {text!r} is not a number")
            continue
        unequal = [
            f"{label} {values[name]!r}" for label, values in references.items()
            if name in values and not _same(float(values[name]), float(value))
        ]
        if unequal:
            differences.append(f"{name}: twin {value!r}, {', '.join(unequal)}")
    return ModelCheck(True, tuple(differences), source)


class PipeCountTracker:
    """The twin's pipe count from the joint names of successive samples.

    A new count is taken at once (a pipe added or removed). When a sample returns to the
    count before the latest change within ``window`` samples of it, the names alternate:
    two twins publish on one topic. The count is then held (no flip-flop) and
    :attr:`conflict` names the counts seen, until ``window`` samples in a row agree; the
    count is then theirs. Names that are no drill string's raise
    :class:`~drillstring_twin.model.pipes.DiskNamesError` and change nothing.
    """

    def __init__(self, window: int = 20) -> None:
        if window < 2:
            raise ValueError(f"window must be at least 2 samples, got {window}")
        self.window = window
        self.pipe_count: int | None = None
        self.samples = 0  # valid samples observed
        self.rejected = 0  # samples whose names are no drill string's
        self.conflicts = 0  # times the names started to alternate
        self.publishers = 0  # publishers of the topic, as last reported
        self._conflict: set[int] = set()
        self._recent: deque[int] = deque(maxlen=window)
        self._previous: int | None = None  # the count before the latest change
        self._since_change = 0

    @property
    def conflict(self) -> tuple[int, ...]:
        """The pipe counts seen while the names alternate (empty when they do not)."""
        return tuple(sorted(self._conflict))

    def observe(self, names: Sequence[str]) -> bool:
        """Take one sample of joint names; whether the count or the conflict changed."""
        try:
            n_pipes = pipe_count(names)
        except ValueError:
            self.rejected += 1
            raise
        self.samples += 1
        self._recent.append(n_pipes)
        self._since_change += 1
        if self._conflict:
            if len(self._recent) == self.window and len(set(self._recent)) == 1:
                self._conflict.clear()
                self._set(n_pipes)
                return True
            grew = n_pipes not in self._conflict
            self._conflict.add(n_pipes)
            return grew
        if n_pipes == self.pipe_count:
            return False
        if n_pipes == self._previous and self._since_change <= self.window:
            held = self.pipe_count
            assert held is not None  # a change happened, so there is a count
            self._conflict = {n_pipes, held}
            self.conflicts += 1
            return True
        self._set(n_pipes)
        return True

    def _set(self, n_pipes: int) -> None:
        self._previous, self.pipe_count = self.pipe_count, n_pipes
        self._since_change = 0

    def set_publishers(self, count: int) -> bool:
        """Record the topic's publisher count; whether it crossed one (a second appeared
        or went)."""
        crossed = (count > 1) != (self.publishers > 1)
        self.publishers = count
        return crossed

    def errors(self) -> list[str]:
        """Why the pipe count cannot be trusted (the names alternate), or nothing."""
        if not self._conflict:
            return []
        counts = " and ".join(str(n) for n in self.conflict)
        return [
            f"joint_states names alternate between {counts} pipes ({self.publishers} "
            f"publishers: two twins on one topic?); pipe count held at {self.pipe_count}, "
            "no advice until one pipe count is published"
        ]

    def warnings(self) -> list[str]:
        """Why the pipe count may come from another twin (several publishers)."""
        if self.publishers <= 1 or self._conflict:
            return []
        return [
            f"{self.publishers} publishers on joint_states (two twins with one name?): "
            "the pipe count may come from either"
        ]


def _literal(published: Mapping[str, str], name: str) -> object:
    if name not in published:
        raise ParameterError(f"{name}: not published by the twin")
    try:
        return ast.literal_eval(published[name])
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        raise ParameterError(f"{name}: twin value {published[name]!r} is not a literal") from None


def published_drive_mode(published: Mapping[str, str]) -> str:
    """The twin's drive mode (``torque`` when it publishes none: the paper's model)."""
    if DRIVE_MODE_FIELD not in published:
        return "torque"
    mode = _literal(published, DRIVE_MODE_FIELD)
    return mode if isinstance(mode, str) else repr(mode)


@dataclass(frozen=True)
class SpeedTwin:
    """What a speed-driven twin runs: its closed-loop map's key, and its SI scale."""

    rig_name: str
    params: ModelParameters
    scale: SIScale
    top_drive: TopDrive


def _published_number(published: Mapping[str, str], name: str) -> Any:
    value = _literal(published, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: twin value {published[name]!r} is not a number")
    return value


def published_model(published: Mapping[str, str]) -> tuple[ModelParameters, SIScale]:
    """The twin's model parameters and SI scale from its published status; ParameterError
    naming the field that is missing or unusable."""
    try:
        params = ModelParameters(
            **{f.name: _published_number(published, f.name) for f in fields(ModelParameters)}
        )
        scale = SIScale(**{f.name: _published_number(published, f.name) for f in fields(SIScale)})
    except TypeError as error:
        raise ParameterError(f"the twin's model parameters: {error}") from None
    return params, scale


def speed_twin(published: Mapping[str, str]) -> SpeedTwin:
    """A speed-driven twin's rig, model, scale and top drive from its published status;
    ParameterError naming the field that is missing or unusable."""
    rig = _literal(published, RIG_FIELD)
    if not isinstance(rig, str):
        raise ParameterError(f"{RIG_FIELD}: twin value {published[RIG_FIELD]!r} is not a name")
    params, scale = published_model(published)
    try:
        controller = check_controller(_literal(published, TOP_DRIVE_PREFIX + "controller"))
        gains = ControllerGains(
            **{n: _published_number(published, TOP_DRIVE_PREFIX + n) for n in GAIN_NAMES}
        )
        limits = [_published_number(published, TOP_DRIVE_PREFIX + n) for n in TOP_DRIVE_LIMITS]
        top_drive = TopDrive(controller, gains, *limits)
    except ParameterError as error:
        raise ParameterError(f"the twin's top drive: {error}") from None
    return SpeedTwin(rig, params, scale, top_drive)
