"""The closed-loop boundary file: :class:`~.speed_boundary_model.SpeedBoundaries` as JSON.

Format ``drillstring_twin.stability_boundaries``, version 2 (version 1 is the torque-driven
file of :mod:`.boundary_file`; each reader refuses the other's files naming ``drive_mode``).
One file per rig, pipe count and controller. Model quantities are nondimensional (eq. (3));
``*_rad_s``, ``*_rpm`` and ``wob_n`` arrays are SI copies made with ``si_scale``. Keys::

    format, version           "drillstring_twin.stability_boundaries", 2
    drive_mode                "speed"
    rig                       {"name": the rig's name}
    n_pipes                   pipe count n
    model_parameters(_sha256) as in version 1
    si_scale                  as in version 1
    top_drive                 {"controller", "gains": {kp_nms_per_rad, ki_nm_per_rad,
                               impedance_gain, high_pass_s, low_pass_s}, "max_torque_nm",
                               "speed_ramp_rad_s2"}
    friction_slopes           {"stability": [q_1, q_2, ...]}: where the held rotation loses
                              and regains stability (H, H2, ... are their curves)
    setpoint_range            [Omega_min, Omega_max]; setpoint_range_rad_s its SI copy
    eps_range                 [eps_min, eps_max]; wob_range_n its SI copy
    curves                    {"H" | "H2" ... | "ML" | "SAT" | "F2" | "GR-SL" | "TOP": curve}
    complete                  true when every stick-slip sample is "ok", "absent" or
                              "partial" (stable down to the bottom of the map)
    region_rules              how the attractors follow from the curves (text)
    provenance                as in version 1
    content_sha256            SHA-256 of the canonical JSON of everything else

A curve is ``{"method", "setpoint": [...], "setpoint_rad_s": [...], "setpoint_rpm": [...],
"eps": [...], "wob_n": [...]}`` with ``setpoint`` strictly increasing and ``eps`` null where
the curve does not exist. F2, GR-SL and TOP share their setpoints and add ``"status"`` and
``"messages"`` (the statuses of version 1).

:func:`read_speed_boundaries` checks everything version 1's reader checks (hashes, types,
closed forms and ``q_H`` recomputed from the recorded parameters and top drive) and, when
given, that the rig, the pipe count, the model parameters and the top drive (controller,
each gain, limits) equal the caller's; a difference raises
:class:`~.boundary_file.BoundaryParameterMismatchError` naming the field (for example
``top_drive.controller`` or ``top_drive.gains.kp_nms_per_rad``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..model import ModelParameters, ParameterError, SIScale
from ..model.parameters import RPM_PER_RAD_S
from ..model.top_drive import ControllerGains, TopDrive, check_controller
from . import boundary_records as records
from .boundary_file import (
    FORMAT_NAME,
    INTERNAL_ERRORS,
    BoundaryFileCorruptError,
    BoundaryFileError,
    BoundaryParameterMismatchError,
    parameter_record,
    parameters_sha256,
    parse_document,
    read_parameters,
    sha256_of,
    si_record,
    write_document,
)
from .boundary_model import SAMPLE_ABSENT, SAMPLE_OK, SAMPLE_STATUSES
from .json_fields import FieldError, FieldReader
from .provenance import provenance_record
from .speed_boundary_model import (
    SPEED_CLOSED_FORM_CURVES,
    SPEED_CURVE_NAMES,
    SPEED_REGION_RULES,
    SPEED_STABILITY_CURVES,
    SPEED_STICK_SLIP_CURVES,
    SpeedBoundaries,
    SpeedWindowSamples,
)

SPEED_FORMAT_VERSION = 2


@dataclass(frozen=True)
class SpeedBoundaryKey:
    """What a closed-loop boundary file must have been made for: the rig, its string and
    pipe count (``params``) and the top drive (controller, gains, limits)."""

    rig_name: str
    params: ModelParameters
    top_drive: TopDrive


# -- writing ------------------------------------------------------------------------------
def _optional(values: np.ndarray[Any, Any]) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def _curve_record(
    method: str, setpoints: np.ndarray[Any, Any], eps: np.ndarray[Any, Any], scale: SIScale
) -> dict[str, Any]:
    rad_s = setpoints * scale.speed_unit
    return {
        "method": method,
        "setpoint": [float(w) for w in setpoints],
        "setpoint_rad_s": [float(w) for w in rad_s],
        "setpoint_rpm": [float(w) for w in rad_s * RPM_PER_RAD_S],
        "eps": _optional(eps),
        "wob_n": _optional(eps * scale.wob_unit),
    }


CLOSED_FORM_METHODS = {
    **{
        name: f"closed form q_{k} exp(a Omega) / (a (mu_sb - mu_cb)), q_{k} the "
        f"friction_slopes.stability[{k - 1}] of the closed loop"
        for k, name in enumerate(SPEED_STABILITY_CURVES, start=1)
    },
    "ML": "closed form (max_torque - (zeta_rt + zeta_rb) Omega) / (mu_cb + (mu_sb - mu_cb) "
    "exp(-a Omega))",
    "SAT": "closed form max_torque / mu_sb",
}


def closed_form_setpoints(boundaries: SpeedBoundaries) -> np.ndarray[Any, Any]:
    """The setpoints at which a file samples the closed-form curves."""
    if boundaries.stick_slip is not None:
        return boundaries.stick_slip.setpoint
    return np.linspace(*boundaries.setpoint_range, 41)


def to_speed_document(boundaries: SpeedBoundaries) -> dict[str, Any]:
    """The JSON document of ``boundaries`` (with its content hash)."""
    scale = boundaries.si_scale
    grid = closed_form_setpoints(boundaries)
    curves = {
        name: _curve_record(
            CLOSED_FORM_METHODS[name], grid, boundaries.closed_form(name, grid), scale
        )
        for name in boundaries.closed_form_names
    }
    samples = boundaries.stick_slip
    if samples is not None:
        for name in SPEED_STICK_SLIP_CURVES:
            record = _curve_record(samples.method, samples.setpoint, samples.values(name), scale)
            record["status"] = list(samples.status)
            record["messages"] = list(samples.messages)
            curves[name] = record
    top = boundaries.top_drive
    provenance = boundaries.provenance
    lo, hi = boundaries.setpoint_range
    document: dict[str, Any] = {
        "format": FORMAT_NAME,
        "version": SPEED_FORMAT_VERSION,
        "drive_mode": "speed",
        "rig": {"name": boundaries.rig_name},
        "n_pipes": boundaries.n_pipes,
        "model_parameters": parameter_record(boundaries.params),
        "model_parameters_sha256": parameters_sha256(boundaries.params),
        "si_scale": si_record(scale),
        "top_drive": {
            "controller": top.controller,
            "gains": asdict(top.gains),
            "max_torque_nm": top.max_torque_nm,
            "speed_ramp_rad_s2": top.speed_ramp_rad_s2,
        },
        "friction_slopes": {"stability": list(boundaries.stability_slopes)},
        "setpoint_range": [float(lo), float(hi)],
        "setpoint_range_rad_s": [scale.speed_to_si(lo), scale.speed_to_si(hi)],
        "eps_range": [float(e) for e in boundaries.eps_range],
        "wob_range_n": [scale.wob_to_si(e) for e in boundaries.eps_range],
        "curves": curves,
        "complete": boundaries.complete,
        "region_rules": SPEED_REGION_RULES,
        "provenance": provenance_record(provenance),
    }
    document["content_sha256"] = sha256_of(document)
    return document


def write_speed_boundaries(boundaries: SpeedBoundaries, path: str | Path) -> Path:
    """Write ``boundaries`` to ``path`` atomically."""
    return write_document(to_speed_document(boundaries), path)


# -- reading ------------------------------------------------------------------------------
def read_speed_boundaries(
    path: str | Path, expected: SpeedBoundaryKey | None = None
) -> SpeedBoundaries:
    """Read and validate a closed-loop boundary file (module docstring). Raises a
    :class:`~.boundary_file.BoundaryFileError` subclass on any problem, and nothing else."""
    source = Path(path)
    document = parse_document(source, SPEED_FORMAT_VERSION)
    reader = FieldReader()
    try:
        return _from_document(document, reader, source, expected)
    except FieldError as error:
        raise BoundaryFileCorruptError(source, str(error), error.field) from error
    except INTERNAL_ERRORS as error:
        if isinstance(error, BoundaryFileError):
            raise
        problem = f"{reader.field}: unusable value ({type(error).__name__}: {error})"
        raise BoundaryFileCorruptError(source, problem, reader.field) from error


def _top_drive(reader: FieldReader, document: dict[str, Any]) -> TopDrive:
    where = "top_drive"
    record = reader.object(reader.get(document, where), where)
    controller = reader.text(reader.get(record, "controller", where), f"{where}.controller")
    gains_record = reader.object(reader.get(record, "gains", where), f"{where}.gains")
    names = [f.name for f in fields(ControllerGains)]
    if set(gains_record) != set(names):
        raise FieldError(f"{where}.gains", f"must have exactly the keys {sorted(names)}")
    values = {
        name: reader.number(gains_record[name], f"{where}.gains.{name}") for name in names
    }
    limits = [
        reader.number(reader.get(record, key, where), f"{where}.{key}")
        for key in ("max_torque_nm", "speed_ramp_rad_s2")
    ]
    reader.field = where
    try:
        return TopDrive(check_controller(controller), ControllerGains(**values), *limits)
    except ParameterError as error:
        raise FieldError(where, f"invalid top drive ({error})") from error


def _mismatch(source: Path, field: str, recorded: Any, wanted: Any) -> None:
    if recorded != wanted:
        raise BoundaryParameterMismatchError(
            source, f"made for {field} {recorded!r}, the twin has {wanted!r}", field
        )


def _check_expected(
    source: Path, key: SpeedBoundaryKey, expected: SpeedBoundaryKey | None
) -> None:
    if expected is None:
        return
    _mismatch(source, "rig.name", key.rig_name, expected.rig_name)
    _mismatch(source, "n_pipes", key.params.n_pipes, expected.params.n_pipes)
    for f in fields(ModelParameters):
        _mismatch(
            source, f"model_parameters.{f.name}", getattr(key.params, f.name),
            getattr(expected.params, f.name),
        )
    recorded, wanted = key.top_drive, expected.top_drive
    _mismatch(source, "top_drive.controller", recorded.controller, wanted.controller)
    for f in fields(ControllerGains):
        _mismatch(
            source, f"top_drive.gains.{f.name}", getattr(recorded.gains, f.name),
            getattr(wanted.gains, f.name),
        )
    for name in ("max_torque_nm", "speed_ramp_rad_s2"):
        _mismatch(source, f"top_drive.{name}", getattr(recorded, name), getattr(wanted, name))


def _range(reader: FieldReader, document: dict[str, Any], field: str) -> tuple[float, float]:
    values = reader.numbers(reader.get(document, field), field, False)
    if values.size != 2 or not 0.0 <= values[0] < values[1]:
        raise FieldError(field, f"{values.tolist()} is not [a, b] with 0 <= a < b")
    return float(values[0]), float(values[1])


def _curve(
    reader: FieldReader, curves: dict[str, Any], name: str, scale: SIScale,
    setpoint_range: tuple[float, float],
) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], dict[str, Any]]:
    where = f"curves.{name}"
    record = reader.object(reader.get(curves, name, "curves"), where)
    setpoints, rad_s, rpm, eps, wob = (
        reader.numbers(reader.get(record, key, where), f"{where}.{key}", allow_null)
        for key, allow_null in (
            ("setpoint", False), ("setpoint_rad_s", False), ("setpoint_rpm", False),
            ("eps", True), ("wob_n", True),
        )
    )
    if not setpoints.size >= 2 or not (
        setpoints.size == rad_s.size == rpm.size == eps.size == wob.size
    ):
        raise FieldError(where, "arrays of unequal or too short length")
    if np.any(np.diff(setpoints) <= 0.0):
        raise FieldError(f"{where}.setpoint", "setpoint is not strictly increasing")
    lo, hi = setpoint_range
    span = hi - lo
    if setpoints[0] < lo - 1e-9 * span or setpoints[-1] > hi + 1e-9 * span:
        raise FieldError(f"{where}.setpoint", "setpoint samples outside setpoint_range")
    copies = (
        (rad_s, setpoints * scale.speed_unit),
        (rpm, setpoints * scale.speed_unit * RPM_PER_RAD_S),
        (wob, eps * scale.wob_unit),
    )
    if not all(records.close(a, b) for a, b in copies):
        raise FieldError(where, "SI copies disagree with si_scale")
    reader.text(reader.get(record, "method", where), f"{where}.method")
    return setpoints, eps, record


def _stick_slip(
    reader: FieldReader, curves: dict[str, Any], scale: SIScale,
    setpoint_range: tuple[float, float],
) -> SpeedWindowSamples | None:
    present = [name for name in SPEED_STICK_SLIP_CURVES if name in curves]
    if not present:
        return None
    if len(present) < len(SPEED_STICK_SLIP_CURVES):
        raise FieldError(f"curves.{present[0]}", "present without its partners")
    parts = {name: _curve(reader, curves, name, scale, setpoint_range) for name in present}
    grid, f2, f2_record = parts["F2"]
    size = grid.size
    status = reader.strings(reader.get(f2_record, "status", "curves.F2"), "curves.F2.status", size)
    for name in ("GR-SL", "TOP"):
        other_grid, _, record = parts[name]
        if not np.array_equal(other_grid, grid):
            raise FieldError(f"curves.{name}.setpoint", "the stick-slip curves do not share "
                             "their setpoint samples")
        where = f"curves.{name}.status"
        if reader.strings(reader.get(record, "status", f"curves.{name}"), where, size) != status:
            raise FieldError(where, "the stick-slip curves disagree on the sample status")
    unknown = sorted(set(status) - set(SAMPLE_STATUSES))
    if unknown:
        raise FieldError("curves.F2.status", f"unknown stick-slip sample status {unknown}")
    for i, s in enumerate(status):
        if (s == SAMPLE_OK) == math.isnan(f2[i]) or (s == SAMPLE_ABSENT and not math.isnan(f2[i])):
            raise FieldError(
                f"curves.F2.status[{i}]", f"sample {i} has status {s!r} but values that do not "
                "fit it"
            )
    messages = reader.strings(
        reader.get(f2_record, "messages", "curves.F2"), "curves.F2.messages", size
    )
    method = reader.text(reader.get(f2_record, "method", "curves.F2"), "curves.F2.method")
    return SpeedWindowSamples(
        grid, f2, parts["GR-SL"][1], parts["TOP"][1], status, messages, method
    )


def _from_document(
    document: dict[str, Any], reader: FieldReader, source: Path,
    expected: SpeedBoundaryKey | None,
) -> SpeedBoundaries:
    drive = reader.text(reader.get(document, "drive_mode"), "drive_mode")
    if drive != "speed":
        raise FieldError("drive_mode", f"{drive!r} in a version-2 file (expected 'speed')")
    rig = reader.object(reader.get(document, "rig"), "rig")
    rig_name = reader.text(reader.get(rig, "name", "rig"), "rig.name")
    params = read_parameters(reader, document, source)
    scale = records.si_scale(reader, document)
    top_drive = _top_drive(reader, document)
    _check_expected(source, SpeedBoundaryKey(rig_name, params, top_drive), expected)
    setpoint_range = _range(reader, document, "setpoint_range")
    eps_range = _range(reader, document, "eps_range")
    curves = reader.object(reader.get(document, "curves"), "curves")
    unknown = sorted(set(curves) - set(SPEED_CURVE_NAMES))
    if unknown:
        raise FieldError("curves", f"unknown curves {unknown}")
    boundaries = SpeedBoundaries(
        rig_name, params, scale, top_drive, setpoint_range, eps_range,
        _stick_slip(reader, curves, scale, setpoint_range),
        records.provenance(reader, reader.get(document, "provenance")),
    )
    slopes = reader.object(reader.get(document, "friction_slopes"), "friction_slopes")
    recorded = reader.numbers(
        reader.get(slopes, "stability", "friction_slopes"), "friction_slopes.stability", False
    )
    reader.field = "friction_slopes.stability"
    model = np.array(boundaries.stability_slopes)
    if recorded.shape != model.shape or not np.allclose(recorded, model, rtol=1e-8, atol=0.0):
        raise BoundaryParameterMismatchError(
            source, f"computed with another model: stability slopes recorded "
            f"{recorded.tolist()}, this package gives {model.tolist()}",
            "friction_slopes.stability",
        )
    missing = sorted(set(boundaries.closed_form_names) - set(curves))
    unused = set(SPEED_CLOSED_FORM_CURVES) - set(boundaries.closed_form_names)
    extra = sorted(set(curves) & unused)
    if missing or extra:
        raise FieldError("curves", f"closed-form curves missing {missing} or extra {extra}")
    for name in boundaries.closed_form_names:
        grid, eps, _ = _curve(reader, curves, name, scale, setpoint_range)
        exact = boundaries.closed_form(name, grid)
        exact[~np.isfinite(exact)] = np.nan  # recorded as null
        if not records.close(eps, exact):
            raise FieldError(
                f"curves.{name}.eps", "does not match its closed form for the recorded "
                "parameters and top drive"
            )
    if reader.flag(reader.get(document, "complete"), "complete") != boundaries.complete:
        raise FieldError("complete", "complete disagrees with the stick-slip samples")
    return boundaries
