"""The fast paths of the orbit computations (issue 15, cost that grows gently with n).

- The slip segment's variational equations (tangent vectors as the columns of one array,
  each link applied to all of them at once) against central finite differences of the
  simulator's event-located flow map (an independent integration), for n = 1 and n = 20.
- The orbit step (``ORBIT_STEP``, at most ``1 / rho`` of the slip Jacobian) against the
  2e-3 steps used before: the shooting residual, Jacobian and multipliers of a converged
  stick-slip orbit, and the stick-slip limits F2 and GR-SL.
- One OpenBLAS thread unless the user chose otherwise.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis.periodic import (
    CommandPath,
    OrbitOptions,
    StickSlipProblem,
    grazing_point,
    grazing_seed,
    orbit_continuation_options,
    slip_segment,
    stick_slip_branch,
    stick_slip_limits,
    torsional_branch,
)
from drillstring_twin.analysis.periodic.segments import ORBIT_STEP, orbit_step
from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    Stepper,
    load_rig,
    rotating_state,
)
from drillstring_twin.model import variational as var

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
EPS = 200.0
W_START = 8.0  # a slipping start, its bit slowed by friction over the compared time


def _flow_map(system: DrillString, x0: np.ndarray, duration: float, point: OperatingPoint) -> (
    np.ndarray
):
    """The reduced state after ``duration`` of the simulator's event-located flow."""
    y = np.zeros(system.state_size)
    y[: x0.size] = x0
    stepper = Stepper(system, HybridState(y, Mode.SLIP_FORWARD), max_step=1e-3)
    stepper.advance(duration, point)
    assert stepper.state.mode == Mode.SLIP_FORWARD  # no event inside: a smooth map
    return stepper.state.y[: x0.size].copy()


def _start(system: DrillString, ups: float) -> np.ndarray:
    """A slipping state off the rotation equilibrium (twists of ``ups``, speeds ``W_START``
    with a kink in the middle of the string), so every tangent direction is exercised."""
    x0 = system.reduced(rotating_state(system, W_START, ups).y).copy()
    layout = system.layout
    x0[layout.speeds + layout.n_disks // 2] += 0.5
    x0[0] *= 1.05
    return x0


@pytest.mark.parametrize("n_pipes", [1, 20])
def test_slip_sensitivities_match_finite_differences(n_pipes: int) -> None:
    system = DrillString(ModelParameters(n_pipes=n_pipes))
    ups, duration, delta = 135.0, 0.4, 1e-6
    point = OperatingPoint(ups=ups, eps=EPS)
    x0 = _start(system, ups)
    m = x0.size
    segment = slip_segment(system, x0, duration, point, var.PARAM_UPS, ORBIT_STEP)
    assert np.max(np.abs(segment.end - _flow_map(system, x0, duration, point))) < 1e-7
    numeric = np.empty((m, m))
    for j in range(m):
        step = np.zeros(m)
        step[j] = delta
        numeric[:, j] = (
            _flow_map(system, x0 + step, duration, point)
            - _flow_map(system, x0 - step, duration, point)
        ) / (2.0 * delta)
    scale = np.max(np.abs(segment.sensitivity))
    assert np.max(np.abs(segment.sensitivity - numeric)) <= 1e-6 * scale
    for code, shifted in (
        (var.PARAM_UPS, lambda d: OperatingPoint(ups=ups + d, eps=EPS)),
        (var.PARAM_EPS, lambda d: OperatingPoint(ups=ups, eps=EPS + d)),
    ):
        exact = slip_segment(system, x0, duration, point, code, ORBIT_STEP).param_sensitivity
        numeric_param = (
            _flow_map(system, x0, duration, shifted(1e-4))
            - _flow_map(system, x0, duration, shifted(-1e-4))
        ) / 2e-4
        assert np.max(np.abs(exact)) > 1e-3  # the command moves the state
        assert np.max(np.abs(exact - numeric_param)) <= 1e-6 * np.max(np.abs(exact))


def test_orbit_step_is_bounded_by_the_spectral_radius() -> None:
    paper = DrillString(ModelParameters(n_pipes=10))
    assert orbit_step(paper, ORBIT_STEP) == ORBIT_STEP  # rho = 12.2: the step holds
    assert orbit_step(paper, 1e-3) == 1e-3
    rig = load_rig(RIGS / "land_3000m.yaml")
    stiff = DrillString(rig.model_parameters())  # torque-driven, rho about 830
    radius = float(np.max(np.abs(np.linalg.eigvals(stiff.slip_matrix(0.0)))))
    assert radius > 200.0
    assert orbit_step(stiff, ORBIT_STEP) == pytest.approx(1.0 / radius, rel=1e-12)
    looped = DrillString(
        rig.model_parameters(), rig.design_top_drive("stiff_pi").speed_loop(rig.si_scale())
    )
    assert orbit_step(looped, ORBIT_STEP) == pytest.approx(looped.stable_step, rel=1e-12)


@pytest.fixture(scope="module")
def stick_slip_orbit() -> tuple[DrillString, CommandPath, np.ndarray, float]:
    """A stable stick-slip orbit of n = 10 at eps = 200, a few steps from grazing."""
    system = DrillString(ModelParameters(n_pipes=10))
    path = CommandPath("ups", EPS)
    bounds = (130.0, 165.0)
    torsional, problem = torsional_branch(system, path, bounds)
    grazing = grazing_point(torsional)
    assert grazing is not None
    branch, _ = stick_slip_branch(
        system, path, bounds, grazing_seed(grazing, problem.layout),
        options=orbit_continuation_options(bounds, max_steps=8),
    )
    point = branch.points[-1]
    assert point.stable and point.monitors["stick_time"] > 1e-3
    return system, path, point.state, point.param


def test_orbit_step_keeps_the_shooting_problem(
    stick_slip_orbit: tuple[DrillString, CommandPath, np.ndarray, float],
) -> None:
    system, path, u, p = stick_slip_orbit
    fine = StickSlipProblem(system, path, OrbitOptions(max_step=2e-3))
    coarse = StickSlipProblem(system, path)
    assert coarse.step == ORBIT_STEP
    a, b = fine.linearise(u, p), coarse.linearise(u, p)
    assert np.max(np.abs(a.residual - b.residual)) < 1e-6
    assert np.max(np.abs(a.jacobian - b.jacobian)) < 1e-6 * np.max(np.abs(a.jacobian))
    assert np.max(np.abs(a.param_derivative - b.param_derivative)) < 1e-8
    multipliers_fine = np.sort(np.abs(fine.analyse(u, p, a).spectrum))
    multipliers_coarse = np.sort(np.abs(coarse.analyse(u, p, b).spectrum))
    assert np.max(np.abs(multipliers_fine - multipliers_coarse)) < 1e-6


def test_orbit_step_keeps_f2_and_grazing() -> None:
    system = DrillString(ModelParameters(n_pipes=5))
    eps = 300.0
    bounds = (0.6 * 0.8 * eps, 1.2 * 0.8 * eps)
    fine = stick_slip_limits(system, "ups", eps, bounds, orbit_options=OrbitOptions(2e-3))
    coarse = stick_slip_limits(system, "ups", eps, bounds)
    assert fine.f2 is not None and fine.grsl is not None
    assert coarse.f2 == pytest.approx(fine.f2, rel=1e-7)
    assert coarse.grsl == pytest.approx(fine.grsl, rel=1e-7)


def _blas_threads(environment: dict[str, str]) -> str:
    code = "import drillstring_twin, os; print(os.environ['OPENBLAS_NUM_THREADS'])"
    done = subprocess.run(
        [sys.executable, "-c", code], env=environment, capture_output=True, text=True,
        check=True, timeout=60,
    )
    return done.stdout.strip()


def test_one_blas_thread_unless_the_user_chose() -> None:
    environment = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    environment["PYTHONPATH"] = str(Path(__file__).resolve().parents[1])
    assert _blas_threads(environment) == "1"
    environment["OPENBLAS_NUM_THREADS"] = "2"
    assert _blas_threads(environment) == "2"
