"""Equilibria of Section 4.1 and their bifurcations along the sweeps of Fig. 4, 6 and 7."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from drillstring_twin.model import (
    DrillString,
    Mode,
    OperatingPoint,
    ParameterError,
    drill_string,
    equilibria,
    equilibrium_branch,
    hopf_friction_slope,
    rotating_state,
    rotation_speeds,
    stable_rotation,
    sticking_state,
)

FloatArray = NDArray[np.float64]

FIG3 = OperatingPoint(ups=129.42, eps=174.72)
X_C = [12.12, 3.4, 12.12, 2.2, 12.12, 2.62, 12.12]  # Fig. 3(c)
X_BS = [0, 4.57, 0, 2.96, 0, 3.52, 0]  # Fig. 3(a)
ZRT, ZRB, MU_C, MU_S, DECAY = 2.73, 0.53, 0.45, 0.8, 0.14


def numerical_jacobian(system: DrillString, state_y: FloatArray, mode: Mode,
                       point: OperatingPoint, size: int) -> FloatArray:
    """Central differences of the vector field in the first ``size`` state components."""
    jac = np.zeros((size, size))
    for col in range(size):
        delta = 1e-6 * max(1.0, abs(state_y[col]))
        up, down = state_y.copy(), state_y.copy()
        up[col] += delta
        down[col] -= delta
        jac[:, col] = (
            system.vector_field(up, mode, point)[:size]
            - system.vector_field(down, mode, point)[:size]
        ) / (2 * delta)
    return jac


def sorted_eigenvalues(matrix: FloatArray) -> FloatArray:
    values = np.linalg.eigvals(matrix)
    return values[np.lexsort((values.imag, values.real))]


def test_fig_3_equilibria_of_the_paper() -> None:
    system = drill_string(1)
    found = equilibria(system, FIG3)
    assert [e.kind for e in found] == ["rotation", "rotation", "sticking"]
    low, high, sticking = found
    np.testing.assert_allclose(system.to_paper_state(high.state.y), X_C, rtol=5e-3)
    np.testing.assert_allclose(system.to_paper_state(sticking.state.y), X_BS, rtol=5e-3,
                               atol=0)
    assert high.speed == pytest.approx(12.12, rel=5e-3)
    assert sticking.speed == 0.0
    assert 0.0 < low.speed < high.speed
    # stability: the coexisting rotation and sticking attract, the lower rotation does not
    assert high.stable
    assert sticking.stable
    assert not low.stable
    stable = stable_rotation(system, FIG3)
    assert stable is not None
    assert stable.speed == high.speed


@pytest.mark.parametrize("n_pipes", [1, 10])
def test_equilibria_are_fixed_points_with_the_eigenvalues_of_their_mode(n_pipes: int) -> None:
    system = drill_string(n_pipes)
    point = FIG3 if n_pipes == 1 else OperatingPoint(ups=140.0, eps=190.0)
    n = system.n_disks
    for equilibrium in equilibria(system, point):
        y = equilibrium.state.y
        field = system.vector_field(y, equilibrium.state.mode, point)
        np.testing.assert_allclose(field[: 2 * n - 1], 0.0, atol=1e-10)
        if equilibrium.kind == "rotation":
            assert equilibrium.state.mode == Mode.SLIP_FORWARD
            np.testing.assert_allclose(system.speeds(y), equilibrium.speed, rtol=1e-15)
            size = 2 * n - 1
        else:
            assert equilibrium.state.mode == Mode.STICK
            # the bit is at rest with tau_r = ups, inside the break-away band
            assert system.reaction_torque(y) == pytest.approx(point.ups, rel=1e-12)
            assert abs(point.ups) <= MU_S * point.eps
            size = 2 * n - 2  # the stick flow leaves out the bit speed
        jacobian = numerical_jacobian(system, y, equilibrium.state.mode, point, size)
        np.testing.assert_allclose(
            sorted_eigenvalues(jacobian), sorted_eigenvalues(np.diag(equilibrium.eigenvalues)),
            rtol=1e-5, atol=1e-5,
        )
        assert equilibrium.stable == bool(np.max(np.linalg.eigvals(jacobian).real) < 0.0)


def test_rotation_speeds_solve_the_closed_form() -> None:
    """(zrt + zrb) w + [mcb + (msb - mcb) exp(-a w)] eps = ups, for every root."""
    system = drill_string(1)
    for point, count in [
        (OperatingPoint(129.42, 150.0), 1),  # below BEB (ups > msb eps): one rotation
        (FIG3, 2),  # between BEB and F1: two
        (OperatingPoint(129.42, 190.0), 0),  # beyond F1: none
        (OperatingPoint(0.0, 100.0), 0),
    ]:
        speeds = rotation_speeds(system, point)
        assert len(speeds) == count, point
        for w in speeds:
            left = (ZRT + ZRB) * w + (MU_C + (MU_S - MU_C) * math.exp(-DECAY * w)) * point.eps
            assert left == pytest.approx(point.ups, rel=1e-12)
    mirrored = rotation_speeds(system, OperatingPoint(-FIG3.ups, FIG3.eps))
    assert mirrored == pytest.approx([-w for w in rotation_speeds(system, FIG3)[::-1]])


def test_constructors_of_the_equilibrium_states() -> None:
    system = drill_string(10)
    k = system.chain.link_stiffness
    rotating = rotating_state(system, 10.0, 140.0)
    np.testing.assert_allclose(system.twists(rotating.y), (140.0 - ZRT * 10.0) / k, rtol=1e-15)
    np.testing.assert_allclose(system.speeds(rotating.y), 10.0)
    assert rotating_state(system, -3.0, -140.0).mode == Mode.SLIP_BACKWARD
    sticking = sticking_state(system, 140.0)
    np.testing.assert_allclose(system.twists(sticking.y), 140.0 / k, rtol=1e-15)
    assert sticking.mode == Mode.STICK
    assert not np.any(system.speeds(sticking.y))


# (n, swept parameter, fixed value, range, paper's H, F1, BEB)
PAPER_SWEEPS = [
    pytest.param(1, "eps", 129.42, (150.0, 200.0), 181.39, 183.21, 161.98, id="fig4"),
    pytest.param(10, "eps", 140.0, (160.0, 230.0), 199.32, 202.34, 175.0, id="fig6"),
    pytest.param(10, "ups", 180.0, (110.0, 160.0), 128.95, 127.25, 144.0, id="fig7"),
]


@pytest.mark.parametrize(("n_pipes", "param", "fixed", "bounds", "hopf", "fold", "beb"),
                         PAPER_SWEEPS)
def test_hopf_fold_and_beb_within_one_percent_of_the_paper(
    n_pipes: int, param: str, fixed: float, bounds: tuple[float, float],
    hopf: float, fold: float, beb: float,
) -> None:
    system = drill_string(n_pipes)
    branch = equilibrium_branch(system, param, fixed, bounds)  # type: ignore[arg-type]
    points = {p.type: p for p in branch.special_points}
    assert sorted(p.type for p in branch.special_points) == ["BEB", "F1", "H"]
    for label, paper in (("H", hopf), ("F1", fold), ("BEB", beb)):
        assert points[label].param == param
        assert points[label].value == pytest.approx(paper, rel=0.01), label
    # BEB is the line ups = msb eps exactly (MODEL_NOTES)
    beb_point = points["BEB"].point
    assert beb_point.ups == pytest.approx(MU_S * beb_point.eps, rel=1e-12)
    assert points["BEB"].speed == 0.0


@pytest.mark.parametrize(("n_pipes", "param", "fixed", "bounds", "hopf", "fold", "beb"),
                         PAPER_SWEEPS)
def test_special_points_satisfy_their_closed_forms(
    n_pipes: int, param: str, fixed: float, bounds: tuple[float, float],
    hopf: float, fold: float, beb: float,
) -> None:
    del hopf, fold, beb
    system = drill_string(n_pipes)
    branch = equilibrium_branch(system, param, fixed, bounds)  # type: ignore[arg-type]
    points = {p.type: p for p in branch.special_points}
    q_hopf = {1: 2.379, 10: 2.093}[n_pipes]
    assert hopf_friction_slope(system) == pytest.approx(q_hopf, abs=1e-3)
    for label in ("H", "F1"):
        special = points[label]
        w, point = special.speed, special.point
        # a constant rotation at the special point (at F1 a double root)
        left = (ZRT + ZRB) * w + (MU_C + (MU_S - MU_C) * math.exp(-DECAY * w)) * point.eps
        assert left == pytest.approx(point.ups, rel=1e-12)
        q = point.eps * (MU_S - MU_C) * DECAY * math.exp(-DECAY * w)
        if label == "F1":
            # the fold: d/dw of the left side of the rotation equation vanishes
            assert q == pytest.approx(ZRT + ZRB, rel=1e-9)
        else:
            assert q == pytest.approx(q_hopf, abs=1e-3)
            # a complex pair on the imaginary axis, all else in the left half plane
            state = rotating_state(system, w, point.ups)
            n = system.n_disks
            values = np.linalg.eigvals(
                numerical_jacobian(system, state.y, Mode.SLIP_FORWARD, point, 2 * n - 1)
            )
            axis = values[np.abs(values.real) < 1e-5]
            assert axis.size == 2
            assert np.all(np.abs(axis.imag) > 0.1)
            assert np.max(values[np.abs(values.real) >= 1e-5].real) < 0.0


def test_stability_changes_at_the_hopf_point() -> None:
    system = drill_string(1)
    branch = equilibrium_branch(system, "eps", FIG3.ups, (150.0, 200.0))
    hopf = next(p for p in branch.special_points if p.type == "H")
    below = stable_rotation(system, OperatingPoint(FIG3.ups, hopf.value - 0.05))
    above = stable_rotation(system, OperatingPoint(FIG3.ups, hopf.value + 0.05))
    assert below is not None
    assert above is None
    # the sampled branch flags the same: stable rows only below H on the upper branch
    rows = branch.rotation
    upper = rows[rows[:, 1] > hopf.speed + 0.5]
    assert np.all(upper[:, 2] == 1.0)
    assert np.all(upper[:, 0] < hopf.value)


def test_sweep_rejects_bad_arguments() -> None:
    system = drill_string(1)
    with pytest.raises(ParameterError, match="'eps' or 'ups'"):
        equilibrium_branch(system, "wob", 129.42, (150.0, 200.0))  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="bounds"):
        equilibrium_branch(system, "eps", 129.42, (150.0, math.nan))
    with pytest.raises(ParameterError, match="bounds"):
        equilibrium_branch(system, "eps", 129.42, (150.0, 150.0))
    with pytest.raises(ParameterError, match="fixed"):
        equilibrium_branch(system, "eps", -1.0, (150.0, 200.0))
