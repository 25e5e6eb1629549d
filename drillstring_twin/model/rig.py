"""A rig: the drill string in SI quantities, and the paper's chain and groups derived from it.

A rig describes its string in one of two forms:

- **tubes** (:class:`TubeString`): drill pipe and BHA as steel tubes (length, OD, ID) with the
  steel's shear modulus and density; the inertias and stiffnesses follow from them;
- **lumped** (:class:`LumpedString`): the SI inertia and stiffness of each part of the paper's
  chain directly (the paper's own string, which is not made of steel tubes).

How a rig maps onto the chain of eq. (3) (table, ``n`` pipes, collar, bit):

- the paper's rotary table (``J0``) is the disk the motor drives: the top drive, inertia
  ``I_TD``;
- the drill pipe is cut into ``n = pipe_elements`` equal elements. Element ``e`` of length
  ``L_e = L / n`` has inertia ``J = rho Ip L_e`` lumped at its lower end (its pipe disk) and
  stiffness ``k = G Ip / L_e`` (its link to the disk above), ``Ip = pi (OD^4 - ID^4) / 32``.
  So ``n`` discretises a string of fixed length; the paper's ``n`` (Fig. 6: ten identical
  pipes of Table 1) adds pipes and lengthens the string;
- the BHA is cut into two equal halves, the collar disk (upper half) and the bit disk (lower
  half), each with its half's inertia and stiffness. The bit's own inertia (about 0.5 kg m^2
  for an 8.5" bit) is below 1 % of a half BHA and left out;
- damping: the link damping of the whole drill pipe is given in N m s/rad; its ``n`` element
  links are dampers in series, so each has ``n`` times it (``c_p``, the damping scale of the
  model). The other dampings are ratios to the whole drill pipe's damping (defaults: Table 1,
  which is the one-pipe string), so the model's ``zeta = ratio / n`` and the physics does not
  change with ``n``;
- friction at the bit in SI: static and kinetic (Coulomb) coefficients of eq. (2), which are
  nondimensional already, and the decay rate ``a_si`` in ``exp(-a_si |dphi_b/dt|)`` per
  rad/s, so the model's rate is ``a = a_si * c_p / J0``.

The SI scale is ``J0 = I_TD``, ``c_p`` as above and ``R_b`` = half the bit diameter.

The top drive's limits (motor torque, setpoint ramp) are an optional section; its
controllers' gains follow from the string (:meth:`Rig.design_top_drive`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .modes import TopEnd, characteristic_impedance, first_natural_frequency
from .parameters import ModelParameters, ParameterError, SIScale, check_non_negative, check_positive
from .top_drive import (
    DEFAULT_MAX_TORQUE_NM,
    DEFAULT_SPEED_RAMP_RAD_S2,
    ControllerName,
    TopDrive,
    design_top_drive,
)

TABLE_1 = ModelParameters()
"""The paper's Table 1, the source of the default damping ratios."""


def polar_moment(outer_diameter: float, inner_diameter: float) -> float:
    """Polar second moment of area of a tube, ``pi (OD^4 - ID^4) / 32`` (m^4)."""
    return math.pi * (outer_diameter**4 - inner_diameter**4) / 32.0


def _check_fields(instance: object, non_negative: tuple[str, ...] = ()) -> None:
    """Validate every float field of a frozen dataclass: positive, or >= 0 if named."""
    for field in fields(instance):  # type: ignore[arg-type]
        check = check_non_negative if field.name in non_negative else check_positive
        object.__setattr__(instance, field.name, check(field.name, getattr(instance, field.name)))


@dataclass(frozen=True)
class Steel:
    """The string's material: shear modulus ``G`` (Pa) and density ``rho`` (kg/m^3)."""

    shear_modulus_pa: float = 79.3e9
    density_kg_m3: float = 7850.0

    def __post_init__(self) -> None:
        _check_fields(self)

    @property
    def wave_speed(self) -> float:
        """Torsional wave speed ``c = sqrt(G / rho)`` (m/s)."""
        return math.sqrt(self.shear_modulus_pa / self.density_kg_m3)


@dataclass(frozen=True)
class Tube:
    """A uniform tube: length, outer and inner diameter (m); ``inner_diameter_m = 0`` is a
    solid shaft."""

    length_m: float
    outer_diameter_m: float
    inner_diameter_m: float

    def __post_init__(self) -> None:
        _check_fields(self, non_negative=("inner_diameter_m",))
        if self.inner_diameter_m >= self.outer_diameter_m:
            raise ParameterError(
                f"inner_diameter_m ({self.inner_diameter_m:g} m) must be below "
                f"outer_diameter_m ({self.outer_diameter_m:g} m)"
            )

    @property
    def polar_moment(self) -> float:
        """``Ip = pi (OD^4 - ID^4) / 32`` (m^4)."""
        return polar_moment(self.outer_diameter_m, self.inner_diameter_m)

    def inertia(self, steel: Steel) -> float:
        """Rotary inertia of the whole tube, ``rho Ip L`` (kg m^2)."""
        return steel.density_kg_m3 * self.polar_moment * self.length_m

    def stiffness(self, steel: Steel) -> float:
        """Torsional stiffness of the whole tube, ``G Ip / L`` (N m/rad)."""
        return steel.shear_modulus_pa * self.polar_moment / self.length_m

    def impedance(self, steel: Steel) -> float:
        """Characteristic torsional impedance ``rho Ip c = Ip sqrt(G rho)`` (N m s/rad)."""
        return self.polar_moment * math.sqrt(steel.shear_modulus_pa * steel.density_kg_m3)


@dataclass(frozen=True)
class LumpedPart:
    """One part of the chain as an inertia (kg m^2) on a link of stiffness (N m/rad) to the
    disk above it."""

    inertia_kg_m2: float
    stiffness_nm_per_rad: float

    def __post_init__(self) -> None:
        _check_fields(self)


@dataclass(frozen=True)
class LumpedString:
    """The string as the paper's parts: the whole drill pipe, the collar and the bit."""

    drill_pipe: LumpedPart
    collar: LumpedPart
    bit: LumpedPart

    def __post_init__(self) -> None:
        for field in fields(self):
            if not isinstance(getattr(self, field.name), LumpedPart):
                raise ParameterError(f"{field.name} must be a LumpedPart")

    def lumped(self) -> LumpedString:
        """The string itself."""
        return self


@dataclass(frozen=True)
class TubeString:
    """The string as steel tubes: the drill pipe and the BHA (drill collars)."""

    drill_pipe: Tube
    bha: Tube
    steel: Steel

    def __post_init__(self) -> None:
        for name, kind in (("drill_pipe", Tube), ("bha", Tube), ("steel", Steel)):
            if not isinstance(getattr(self, name), kind):
                raise ParameterError(f"{name} must be a {kind.__name__}")

    @property
    def length_m(self) -> float:
        """Length of the string, drill pipe plus BHA (m)."""
        return self.drill_pipe.length_m + self.bha.length_m

    def lumped(self) -> LumpedString:
        """The drill pipe as one part, the BHA as two halves (collar above, bit below)."""
        steel = self.steel
        bha = self.bha
        half_bha = Tube(bha.length_m / 2.0, bha.outer_diameter_m, bha.inner_diameter_m)
        half = LumpedPart(half_bha.inertia(steel), half_bha.stiffness(steel))
        pipe = LumpedPart(self.drill_pipe.inertia(steel), self.drill_pipe.stiffness(steel))
        return LumpedString(pipe, half, half)


@dataclass(frozen=True)
class Damping:
    """Dampings: the whole drill pipe's link damping in N m s/rad, the others as ratios to it
    (collar link, bit link, top drive to ground, bit to ground; defaults: Table 1)."""

    drill_pipe_nms_per_rad: float
    collar: float = TABLE_1.zeta_r
    bit: float = TABLE_1.zeta_b
    top_drive: float = TABLE_1.zeta_rt
    bit_ground: float = TABLE_1.zeta_rb

    def __post_init__(self) -> None:
        _check_fields(self, non_negative=("collar", "bit", "top_drive", "bit_ground"))


@dataclass(frozen=True)
class Friction:
    """Bit-rock friction of eq. (2) in SI: static and kinetic (Coulomb) coefficients and the
    decay rate of the coefficient per rad/s of bit speed."""

    static: float
    kinetic: float
    decay_s_per_rad: float

    def __post_init__(self) -> None:
        _check_fields(self, non_negative=("kinetic", "decay_s_per_rad"))
        if self.kinetic > self.static:
            raise ParameterError(
                f"kinetic ({self.kinetic:g}) must not exceed static ({self.static:g}): "
                "kinetic friction above static friction is not a Stribeck law"
            )


@dataclass(frozen=True)
class TopDriveLimits:
    """The top drive's motor torque limit (N m) and setpoint ramp (rad/s^2)."""

    max_torque_nm: float = DEFAULT_MAX_TORQUE_NM
    speed_ramp_rad_s2: float = DEFAULT_SPEED_RAMP_RAD_S2

    def __post_init__(self) -> None:
        _check_fields(self)


@dataclass(frozen=True)
class Rig:
    """A drill rig's string in SI quantities (see the module doc for the mapping)."""

    name: str
    top_drive_inertia_kg_m2: float
    bit_diameter_m: float
    pipe_elements: int
    string: TubeString | LumpedString
    damping: Damping
    friction: Friction
    description: str = ""
    top_drive: TopDriveLimits = TopDriveLimits()

    def __post_init__(self) -> None:
        for name in ("name", "description"):
            if not isinstance(getattr(self, name), str):
                raise ParameterError(f"{name} must be text, got {getattr(self, name)!r}")
        for name in ("top_drive_inertia_kg_m2", "bit_diameter_m"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        elements = self.pipe_elements
        if isinstance(elements, bool) or not isinstance(elements, int) or elements < 1:
            raise ParameterError(f"pipe_elements must be an integer >= 1, got {elements!r}")
        for name, kind in (
            ("string", (TubeString, LumpedString)),
            ("damping", (Damping,)),
            ("friction", (Friction,)),
            ("top_drive", (TopDriveLimits,)),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ParameterError(f"{name} must be a {' or '.join(k.__name__ for k in kind)}")
        try:
            self.model_parameters()
            self.si_scale()
        except OverflowError:
            raise ParameterError("the derived model parameters overflow") from None
        except ParameterError as error:
            raise ParameterError(f"derived model parameter out of range: {error}") from None

    @property
    def parts(self) -> LumpedString:
        """SI inertia and stiffness of the whole drill pipe, the collar and the bit."""
        return self.string.lumped()

    @property
    def element_inertia(self) -> float:
        """Inertia of one pipe element (kg m^2)."""
        return self.parts.drill_pipe.inertia_kg_m2 / self.pipe_elements

    @property
    def element_stiffness(self) -> float:
        """Stiffness of one pipe element's link (N m/rad)."""
        return self.parts.drill_pipe.stiffness_nm_per_rad * self.pipe_elements

    @property
    def element_damping(self) -> float:
        """Damping of one pipe element's link, ``c_p`` (N m s/rad)."""
        return self.damping.drill_pipe_nms_per_rad * self.pipe_elements

    def si_scale(self) -> SIScale:
        """``J0 = I_TD``, ``c_p`` = a pipe element's link damping, ``R_b`` = bit radius."""
        return SIScale(
            table_inertia=self.top_drive_inertia_kg_m2,
            pipe_damping=self.element_damping,
            bit_radius=self.bit_diameter_m / 2.0,
        )

    def model_parameters(self) -> ModelParameters:
        """The nondimensional groups of eq. (3)-(4): ``gamma = J / J0``, ``beta = k J0 / c_p^2``,
        ``zeta = c / c_p``, ``a = a_si c_p / J0``."""
        j0 = self.top_drive_inertia_kg_m2
        c_p = self.element_damping
        n = self.pipe_elements
        parts = self.parts
        ratios = self.damping
        return ModelParameters(
            n_pipes=n,
            gamma_p=self.element_inertia / j0,
            gamma_r=parts.collar.inertia_kg_m2 / j0,
            gamma_b=parts.bit.inertia_kg_m2 / j0,
            zeta_r=ratios.collar / n,
            zeta_b=ratios.bit / n,
            zeta_rt=ratios.top_drive / n,
            zeta_rb=ratios.bit_ground / n,
            beta_p=self.element_stiffness * j0 / c_p**2,
            beta_r=parts.collar.stiffness_nm_per_rad * j0 / c_p**2,
            beta_b=parts.bit.stiffness_nm_per_rad * j0 / c_p**2,
            mu_cb=self.friction.kinetic,
            mu_sb=self.friction.static,
            friction_decay=self.friction.decay_s_per_rad * c_p / j0,
        )

    def first_natural_frequency(self, top: TopEnd = "fixed") -> float:
        """``f1`` (Hz) of the rig's chain, top fixed (stiff speed loop) or free."""
        return first_natural_frequency(self.model_parameters(), self.si_scale(), top)

    @property
    def pipe_impedance(self) -> float:
        """``zeta = sqrt(k J)`` of a pipe element (N m s/rad), the same for every ``n``."""
        return characteristic_impedance(self.model_parameters(), self.si_scale())

    def design_top_drive(
        self, controller: ControllerName, gain_overrides: dict[str, float] | None = None
    ) -> TopDrive:
        """The rig's top drive under ``controller``, gains from its string (any overridden)."""
        return design_top_drive(
            controller,
            self.model_parameters(),
            self.si_scale(),
            gain_overrides,
            self.top_drive.max_torque_nm,
            self.top_drive.speed_ramp_rad_s2,
        )
