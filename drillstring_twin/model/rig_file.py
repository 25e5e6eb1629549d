"""Rig files (``config/rigs/*.yaml``): reading, writing back as a mapping, and overrides.

A rig file is a YAML mapping with the keys of :class:`~.rig.Rig` (units in the key names):
``name``, ``description``, ``top_drive_inertia_kg_m2``, ``bit_diameter_m``,
``pipe_elements``, ``damping``, ``friction``, optionally ``top_drive`` (``max_torque_nm``,
``speed_ramp_rad_s2``), and the string in one of two forms: tubes
(``drill_pipe`` and ``bha`` with ``length_m``, ``outer_diameter_m``, ``inner_diameter_m``,
plus ``steel``) or lumped (``drill_pipe``, ``collar`` and ``bit`` with ``inertia_kg_m2`` and
``stiffness_nm_per_rad``).

Overrides (:func:`override_rig`): the rig sets the defaults, and single values override the
rig's own keys, written dotted as in the file (``drill_pipe.length_m``, ``pipe_elements``,
``friction.static``); everything is then derived again. A name of a derived model parameter
(``gamma_p``, ``beta_p``, ``table_inertia``, ...) or a key of the string form the rig does
not use is a conflict and refused with the reason: the result would no longer be the rig's.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import yaml

from .parameters import ParameterError
from .rig import (
    Damping,
    Friction,
    LumpedPart,
    LumpedString,
    Rig,
    Steel,
    TopDriveLimits,
    Tube,
    TubeString,
)

TUBE_SECTIONS = {"drill_pipe": Tube, "bha": Tube, "steel": Steel}
LUMPED_SECTIONS = {"drill_pipe": LumpedPart, "collar": LumpedPart, "bit": LumpedPart}
OTHER_SECTIONS = {"damping": Damping, "friction": Friction, "top_drive": TopDriveLimits}
OPTIONAL = ("name", "description", "top_drive")
SCALARS = ("name", "description", "top_drive_inertia_kg_m2", "bit_diameter_m", "pipe_elements")

DERIVED_FROM = {
    "n_pipes": "pipe_elements",
    "gamma_p": "drill_pipe, top_drive_inertia_kg_m2, pipe_elements",
    "gamma_r": "bha or collar, top_drive_inertia_kg_m2",
    "gamma_b": "bha or bit, top_drive_inertia_kg_m2",
    "beta_p": "drill_pipe, damping.drill_pipe_nms_per_rad, pipe_elements",
    "beta_r": "bha or collar, damping.drill_pipe_nms_per_rad",
    "beta_b": "bha or bit, damping.drill_pipe_nms_per_rad",
    "zeta_r": "damping.collar",
    "zeta_b": "damping.bit",
    "zeta_rt": "damping.top_drive",
    "zeta_rb": "damping.bit_ground",
    "mu_cb": "friction.kinetic",
    "mu_sb": "friction.static",
    "friction_decay": "friction.decay_s_per_rad",
    "table_inertia": "top_drive_inertia_kg_m2",
    "pipe_damping": "damping.drill_pipe_nms_per_rad",
    "bit_radius": "bit_diameter_m",
}
"""Every model and SI-scale parameter, with the rig keys it is derived from."""


class RigFileError(ParameterError):
    """A rig file or rig mapping is missing, unreadable, damaged or inconsistent.

    The one error :func:`load_rig`, :func:`rig_from_mapping` and :func:`override_rig` raise.
    ``path`` is the file (None for a mapping not read from a file), ``field`` the offending
    key, dotted (``drill_pipe.inner_diameter_m``; None when the file as a whole is bad), and
    ``reason`` what is wrong; the message is ``path: field: reason``.
    """

    def __init__(self, reason: str, field: str | None = None, path: Path | None = None):
        self.reason = reason
        self.field = field
        self.path = path
        super().__init__(": ".join(str(p) for p in (path, field, reason) if p is not None))


def _section(data: Mapping[Any, Any], name: str, kind: type[Any]) -> Any:
    """Build the dataclass ``kind`` from the mapping ``data[name]``."""
    raw = data[name]
    if not isinstance(raw, Mapping):
        raise RigFileError(f"must be a mapping, got {raw!r}", name)
    names = [field.name for field in fields(kind)]
    unknown = sorted(str(key) for key in raw if key not in names)
    if unknown:
        raise RigFileError(f"unknown keys {', '.join(unknown)} (known: {', '.join(names)})", name)
    try:
        return kind(**{str(key): value for key, value in raw.items()})
    except TypeError as error:  # a required key is missing
        missing = [n for n in names if n not in raw]
        reason = f"missing keys {', '.join(missing)}" if missing else str(error)
        raise RigFileError(reason, name) from None
    except (ParameterError, OverflowError) as error:
        leaf = str(error).split(" ", 1)[0]  # the parts' messages start with the field at fault
        raise RigFileError(str(error), f"{name}.{leaf}" if leaf in names else name) from None


def rig_from_mapping(data: Any, default_name: str = "rig") -> Rig:
    """A rig from the content of a rig file; RigFileError naming the key at fault."""
    if not isinstance(data, Mapping):
        raise RigFileError(f"a rig file must be a mapping of keys, got {type(data).__name__}")
    tubes = "bha" in data or "steel" in data
    lumped = "collar" in data or "bit" in data
    if tubes == lumped:
        raise RigFileError(
            "give the string either as tubes (drill_pipe, bha, steel) or lumped "
            "(drill_pipe, collar, bit), not " + ("both" if tubes else "neither")
        )
    sections = TUBE_SECTIONS if tubes else LUMPED_SECTIONS
    known = {*SCALARS, *sections, *OTHER_SECTIONS}
    unknown = sorted(str(key) for key in data if key not in known)
    if unknown:
        raise RigFileError(f"unknown keys {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    missing = sorted(key for key in known - set(OPTIONAL) if key not in data)
    if missing:
        raise RigFileError(f"missing keys {', '.join(missing)}")
    parts = {name: _section(data, name, kind) for name, kind in sections.items()}
    string = TubeString(**parts) if tubes else LumpedString(**parts)
    for key in ("top_drive_inertia_kg_m2", "bit_diameter_m"):
        value = data[key]
        if isinstance(value, int) and abs(value) > sys.float_info.max:
            raise RigFileError("must be finite, got an integer beyond the float range", key)
    try:
        return Rig(
            name=data.get("name", default_name),
            description=data.get("description", ""),
            top_drive_inertia_kg_m2=data["top_drive_inertia_kg_m2"],
            bit_diameter_m=data["bit_diameter_m"],
            pipe_elements=data["pipe_elements"],
            string=string,
            damping=_section(data, "damping", Damping),
            friction=_section(data, "friction", Friction),
            top_drive=(
                _section(data, "top_drive", TopDriveLimits)
                if "top_drive" in data
                else TopDriveLimits()
            ),
        )
    except (ParameterError, OverflowError) as error:
        if isinstance(error, RigFileError):
            raise
        field = str(error).split(" ", 1)[0]  # Rig's messages start with the field at fault
        raise RigFileError(str(error), field if field in SCALARS else None) from None


def load_rig(path: Path | str) -> Rig:
    """Read and validate a rig file; RigFileError (with the file, and the key when one is at
    fault) for a missing, unreadable, damaged or inconsistent file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, yaml.YAMLError, RecursionError) as error:
        # ValueError: not UTF-8, or an integer of more digits than Python converts
        reason = " ".join(str(error).split()) or type(error).__name__
        raise RigFileError(f"cannot read the rig file: {reason}", path=path) from None
    try:
        return rig_from_mapping(data, default_name=path.stem)
    except RigFileError as error:
        raise RigFileError(error.reason, error.field, path) from None


def rig_as_mapping(rig: Rig) -> dict[str, Any]:
    """The rig as the content of a rig file (``rig_from_mapping`` inverts it)."""
    mapping = asdict(rig)
    string = mapping.pop("string")
    return {**mapping, **string}


def override_rig(rig: Rig, overrides: Mapping[str, Any]) -> Rig:
    """The rig with some of its own keys (dotted, as in the file) set to other values.

    A derived model parameter or a key the rig's string form does not have is refused with
    RigFileError saying why; every value is validated as in a file.
    """
    mapping = rig_as_mapping(rig)
    for key, value in overrides.items():
        if key in DERIVED_FROM:
            raise RigFileError(
                f"derived from the rig {rig.name!r}; override {DERIVED_FROM[key]} instead", key
            )
        section, _, leaf = key.rpartition(".")
        target = mapping.get(section) if section else mapping
        if not isinstance(target, dict) or leaf not in target:
            raise RigFileError(f"not a key of the rig {rig.name!r} ({_form(rig)})", key)
        target[leaf] = value
    return rig_from_mapping(mapping)


def _form(rig: Rig) -> str:
    if isinstance(rig.string, TubeString):
        return "its string is given as tubes: drill_pipe, bha, steel"
    return "its string is given lumped: drill_pipe, collar, bit"
