"""The boundary file: a documented, versioned JSON form of :class:`~.boundaries.Boundaries`.

Format ``drillstring_twin.stability_boundaries``, version 1. One file per pipe count. All
model quantities are nondimensional (eq. (3)); ``*_nm`` / ``wob_n`` arrays are SI copies
made with ``si_scale``. Top-level keys::

    format                    "drillstring_twin.stability_boundaries"
    version                   1
    n_pipes                   pipe count n the curves hold for (n + 3 disks)
    model_parameters          every ModelParameters field except n_pipes (Table 1 names)
    model_parameters_sha256   SHA-256 of the canonical JSON of model_parameters
    friction_slopes           {"hopf": q_H(n), "fold": zeta_rt + zeta_rb}
    eps_range                 [eps_min, eps_max] covered by the curves
    si_scale                  {"table_inertia_kg_m2", "pipe_damping_n_m_s_per_rad",
                               "bit_radius_m", "torque_unit_n_m", "wob_unit_n"}
    curves                    {"H" | "F1" | "BEB" | "F2" | "GR-SL": curve}
    missing_curves            names of the curves the file lacks (e.g. ["F2", "GR-SL"])
    complete                  true when no curve is missing and every stick-slip sample is
                              "ok" or "absent"
    stick_slip_search_fractions  [a, b]: F2 and GR-SL were searched for ups in
                              [a, b] x mu_sb eps
    region_rules              how the attractors follow from the curves (text)
    interpolation             null, or {"from_pipes": [n_lo, n_hi], "variable": "1/n",
                              "error_bound_ups": float | null, "note": text}
    provenance                {"command", "package_version", "created_utc",
                               "computation_time_s": {...}, "executor", "interrupted"}
    content_sha256            SHA-256 of the canonical JSON of everything else

A curve is ``{"method": text, "eps": [...], "ups": [...], "wob_n": [...],
"torque_nm": [...]}`` with ``eps`` strictly increasing and ``ups`` null where the curve does
not exist at that ``eps``. F2 and GR-SL share their ``eps`` samples and add
``"status": [...]`` (``ok``, ``absent`` = no stable stick-slip there, ``partial``, ``failed``,
``not_computed``, ``uncertain``) and ``"messages": [...]``.

Canonical JSON: ``json.dumps(value, sort_keys=True, separators=(",", ":"),
ensure_ascii=True, allow_nan=False)`` (Python's shortest round-trip float repr).

:func:`read_boundaries` checks the format and version, the content and parameter hashes,
that every array is well formed, that the closed-form curves and ``q_H`` match what this
package computes from the recorded parameters, and (when given) that the parameters equal
the caller's ``ModelParameters``; each failure raises a :class:`BoundaryFileError` subclass
with a message naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from ..model import DrillString, ModelParameters, ParameterError, SIScale, hopf_friction_slope
from .boundaries import (
    CLOSED_FORM_CURVES,
    CURVE_NAMES,
    SAMPLE_ABSENT,
    SAMPLE_OK,
    SAMPLE_STATUSES,
    STICK_SLIP_CURVES,
    Boundaries,
    Curve,
    Interpolation,
    Provenance,
    StickSlipSamples,
    closed_form_curves,
)

FORMAT_NAME = "drillstring_twin.stability_boundaries"
FORMAT_VERSION = 1

REGION_RULES = {
    "bit_sticking": "ups <= BEB(eps) = mu_sb eps",
    "constant_rotation": "ups > H(eps) (F1(eps) if q_H >= q_F1); ups > BEB(eps) where that "
    "curve does not exist",
    "stick_slip": "min(F2, GR-SL)(eps) < ups < max(F2, GR-SL)(eps), linear between samples",
    "regions": "the set of attractors names the region: {rotation} monostable_rotation, "
    "{rotation, sticking} bistable_rotation_sticking, {all three} tristable, "
    "{stick_slip, sticking} bistable_stick_slip_sticking, {sticking} monostable_sticking, "
    "{rotation, stick_slip} bistable_rotation_stick_slip, {stick_slip} monostable_stick_slip",
}

_RELATIVE_TOLERANCE = 1e-9
_LARGEST_INTEGER = 2**63 - 1  # no integer of the format is larger


def _json_integer(text: str) -> int:
    """A JSON integer; ValueError beyond 64 bits (it could not become a float later)."""
    value = int(text)
    if abs(value) > _LARGEST_INTEGER:
        raise ValueError(f"integer {text[:12]}... of {len(text)} digits is out of range")
    return value


class BoundaryFileError(ValueError):
    """A boundary file cannot be used; ``path`` names it."""

    def __init__(self, path: str | Path, problem: str) -> None:
        super().__init__(f"boundary file {path}: {problem}")
        self.path = str(path)
        self.problem = problem


class BoundaryFileMissingError(BoundaryFileError):
    """The file does not exist or cannot be read."""


class BoundaryFileCorruptError(BoundaryFileError):
    """Not valid JSON, a content hash mismatch, or malformed contents."""


class BoundaryFormatError(BoundaryFileError):
    """Not a boundary file, or a format version this package does not read."""


class BoundaryHashError(BoundaryFileError):
    """The recorded parameter hash does not match the recorded parameters."""


class BoundaryParameterMismatchError(BoundaryFileError):
    """The file was computed for other model parameters (or another pipe count or model)."""


# ---------------------------------------------------------------------------------------
# Canonical forms
# ---------------------------------------------------------------------------------------
def canonical_json(value: Any) -> str:
    """Canonical JSON text (sorted keys, no spaces, no NaN) used for every hash."""
    return json.dumps(
        value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
    )


def sha256_of(value: Any) -> str:
    """SHA-256 (hex) of the canonical JSON of ``value``."""
    return hashlib.sha256(canonical_json(value).encode("ascii")).hexdigest()


def parameter_record(params: ModelParameters) -> dict[str, float]:
    """``model_parameters`` of the file: every field but ``n_pipes``, as floats."""
    return {f.name: float(getattr(params, f.name)) for f in fields(params) if f.name != "n_pipes"}


def parameters_sha256(params: ModelParameters) -> str:
    """``model_parameters_sha256`` for ``params`` (independent of the pipe count)."""
    return sha256_of(parameter_record(params))


def _optional(values: np.ndarray[Any, Any]) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def _si_record(scale: SIScale) -> dict[str, float]:
    return {
        "table_inertia_kg_m2": scale.table_inertia,
        "pipe_damping_n_m_s_per_rad": scale.pipe_damping,
        "bit_radius_m": scale.bit_radius,
        "torque_unit_n_m": scale.torque_unit,
        "wob_unit_n": scale.wob_unit,
    }


def _curve_record(curve: Curve, scale: SIScale) -> dict[str, Any]:
    return {
        "method": curve.method,
        "eps": [float(e) for e in curve.eps],
        "ups": _optional(curve.ups),
        "wob_n": [float(e) * scale.wob_unit for e in curve.eps],
        "torque_nm": _optional(curve.ups * scale.torque_unit),
    }


def to_document(boundaries: Boundaries) -> dict[str, Any]:
    """The JSON document of ``boundaries`` (with its content hash)."""
    scale = boundaries.si_scale
    curves = {name: _curve_record(c, scale) for name, c in boundaries.closed_form.items()}
    if boundaries.stick_slip is not None:
        for name in STICK_SLIP_CURVES:
            record = _curve_record(boundaries.stick_slip.curve(name), scale)
            record["status"] = list(boundaries.stick_slip.status)
            record["messages"] = list(boundaries.stick_slip.messages)
            curves[name] = record
    interpolation = boundaries.interpolation
    provenance = boundaries.provenance
    document: dict[str, Any] = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "n_pipes": boundaries.n_pipes,
        "model_parameters": parameter_record(boundaries.params),
        "model_parameters_sha256": parameters_sha256(boundaries.params),
        "friction_slopes": {
            "hopf": boundaries.q_hopf,
            "fold": boundaries.params.zeta_rt + boundaries.params.zeta_rb,
        },
        "eps_range": [float(boundaries.eps_range[0]), float(boundaries.eps_range[1])],
        "si_scale": _si_record(scale),
        "curves": curves,
        "missing_curves": list(boundaries.missing_curves),
        "complete": boundaries.complete,
        "stick_slip_search_fractions": [float(f) for f in boundaries.search_fractions],
        "region_rules": REGION_RULES,
        "interpolation": None
        if interpolation is None
        else {
            "from_pipes": list(interpolation.from_pipes),
            "variable": interpolation.variable,
            "error_bound_ups": interpolation.error_bound_ups,
            "note": interpolation.error_bound_note,
        },
        "provenance": {
            "command": provenance.command,
            "package_version": provenance.package_version,
            "created_utc": provenance.created_utc,
            "computation_time_s": dict(provenance.computation_time_s),
            "executor": provenance.executor,
            "interrupted": provenance.interrupted,
        },
    }
    document["content_sha256"] = sha256_of(document)
    return document


def _pretty(value: Any, indent: int = 0) -> str:
    """JSON with one key per line and every list on one line."""
    if isinstance(value, dict) and value:
        pad = "  " * (indent + 1)
        items = [f"{pad}{json.dumps(k)}: {_pretty(v, indent + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * indent + "}"
    return json.dumps(value, allow_nan=False, separators=(", ", ": "))


def write_boundaries(boundaries: Boundaries, path: str | Path) -> Path:
    """Write ``boundaries`` to ``path`` (atomically: a temporary file renamed into place)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    text = _pretty(to_document(boundaries)) + "\n"
    handle, temporary = tempfile.mkstemp(prefix=target.name, suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(handle, "w", encoding="ascii") as stream:
            stream.write(text)
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return target


# ---------------------------------------------------------------------------------------
# Reading and validation
# ---------------------------------------------------------------------------------------
def _field(document: dict[str, Any], key: str, kind: type | tuple[type, ...], path: Path) -> Any:
    if key not in document:
        raise BoundaryFileCorruptError(path, f"missing key {key!r}")
    value = document[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise BoundaryFileCorruptError(path, f"{key!r} has the wrong type ({type(value).__name__})")
    return value


def _numbers(values: Any, what: str, path: Path, allow_null: bool) -> np.ndarray[Any, Any]:
    if not isinstance(values, list):
        raise BoundaryFileCorruptError(path, f"{what} is not a list")
    out = np.empty(len(values))
    for i, v in enumerate(values):
        if v is None and allow_null:
            out[i] = math.nan
        elif isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            out[i] = float(v)
        else:
            raise BoundaryFileCorruptError(path, f"{what}[{i}] = {v!r} is not a finite number")
    return out


def _close(a: np.ndarray[Any, Any], b: np.ndarray[Any, Any]) -> bool:
    same_gaps = bool(np.array_equal(np.isnan(a), np.isnan(b)))
    finite = ~np.isnan(a)
    return same_gaps and bool(
        np.allclose(a[finite], b[finite], rtol=_RELATIVE_TOLERANCE, atol=1e-12)
    )


def _curve(
    record: Any, name: str, scale: SIScale, eps_range: tuple[float, float], path: Path
) -> tuple[Curve, dict[str, Any]]:
    if not isinstance(record, dict):
        raise BoundaryFileCorruptError(path, f"curve {name} is not an object")
    eps = _numbers(record.get("eps"), f"curves.{name}.eps", path, allow_null=False)
    ups = _numbers(record.get("ups"), f"curves.{name}.ups", path, allow_null=True)
    wob = _numbers(record.get("wob_n"), f"curves.{name}.wob_n", path, allow_null=False)
    torque = _numbers(record.get("torque_nm"), f"curves.{name}.torque_nm", path, allow_null=True)
    if not eps.size >= 2 or not eps.size == ups.size == wob.size == torque.size:
        raise BoundaryFileCorruptError(path, f"curve {name}: arrays of unequal or too short length")
    if np.any(np.diff(eps) <= 0.0):
        raise BoundaryFileCorruptError(path, f"curve {name}: eps is not strictly increasing")
    span = eps_range[1] - eps_range[0]
    if eps[0] < eps_range[0] - 1e-9 * span or eps[-1] > eps_range[1] + 1e-9 * span:
        raise BoundaryFileCorruptError(path, f"curve {name}: eps samples outside eps_range")
    if not (_close(wob, eps * scale.wob_unit) and _close(torque, ups * scale.torque_unit)):
        raise BoundaryFileCorruptError(path, f"curve {name}: SI copies disagree with si_scale")
    method = record.get("method")
    if not isinstance(method, str):
        raise BoundaryFileCorruptError(path, f"curve {name}: 'method' is not text")
    return Curve(name, eps, ups, method), record


def _strings(values: Any, size: int, what: str, path: Path) -> tuple[str, ...]:
    if not isinstance(values, list) or len(values) != size or not all(
        isinstance(v, str) for v in values
    ):
        raise BoundaryFileCorruptError(path, f"{what} must be a list of {size} strings")
    return tuple(values)


def _stick_slip(
    curves: dict[str, Any], scale: SIScale, eps_range: tuple[float, float], path: Path
) -> StickSlipSamples | None:
    present = [name for name in STICK_SLIP_CURVES if name in curves]
    if not present:
        return None
    if len(present) == 1:
        raise BoundaryFileCorruptError(path, f"curve {present[0]} is present without its partner")
    (f2, f2_record), (grsl, grsl_record) = (
        _curve(curves[name], name, scale, eps_range, path) for name in STICK_SLIP_CURVES
    )
    if not np.array_equal(f2.eps, grsl.eps):
        raise BoundaryFileCorruptError(path, "F2 and GR-SL do not share their eps samples")
    status = _strings(f2_record.get("status"), f2.eps.size, "curves.F2.status", path)
    if _strings(grsl_record.get("status"), f2.eps.size, "curves.GR-SL.status", path) != status:
        raise BoundaryFileCorruptError(path, "F2 and GR-SL disagree on the sample status")
    unknown = sorted(set(status) - set(SAMPLE_STATUSES))
    if unknown:
        raise BoundaryFileCorruptError(path, f"unknown stick-slip sample status {unknown}")
    for i, s in enumerate(status):
        has_values = not (math.isnan(f2.ups[i]) or math.isnan(grsl.ups[i]))
        if (s == SAMPLE_OK) != has_values or (s == SAMPLE_ABSENT and not (
            math.isnan(f2.ups[i]) and math.isnan(grsl.ups[i])
        )):
            raise BoundaryFileCorruptError(
                path, f"stick-slip sample {i} (eps = {f2.eps[i]:g}) has status {s!r} but "
                "values that do not fit it"
            )
    messages = _strings(f2_record.get("messages"), f2.eps.size, "curves.F2.messages", path)
    return StickSlipSamples(f2.eps, f2.ups, grsl.ups, status, messages, f2.method)


def _differences(
    recorded: ModelParameters, expected: ModelParameters
) -> dict[str, tuple[Any, Any]]:
    return {
        f.name: (getattr(recorded, f.name), getattr(expected, f.name))
        for f in fields(recorded)
        if getattr(recorded, f.name) != getattr(expected, f.name)
    }


def read_boundaries(
    path: str | Path, expected: ModelParameters | None = None, *, match_pipes: bool = True
) -> Boundaries:
    """Read and validate a boundary file.

    With ``expected``, the recorded parameters must equal it (every field; the pipe count
    too unless ``match_pipes`` is false, as when interpolating between pipe counts).
    Raises a :class:`BoundaryFileError` subclass on any problem (module docstring).
    """
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError as error:
        raise BoundaryFileMissingError(source, "no such file") from error
    except (OSError, UnicodeDecodeError) as error:
        raise BoundaryFileMissingError(source, f"cannot be read ({error})") from error
    try:
        document = json.loads(text, parse_int=_json_integer)
    except (ValueError, RecursionError) as error:  # also too many digits, too deep nesting
        raise BoundaryFileCorruptError(source, f"not valid JSON ({error})") from error
    if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
        raise BoundaryFormatError(source, f"not a {FORMAT_NAME} file")
    version = document.get("version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise BoundaryFormatError(
            source, f"format version {version!r}; this package reads version {FORMAT_VERSION}"
        )
    recorded_hash = document.pop("content_sha256", None)
    if not isinstance(recorded_hash, str):
        raise BoundaryFileCorruptError(source, "missing content_sha256")
    try:
        actual_hash = sha256_of(document)
    except ValueError as error:
        raise BoundaryFileCorruptError(source, f"contents cannot be hashed ({error})") from error
    if actual_hash != recorded_hash:
        raise BoundaryFileCorruptError(
            source, "content hash mismatch: the file was modified or damaged after it was written"
        )
    return _from_document(document, source, expected, match_pipes)


def _from_document(
    document: dict[str, Any], source: Path, expected: ModelParameters | None, match_pipes: bool
) -> Boundaries:
    record = _field(document, "model_parameters", dict, source)
    if sha256_of(record) != _field(document, "model_parameters_sha256", str, source):
        raise BoundaryHashError(
            source, "model_parameters_sha256 does not match the recorded model parameters"
        )
    n_pipes = _field(document, "n_pipes", int, source)
    expected_keys = set(parameter_record(ModelParameters()))
    if set(record) != expected_keys:
        raise BoundaryFileCorruptError(
            source, f"model_parameters must have exactly the keys {sorted(expected_keys)}"
        )
    try:
        params = ModelParameters(n_pipes=n_pipes, **record)
        scale_record = _field(document, "si_scale", dict, source)
        scale = SIScale(
            scale_record["table_inertia_kg_m2"],
            scale_record["pipe_damping_n_m_s_per_rad"],
            scale_record["bit_radius_m"],
        )
    except (TypeError, KeyError, ParameterError) as error:
        raise BoundaryFileCorruptError(
            source, f"invalid parameters or SI scale ({error})"
        ) from error
    if expected is not None:
        differences = _differences(params, expected)
        if not match_pipes:
            differences.pop("n_pipes", None)
        if differences:
            listed = ", ".join(f"{k}: file {a!r}, expected {b!r}" for k, a, b in (
                (k, *v) for k, v in differences.items()
            ))
            raise BoundaryParameterMismatchError(
                source, f"computed for other model parameters ({listed})"
            )
    eps_values = _numbers(_field(document, "eps_range", list, source), "eps_range", source, False)
    if eps_values.size != 2 or not 0.0 <= eps_values[0] < eps_values[1]:
        raise BoundaryFileCorruptError(
            source, f"eps_range {eps_values.tolist()} is not [a, b] with 0 <= a < b"
        )
    eps_range = (float(eps_values[0]), float(eps_values[1]))
    slopes = _field(document, "friction_slopes", dict, source)
    q_hopf = slopes.get("hopf")
    if isinstance(q_hopf, bool) or not isinstance(q_hopf, (int, float)) or not math.isfinite(
        q_hopf
    ):
        raise BoundaryFileCorruptError(source, "friction_slopes.hopf is not a finite number")
    model_q = hopf_friction_slope(DrillString(params))
    if abs(model_q - q_hopf) > 1e-8 * abs(model_q):
        raise BoundaryParameterMismatchError(
            source, f"computed with another model: q_H recorded {q_hopf!r}, this package gives "
            f"{model_q!r} for the recorded parameters"
        )
    curves = _field(document, "curves", dict, source)
    unknown = sorted(set(curves) - set(CURVE_NAMES))
    if unknown:
        raise BoundaryFileCorruptError(source, f"unknown curves {unknown}")
    closed: dict[str, Curve] = {}
    for name in CLOSED_FORM_CURVES:
        if name not in curves:
            raise BoundaryFileCorruptError(source, f"curve {name} is missing")
        curve, _ = _curve(curves[name], name, scale, eps_range, source)
        exact = closed_form_curves(params, q_hopf, curve.eps)[name]
        if not _close(curve.ups, exact.ups):
            raise BoundaryFileCorruptError(
                source, f"curve {name} does not match its closed form for the recorded parameters"
            )
        closed[name] = curve
    stick_slip = _stick_slip(curves, scale, eps_range, source)
    fractions = _numbers(
        _field(document, "stick_slip_search_fractions", list, source),
        "stick_slip_search_fractions", source, False,
    )
    if fractions.size != 2:
        raise BoundaryFileCorruptError(source, "stick_slip_search_fractions is not [a, b]")
    interpolation = _interpolation(document.get("interpolation"), source)
    provenance = _provenance(_field(document, "provenance", dict, source), source)
    boundaries = Boundaries(
        params, eps_range, q_hopf, closed, stick_slip, scale, provenance, interpolation,
        (float(fractions[0]), float(fractions[1])),
    )
    if list(boundaries.missing_curves) != document.get("missing_curves") or (
        boundaries.complete != document.get("complete")
    ):
        raise BoundaryFileCorruptError(source, "missing_curves/complete disagree with the curves")
    return boundaries


def _interpolation(record: Any, source: Path) -> Interpolation | None:
    if record is None:
        return None
    try:
        low, high = (int(n) for n in record["from_pipes"])
        bound = record["error_bound_ups"]
        return Interpolation(
            (low, high), str(record["variable"]), None if bound is None else float(bound),
            str(record["note"]),
        )
    except (TypeError, KeyError, ValueError) as error:
        raise BoundaryFileCorruptError(source, f"invalid interpolation record ({error})") from error


def _provenance(record: dict[str, Any], source: Path) -> Provenance:
    try:
        timing = {str(k): float(v) for k, v in record["computation_time_s"].items()}
        return Provenance(
            str(record["command"]), str(record["package_version"]), str(record["created_utc"]),
            timing, str(record["executor"]), bool(record["interrupted"]),
        )
    except (TypeError, KeyError, ValueError, AttributeError) as error:
        raise BoundaryFileCorruptError(source, f"invalid provenance record ({error})") from error
