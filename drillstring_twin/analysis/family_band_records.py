"""The ``stick_slip_families`` record of a boundary file (:class:`.family_bands.FamilyBands`).

::

    stick_slip_families   null (not computed), or
      method              how the bands were computed (text)
      census              {"eps": [...], "ups_fractions": [...], "starts": int,
                           "transient_periods": float}
      eps                 the F2/GR-SL samples' eps
      primary_period      period of the period-1 family per eps (null: unknown)
      primary_period_s    the same in seconds
      families            [{"stick_phases", "census_eps", "census_ups",
                            "born_ups", "dies_ups" (null: not found), "born_kind",
                            "dies_kind" ("" where not found), "period",
                            "born_torque_nm", "dies_torque_nm", "period_s"}, ...]
      provenance          as the file's own
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model import SIScale
from . import boundary_records as records
from .family_bands import CensusPlan, FamilyBand, FamilyBands
from .json_fields import FieldError, FieldReader
from .provenance import provenance_record

FIELD = "stick_slip_families"
MAX_STICK_PHASES = 1000


def _optional(values: np.ndarray[Any, Any]) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def bands_record(bands: FamilyBands | None, scale: SIScale) -> dict[str, Any] | None:
    """The record of ``bands`` (None when the families were not computed)."""
    if bands is None:
        return None
    plan = bands.census
    return {
        "method": bands.method,
        "census": {
            "eps": list(plan.eps), "ups_fractions": list(plan.ups_fractions),
            "starts": plan.starts, "transient_periods": plan.transient_periods,
        },
        "eps": [float(e) for e in bands.eps],
        "primary_period": _optional(bands.primary_period),
        "primary_period_s": _optional(bands.primary_period * scale.time_unit),
        "families": [
            {
                "stick_phases": band.stick_phases,
                "census_eps": band.census_eps,
                "census_ups": band.census_ups,
                "born_ups": _optional(band.born),
                "dies_ups": _optional(band.dies),
                "born_kind": list(band.born_kind),
                "dies_kind": list(band.dies_kind),
                "period": _optional(band.period),
                "born_torque_nm": _optional(band.born * scale.torque_unit),
                "dies_torque_nm": _optional(band.dies * scale.torque_unit),
                "period_s": _optional(band.period * scale.time_unit),
            }
            for band in bands.bands
        ],
        "provenance": provenance_record(bands.provenance),
    }


def _si_copy(values: np.ndarray[Any, Any], copy: np.ndarray[Any, Any], field: str) -> None:
    if not records.close(copy, values):
        raise FieldError(field, "SI copy disagrees with si_scale")


def _band(
    reader: FieldReader, record: Any, where: str, scale: SIScale, size: int
) -> FamilyBand:
    record = reader.object(record, where)
    arrays = {
        key: reader.numbers(reader.get(record, key, where), f"{where}.{key}", True)
        for key in ("born_ups", "dies_ups", "period", "born_torque_nm", "dies_torque_nm",
                    "period_s")
    }
    for key, values in arrays.items():
        if values.size != size:
            raise FieldError(f"{where}.{key}", f"must have {size} entries, one per eps")
    born, dies, period = arrays["born_ups"], arrays["dies_ups"], arrays["period"]
    missing = np.isnan(born)
    if not (np.array_equal(missing, np.isnan(dies)) and np.array_equal(missing, np.isnan(period))):
        raise FieldError(where, "born_ups, dies_ups and period must be null at the same eps")
    if np.any(born[~missing] >= dies[~missing]) or np.any(period[~missing] <= 0.0):
        raise FieldError(where, "a band must have born_ups < dies_ups and a positive period")
    _si_copy(born * scale.torque_unit, arrays["born_torque_nm"], f"{where}.born_torque_nm")
    _si_copy(dies * scale.torque_unit, arrays["dies_torque_nm"], f"{where}.dies_torque_nm")
    _si_copy(period * scale.time_unit, arrays["period_s"], f"{where}.period_s")
    kinds = [
        reader.strings(reader.get(record, key, where), f"{where}.{key}", size)
        for key in ("born_kind", "dies_kind")
    ]
    for key, kind_list in zip(("born_kind", "dies_kind"), kinds, strict=True):
        if any((not kind) != gap for kind, gap in zip(kind_list, missing, strict=True)):
            raise FieldError(f"{where}.{key}", "must be empty exactly where the band is null")
    return FamilyBand(
        reader.integer(reader.get(record, "stick_phases", where), f"{where}.stick_phases", 1,
                       MAX_STICK_PHASES),
        reader.number(reader.get(record, "census_eps", where), f"{where}.census_eps"),
        reader.number(reader.get(record, "census_ups", where), f"{where}.census_ups"),
        born, dies, kinds[0], kinds[1], period,
    )


def _plan(reader: FieldReader, record: Any) -> CensusPlan:
    where = f"{FIELD}.census"
    record = reader.object(record, where)
    eps, fractions = (
        tuple(float(v) for v in reader.numbers(reader.get(record, key, where), f"{where}.{key}",
                                                False))
        for key in ("eps", "ups_fractions")
    )
    return CensusPlan(
        eps, fractions,
        reader.integer(reader.get(record, "starts", where), f"{where}.starts", 1, 10**6),
        reader.number(reader.get(record, "transient_periods", where),
                      f"{where}.transient_periods"),
    )


def read_bands(
    reader: FieldReader, document: dict[str, Any], scale: SIScale,
    samples_eps: np.ndarray[Any, Any] | None,
) -> FamilyBands | None:
    """The families of the file (None when absent or null: not computed); their ``eps``
    must be the F2/GR-SL samples' (``samples_eps``)."""
    record = document.get(FIELD)
    if record is None:
        return None
    record = reader.object(record, FIELD)
    eps = reader.numbers(reader.get(record, "eps", FIELD), f"{FIELD}.eps", False)
    if samples_eps is None or not np.array_equal(eps, samples_eps):
        raise FieldError(f"{FIELD}.eps", "must be the eps samples of F2 and GR-SL")
    primary = reader.numbers(reader.get(record, "primary_period", FIELD),
                             f"{FIELD}.primary_period", True)
    primary_s = reader.numbers(reader.get(record, "primary_period_s", FIELD),
                               f"{FIELD}.primary_period_s", True)
    if primary.size != eps.size or primary_s.size != eps.size:
        raise FieldError(f"{FIELD}.primary_period", "must have one entry per eps")
    _si_copy(primary * scale.time_unit, primary_s, f"{FIELD}.primary_period_s")
    families = reader.list(reader.get(record, "families", FIELD), f"{FIELD}.families")
    bands = tuple(
        _band(reader, item, f"{FIELD}.families[{i}]", scale, eps.size)
        for i, item in enumerate(families)
    )
    return FamilyBands(
        eps, primary, bands, _plan(reader, reader.get(record, "census", FIELD)),
        reader.text(reader.get(record, "method", FIELD), f"{FIELD}.method"),
        records.provenance(reader, reader.get(record, "provenance", FIELD), f"{FIELD}.provenance"),
    )
