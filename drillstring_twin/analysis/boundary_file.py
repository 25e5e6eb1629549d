"""The boundary file: a documented, versioned JSON form of :class:`~.boundary_model.Boundaries`.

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
    stick_slip_families       every stable stick-slip family found by a census, with the
                              curves where each is born and dies (:mod:`.family_band_records`);
                              null or absent: not computed (files written before it existed)
    content_sha256            SHA-256 of the canonical JSON of everything else

A curve is ``{"method": text, "eps": [...], "ups": [...], "wob_n": [...],
"torque_nm": [...]}`` with ``eps`` strictly increasing and ``ups`` null where the curve does
not exist at that ``eps``. F2 and GR-SL share their ``eps`` samples and add
``"status": [...]`` (``ok``, ``absent`` = no stable stick-slip there, ``partial``, ``failed``,
``not_computed``, ``uncertain``) and ``"messages": [...]``.

Canonical JSON: ``json.dumps(value, sort_keys=True, separators=(",", ":"),
ensure_ascii=True, allow_nan=False)`` (Python's shortest round-trip float repr).

:func:`read_boundaries` checks the format and version, the content and parameter hashes,
that every value has its type (numbers finite, ``n_pipes`` at most :data:`MAX_PIPES`) and
every array is well formed, that the closed-form curves and ``q_H`` match what this package
computes from the recorded parameters, and (when given) that the parameters equal the
caller's ``ModelParameters``. Every failure, whatever the damage (missing or unreadable
file, truncated JSON, NaN, wrong types, missing keys, another version, hash mismatch), raises
a :class:`BoundaryFileError` subclass whose ``path`` names the file, ``field`` the field
(dotted, e.g. ``curves.F2.status``; empty for the file as a whole) and ``problem`` what is
wrong; no other exception escapes.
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
from . import boundary_records as records
from .boundary_closed_form import CLOSED_FORM_CURVES
from .boundary_model import (
    CURVE_NAMES,
    STICK_SLIP_CURVES,
    Boundaries,
    Curve,
    closed_form_curves,
)
from .boundary_records import MAX_PIPES
from .boundary_regions import REGION_RULES
from .family_band_records import FIELD as FAMILIES_FIELD
from .family_band_records import bands_record, read_bands
from .json_fields import FieldError, FieldReader, first_non_finite, shown
from .provenance import provenance_record

FORMAT_NAME = "drillstring_twin.stability_boundaries"
FORMAT_VERSION = 1



class BoundaryFileError(ValueError):
    """A boundary file cannot be used: ``path`` names it, ``field`` the field at fault
    (dotted; empty for the file as a whole), ``problem`` what is wrong (naming the field)."""

    def __init__(self, path: str | Path, problem: str, field: str = "") -> None:
        super().__init__(f"boundary file {path}: {problem}")
        self.path = str(path)
        self.field = field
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


def si_record(scale: SIScale) -> dict[str, float]:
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
        "si_scale": si_record(scale),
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
        "provenance": provenance_record(provenance),
        FAMILIES_FIELD: bands_record(boundaries.families, scale),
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
    return write_document(to_document(boundaries), path)


def write_document(document: dict[str, Any], path: str | Path) -> Path:
    """Write a boundary document to ``path`` atomically (a temporary file renamed)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    text = _pretty(document) + "\n"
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
INTERNAL_ERRORS = (
    ArithmeticError, LookupError, TypeError, ValueError, AttributeError, np.linalg.LinAlgError,
)
"""What a model computation on damaged values may raise; the reader turns it into a
:class:`BoundaryFileCorruptError` naming the field being read."""


DRIVE_OF_VERSION = {1: "torque", 2: "speed"}
"""The drive mode each format version holds: version 1 the paper's torque-driven string,
version 2 a string under a top-drive speed loop (:mod:`.speed_boundary_file`)."""


def parse_document(source: Path, version: int = FORMAT_VERSION) -> dict[str, Any]:
    """The document of ``source`` after the format, version and content-hash checks; a
    file of the other drive mode is refused naming ``drive_mode``."""
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError as error:
        raise BoundaryFileMissingError(source, "no such file") from error
    except (OSError, UnicodeDecodeError) as error:
        raise BoundaryFileMissingError(source, f"cannot be read ({error})") from error
    try:
        document = json.loads(text)
    except (ValueError, RecursionError) as error:  # JSONDecodeError is a ValueError
        raise BoundaryFileCorruptError(source, f"not valid JSON ({error})") from error
    if not isinstance(document, dict) or document.get("format") != FORMAT_NAME:
        raise BoundaryFormatError(source, f"not a {FORMAT_NAME} file", "format")
    found = document.get("version")
    if found != version or isinstance(found, bool):
        if isinstance(found, int) and found in DRIVE_OF_VERSION:
            raise BoundaryParameterMismatchError(
                source, f"made for the {DRIVE_OF_VERSION[found]}-driven string (format version "
                f"{found}); the {DRIVE_OF_VERSION[version]}-driven string needs version {version}",
                "drive_mode",
            )
        raise BoundaryFormatError(
            source, f"format version {shown(found)}; this package reads versions "
            f"{sorted(DRIVE_OF_VERSION)}", "version",
        )
    recorded_hash = document.pop("content_sha256", None)
    if not isinstance(recorded_hash, str):
        raise BoundaryFileCorruptError(source, "missing content_sha256", "content_sha256")
    try:
        actual_hash = sha256_of(document)
    except (ValueError, RecursionError) as error:  # NaN or infinity, or nested too deeply
        try:
            field = first_non_finite(document) or ""
        except RecursionError:
            field = ""
        problem = f"contents cannot be hashed ({error})"
        raise BoundaryFileCorruptError(
            source, f"{field}: {problem}" if field else problem, field
        ) from error
    if actual_hash != recorded_hash:
        raise BoundaryFileCorruptError(
            source, "content hash mismatch: the file was modified or damaged after it was written",
            "content_sha256",
        )
    return document


def read_boundaries(
    path: str | Path, expected: ModelParameters | None = None, *, match_pipes: bool = True
) -> Boundaries:
    """Read and validate a boundary file.

    With ``expected``, the recorded parameters must equal it (every field; the pipe count
    too unless ``match_pipes`` is false, as when interpolating between pipe counts).
    Raises a :class:`BoundaryFileError` subclass on any problem, and nothing else (module
    docstring).
    """
    source = Path(path)
    document = parse_document(source)
    reader = FieldReader()
    try:
        return _from_document(document, reader, source, expected, match_pipes)
    except FieldError as error:
        raise BoundaryFileCorruptError(source, str(error), error.field) from error
    except INTERNAL_ERRORS as error:
        if isinstance(error, BoundaryFileError):
            raise
        problem = f"{reader.field}: unusable value ({type(error).__name__}: {error})"
        raise BoundaryFileCorruptError(source, problem, reader.field) from error


def _differences(
    recorded: ModelParameters, expected: ModelParameters
) -> dict[str, tuple[Any, Any]]:
    return {
        f.name: (getattr(recorded, f.name), getattr(expected, f.name))
        for f in fields(recorded)
        if getattr(recorded, f.name) != getattr(expected, f.name)
    }


def read_parameters(reader: FieldReader, document: dict[str, Any], source: Path) -> ModelParameters:
    """The recorded model parameters, after their hash check."""
    record = reader.object(reader.get(document, "model_parameters"), "model_parameters")
    recorded_hash = reader.get(document, "model_parameters_sha256")
    if sha256_of(record) != recorded_hash:
        raise BoundaryHashError(
            source, "model_parameters_sha256 does not match the recorded model parameters",
            "model_parameters_sha256",
        )
    n_pipes = reader.integer(reader.get(document, "n_pipes"), "n_pipes", 1, MAX_PIPES)
    expected_keys = set(parameter_record(ModelParameters()))
    if set(record) != expected_keys:
        raise FieldError("model_parameters", f"must have exactly the keys {sorted(expected_keys)}")
    values = {
        key: reader.number(value, f"model_parameters.{key}") for key, value in record.items()
    }
    reader.field = "model_parameters"
    try:
        return ModelParameters(n_pipes=n_pipes, **values)
    except ParameterError as error:
        raise FieldError("model_parameters", f"invalid parameters ({error})") from error


def _check_expected(
    source: Path, params: ModelParameters, expected: ModelParameters | None, match_pipes: bool
) -> None:
    if expected is None:
        return
    differences = _differences(params, expected)
    if not match_pipes:
        differences.pop("n_pipes", None)
    if differences:
        listed = ", ".join(f"{k}: file {a!r}, expected {b!r}" for k, (a, b) in differences.items())
        raise BoundaryParameterMismatchError(
            source, f"computed for other model parameters ({listed})", "model_parameters"
        )


def _q_hopf(
    reader: FieldReader, document: dict[str, Any], source: Path, params: ModelParameters
) -> float:
    slopes = reader.object(reader.get(document, "friction_slopes"), "friction_slopes")
    q_hopf = reader.number(reader.get(slopes, "hopf", "friction_slopes"), "friction_slopes.hopf")
    model_q = hopf_friction_slope(DrillString(params))
    if abs(model_q - q_hopf) > 1e-8 * abs(model_q):
        raise BoundaryParameterMismatchError(
            source, f"computed with another model: q_H recorded {q_hopf!r}, this package gives "
            f"{model_q!r} for the recorded parameters", "friction_slopes.hopf",
        )
    return q_hopf


def _from_document(
    document: dict[str, Any], reader: FieldReader, source: Path,
    expected: ModelParameters | None, match_pipes: bool,
) -> Boundaries:
    params = read_parameters(reader, document, source)
    scale = records.si_scale(reader, document)
    _check_expected(source, params, expected, match_pipes)
    eps_range = records.eps_range(reader, document)
    q_hopf = _q_hopf(reader, document, source, params)
    curves = reader.object(reader.get(document, "curves"), "curves")
    unknown = sorted(set(curves) - set(CURVE_NAMES))
    if unknown:
        raise FieldError("curves", f"unknown curves {unknown}")
    closed: dict[str, Curve] = {}
    for name in CLOSED_FORM_CURVES:
        curve, _ = records.curve(reader, reader.get(curves, name, "curves"), name, scale, eps_range)
        exact = closed_form_curves(params, q_hopf, curve.eps)[name]
        if not records.close(curve.ups, exact.ups):
            raise FieldError(
                f"curves.{name}.ups", "does not match its closed form for the recorded parameters"
            )
        closed[name] = curve
    stick_slip = records.stick_slip(reader, curves, scale, eps_range)
    boundaries = Boundaries(
        params, eps_range, q_hopf, closed, stick_slip, scale,
        records.provenance(reader, reader.get(document, "provenance")),
        records.interpolation(reader, reader.get(document, "interpolation")),
        records.fractions(reader, document),
        read_bands(reader, document, scale, None if stick_slip is None else stick_slip.eps),
    )
    for key, value in (
        ("missing_curves", list(boundaries.missing_curves)), ("complete", boundaries.complete)
    ):
        if reader.get(document, key) != value:
            raise FieldError(key, "missing_curves/complete disagree with the curves")
    return boundaries

