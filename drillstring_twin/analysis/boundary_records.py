"""Checked reading of the records of a parsed boundary file (curves, stick-slip samples,
SI scale, ranges, interpolation, provenance); a malformed value raises ``FieldError``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model import ParameterError, SIScale
from .boundary_model import (
    SAMPLE_ABSENT,
    SAMPLE_OK,
    SAMPLE_STATUSES,
    STICK_SLIP_CURVES,
    Curve,
    Interpolation,
    StickSlipSamples,
)
from .json_fields import FieldError, FieldReader
from .provenance import Provenance

RELATIVE_TOLERANCE = 1e-9
"""Relative tolerance of the comparisons of recorded values with recomputed ones."""

MAX_PIPES = 500
"""Largest pipe count a file may hold (reading checks ``q_H`` on a model of that size)."""


def close(a: np.ndarray[Any, Any], b: np.ndarray[Any, Any]) -> bool:
    """Same NaN gaps, and the other values equal within :data:`RELATIVE_TOLERANCE`."""
    same_gaps = bool(np.array_equal(np.isnan(a), np.isnan(b)))
    finite = ~np.isnan(a)
    return same_gaps and bool(
        np.allclose(a[finite], b[finite], rtol=RELATIVE_TOLERANCE, atol=1e-12)
    )


def curve(
    reader: FieldReader, record: Any, name: str, scale: SIScale, eps_range: tuple[float, float]
) -> tuple[Curve, dict[str, Any]]:
    """Curve ``name`` from its record, and the record (arrays, order, range, SI copies)."""
    where = f"curves.{name}"
    record = reader.object(record, where)
    eps, ups, wob, torque = (
        reader.numbers(reader.get(record, key, where), f"{where}.{key}", allow_null)
        for key, allow_null in (
            ("eps", False), ("ups", True), ("wob_n", False), ("torque_nm", True)
        )
    )
    if not eps.size >= 2 or not eps.size == ups.size == wob.size == torque.size:
        raise FieldError(where, "arrays of unequal or too short length")
    if np.any(np.diff(eps) <= 0.0):
        raise FieldError(f"{where}.eps", "eps is not strictly increasing")
    span = eps_range[1] - eps_range[0]
    if eps[0] < eps_range[0] - 1e-9 * span or eps[-1] > eps_range[1] + 1e-9 * span:
        raise FieldError(f"{where}.eps", "eps samples outside eps_range")
    if not (close(wob, eps * scale.wob_unit) and close(torque, ups * scale.torque_unit)):
        raise FieldError(where, "SI copies disagree with si_scale")
    method = reader.text(reader.get(record, "method", where), f"{where}.method")
    return Curve(name, eps, ups, method), record


def stick_slip(
    reader: FieldReader, curves: dict[str, Any], scale: SIScale, eps_range: tuple[float, float]
) -> StickSlipSamples | None:
    """F2 and GR-SL with their sample status, or None when the file has neither."""
    present = [name for name in STICK_SLIP_CURVES if name in curves]
    if not present:
        return None
    if len(present) == 1:
        raise FieldError(f"curves.{present[0]}", "present without its partner")
    (f2, f2_record), (grsl, grsl_record) = (
        curve(reader, curves[name], name, scale, eps_range) for name in STICK_SLIP_CURVES
    )
    if not np.array_equal(f2.eps, grsl.eps):
        raise FieldError("curves.GR-SL.eps", "F2 and GR-SL do not share their eps samples")
    size = f2.eps.size
    status = reader.strings(reader.get(f2_record, "status", "curves.F2"), "curves.F2.status", size)
    if reader.strings(
        reader.get(grsl_record, "status", "curves.GR-SL"), "curves.GR-SL.status", size
    ) != status:
        raise FieldError("curves.GR-SL.status", "F2 and GR-SL disagree on the sample status")
    unknown = sorted(set(status) - set(SAMPLE_STATUSES))
    if unknown:
        raise FieldError("curves.F2.status", f"unknown stick-slip sample status {unknown}")
    for i, s in enumerate(status):
        f2_nan, grsl_nan = math.isnan(f2.ups[i]), math.isnan(grsl.ups[i])
        if (s == SAMPLE_OK) == (f2_nan or grsl_nan) or (
            s == SAMPLE_ABSENT and not (f2_nan and grsl_nan)
        ):
            raise FieldError(
                f"curves.F2.status[{i}]", f"sample {i} (eps = {f2.eps[i]:g}) has status {s!r} "
                "but values that do not fit it"
            )
    messages = reader.strings(
        reader.get(f2_record, "messages", "curves.F2"), "curves.F2.messages", size
    )
    return StickSlipSamples(f2.eps, f2.ups, grsl.ups, status, messages, f2.method)


def si_scale(reader: FieldReader, document: dict[str, Any]) -> SIScale:
    """The recorded SI scale."""
    record = reader.object(reader.get(document, "si_scale"), "si_scale")
    values = [
        reader.number(reader.get(record, key, "si_scale"), f"si_scale.{key}")
        for key in ("table_inertia_kg_m2", "pipe_damping_n_m_s_per_rad", "bit_radius_m")
    ]
    reader.field = "si_scale"
    try:
        return SIScale(*values)
    except ParameterError as error:
        raise FieldError("si_scale", f"invalid SI scale ({error})") from error


def eps_range(reader: FieldReader, document: dict[str, Any]) -> tuple[float, float]:
    """``eps_range``: ``[a, b]`` with ``0 <= a < b``."""
    values = reader.numbers(reader.get(document, "eps_range"), "eps_range", False)
    if values.size != 2 or not 0.0 <= values[0] < values[1]:
        raise FieldError("eps_range", f"{values.tolist()} is not [a, b] with 0 <= a < b")
    return float(values[0]), float(values[1])


def fractions(reader: FieldReader, document: dict[str, Any]) -> tuple[float, float]:
    """``stick_slip_search_fractions``: ``[a, b]`` with ``0 < a < b``."""
    field = "stick_slip_search_fractions"
    values = reader.numbers(reader.get(document, field), field, False)
    if values.size != 2 or not 0.0 < values[0] < values[1]:
        raise FieldError(field, f"{values.tolist()} is not [a, b] with 0 < a < b")
    return float(values[0]), float(values[1])


def interpolation(reader: FieldReader, record: Any) -> Interpolation | None:
    """The interpolation record (None for a computed file)."""
    if record is None:
        return None
    where = "interpolation"
    record = reader.object(record, where)
    pipes = reader.list(reader.get(record, "from_pipes", where), f"{where}.from_pipes", 2)
    low, high = (
        reader.integer(n, f"{where}.from_pipes[{i}]", 1, MAX_PIPES) for i, n in enumerate(pipes)
    )
    bound = reader.get(record, "error_bound_ups", where)
    return Interpolation(
        (low, high),
        reader.text(reader.get(record, "variable", where), f"{where}.variable"),
        None if bound is None else reader.number(bound, f"{where}.error_bound_ups"),
        reader.text(reader.get(record, "note", where), f"{where}.note"),
    )


def provenance(reader: FieldReader, record: Any, where: str = "provenance") -> Provenance:
    """The provenance record at field ``where``."""
    record = reader.object(record, where)
    times = reader.object(
        reader.get(record, "computation_time_s", where), f"{where}.computation_time_s"
    )
    timing = {
        key: reader.number(value, f"{where}.computation_time_s.{key}")
        for key, value in times.items()
    }
    command, package_version, created_utc, executor = (
        reader.text(reader.get(record, key, where), f"{where}.{key}")
        for key in ("command", "package_version", "created_utc", "executor")
    )
    interrupted = reader.flag(reader.get(record, "interrupted", where), f"{where}.interrupted")
    return Provenance(command, package_version, created_utc, timing, executor, interrupted)
