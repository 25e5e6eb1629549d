"""Bifurcation diagrams of the closed loop: the paper's rig (n = 1) under the stiff PI loop.

Truths used: the closed-form Hopf curve of the held rotation (eps_H(Omega) and its inverse),
the held rotation's eigenvalues, simulation of the orbits the diagram reports (closure of the
torsional orbit at the Hopf setpoint; stick-slip kept on the stable side of the fold F2 and
lost beyond it), and the SI scale of the rig for the command's JSON.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis.periodic import (
    OrbitError,
    SpeedPath,
    StickSlipProblem,
    TorsionalProblem,
    held_hopf_seed,
    held_hopf_value,
    hopf_setpoint,
)
from drillstring_twin.analysis.periodic.segments import kernel_state
from drillstring_twin.analysis.speed_bifurcation import (
    SpeedBifurcationDiagram,
    _held_equilibria,
    _motor_limits,
    speed_bifurcation_diagram,
)
from drillstring_twin.cli import main
from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    Rig,
    SIScale,
    SpeedPoint,
    Stepper,
    TopDrive,
    load_rig,
    simulate,
)
from drillstring_twin.model.speed_equilibria import held_rotation, hopf_wob, motor_limit_wob

RIGS = Path(__file__).resolve().parents[1] / "config" / "rigs"
RPM = 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def rig() -> Rig:
    return load_rig(RIGS / "paper.yaml")


@pytest.fixture(scope="module")
def scale(rig: Rig) -> SIScale:
    return rig.si_scale()


def _string(rig: Rig, max_torque_nm: float | None = None) -> DrillString:
    top = rig.design_top_drive("stiff_pi")
    if max_torque_nm is not None:
        top = TopDrive(top.controller, top.gains, max_torque_nm, top.speed_ramp_rad_s2)
    return DrillString(rig.model_parameters(), top.speed_loop(rig.si_scale()))


@pytest.fixture(scope="module")
def system(rig: Rig) -> DrillString:
    return _string(rig)


# -- the Hopf setpoint ---------------------------------------------------------------------
def test_hopf_setpoint_inverts_the_hopf_wob(system: DrillString, scale: SIScale) -> None:
    for kilonewton in (12.0, 20.0, 50.0):
        eps = scale.wob_from_si(kilonewton * 1e3)
        setpoint = hopf_setpoint(system, eps)
        assert setpoint > 0.0
        assert hopf_wob(system, setpoint) == pytest.approx(eps, rel=1e-12)
        assert held_hopf_value(system, SpeedPath("setpoint", eps)) == setpoint
        # the held rotation is unstable just below the Hopf setpoint, stable just above
        below = held_rotation(system, SpeedPoint(0.999 * setpoint, eps))
        above = held_rotation(system, SpeedPoint(1.001 * setpoint, eps))
        assert not below.stable and above.stable


def test_no_hopf_setpoint_is_refused_with_the_reason(rig: Rig, system: DrillString) -> None:
    tiny = 0.5 * hopf_wob(system, 0.0)  # the held rotation is stable at every setpoint
    with pytest.raises(OrbitError, match="stable at every setpoint"):
        hopf_setpoint(system, tiny)
    flat = DrillString(
        ModelParameters(n_pipes=1, mu_cb=0.8, mu_sb=0.8), system.loop
    )  # no friction weakening
    with pytest.raises(OrbitError, match="no friction weakening"):
        hopf_setpoint(flat, 100.0)
    with pytest.raises(OrbitError, match="no friction weakening"):
        held_hopf_seed(flat, SpeedPath("eps", 10.0))
    # a motor too weak to hold the rotation at the Hopf point
    eps = rig.si_scale().wob_from_si(50e3)
    weak = _string(rig, 1000.0)
    assert motor_limit_wob(weak, hopf_setpoint(weak, eps)) < eps
    for path in (SpeedPath("setpoint", eps), SpeedPath("eps", hopf_setpoint(weak, eps))):
        with pytest.raises(OrbitError, match="motor cannot hold"):
            held_hopf_seed(weak, path)


def test_torsional_orbit_born_at_the_hopf_setpoint_closes_in_simulation(
    system: DrillString, scale: SIScale
) -> None:
    path = SpeedPath("setpoint", scale.wob_from_si(20e3))
    omega_h = hopf_setpoint(system, path.fixed)
    seed = held_hopf_seed(system, path)
    # subcritical: the small orbit lives where the held rotation is stable (above Omega_H)
    assert omega_h < seed.p < 1.01 * omega_h
    orbit = TorsionalProblem(system, path).orbit(seed.u, seed.p)
    point = orbit.point
    assert isinstance(point, SpeedPoint) and point.setpoint == seed.p
    x0 = orbit.section_state
    stepper = Stepper(system, HybridState(kernel_state(system, x0, point), Mode.SLIP_FORWARD))
    assert stepper.advance(orbit.period, point) == []  # slip throughout
    assert np.max(np.abs(system.reduced(stepper.state.y) - x0)) < 1e-9
    assert not orbit.stable and abs(orbit.multipliers[0]) > 1.0
    # its mean bit speed is the setpoint: the loop's integral returns over a period
    assert orbit.measure == pytest.approx(point.setpoint, rel=1e-9)


def test_a_weak_motor_ends_the_held_rotation_and_holds_the_string_stuck(
    rig: Rig, scale: SIScale
) -> None:
    """A 1000 N m motor at 10 rpm, 3-9 kN (H at 9.7 kN): the held rotation up to the motor
    limit ML (5.2 kN), the stuck string from BEB (max torque = mu_sb eps, 8.0 kN) on; in
    between the saturated motor turns the string below its setpoint (the equilibria of the
    diagram only: the cycles' search would simulate a dozen runs)."""
    weak = _string(rig, 1000.0)
    path = SpeedPath("eps", scale.speed_from_si(10.0 * RPM))
    window = (scale.wob_from_si(3e3), scale.wob_from_si(9e3))
    diagram = SpeedBifurcationDiagram(1, "eps", path.fixed, window, scale=scale)
    unheld = _held_equilibria(weak, path, window, diagram)
    marks = {p.type: p.value for p in diagram.points}
    loop = weak.loop
    assert loop is not None
    assert marks["ML"] == motor_limit_wob(weak, path.fixed)
    assert marks["BEB"] == pytest.approx(loop.max_torque / weak.params.mu_sb, rel=1e-12)
    assert window[0] < marks["ML"] < marks["BEB"] < window[1]
    assert "H" not in marks
    rotation, sticking = diagram.branches[:2]
    assert rotation.param.max() <= marks["ML"] < rotation.param.max() + 0.01 * window[1]
    assert sticking.param.min() >= marks["BEB"] and sticking.param.size > 0
    assert np.all(sticking.measure == 0.0)
    assert min(unheld) > rotation.param.max()  # no stable held rotation beyond ML
    assert any("motor cannot hold" in m for m in diagram.messages)  # H (9.7 kN) is beyond ML


def test_motor_limit_along_the_setpoint_is_where_the_motor_limit_wob_is_the_wob(
    rig: Rig, scale: SIScale
) -> None:
    """1000 N m at 4 kN: the damping's share of the motor torque grows with the setpoint,
    so the held rotation ends at one setpoint, found on the sampled range and refined."""
    weak = _string(rig, 1000.0)
    eps = scale.wob_from_si(4e3)
    path = SpeedPath("setpoint", eps)
    window = (scale.speed_from_si(1.0 * RPM), scale.speed_from_si(40.0 * RPM))
    limits = _motor_limits(weak, path, window)
    assert len(limits) == 1 and window[0] < limits[0] < window[1]
    assert motor_limit_wob(weak, limits[0]) == pytest.approx(eps, rel=1e-9)
    assert motor_limit_wob(weak, 0.99 * limits[0]) > eps > motor_limit_wob(weak, 1.01 * limits[0])


# -- the diagram along the WOB, around the fold F2 ---------------------------------------------
@pytest.fixture(scope="module")
def fold_diagram(system: DrillString, scale: SIScale) -> SpeedBifurcationDiagram:
    """30 rpm, 25.5-28 kN: no Hopf point in range (58.5 kN), so the stick-slip cycles start
    from simulation (from the wound-up string: from rest the string rotates here) and are
    continued both ways, down through the fold F2 to grazing."""
    path = SpeedPath("eps", scale.speed_from_si(30.0 * RPM))
    window = (scale.wob_from_si(25.5e3), scale.wob_from_si(28e3))
    return speed_bifurcation_diagram(system, path, window, scale, rig="paper")


def test_fold_diagram_has_the_held_rotation_and_stick_slip(
    fold_diagram: SpeedBifurcationDiagram, scale: SIScale
) -> None:
    rotation = fold_diagram.branches[0]
    assert rotation.name == "rotation" and rotation.stable.all()  # below H, within the motor
    assert np.array_equal(rotation.measure, np.full(rotation.param.size, fold_diagram.fixed))
    types = {p.type for p in fold_diagram.points}
    assert "H" not in types and {"F2", "GR-SL"} <= types
    names = [b.name for b in fold_diagram.branches]
    assert "torsional" not in names and {"stick_slip", "stick_slip_2"} <= set(names)
    assert any("outside the range" in m for m in fold_diagram.messages)
    for branch in fold_diagram.branches[2:]:
        # the loop's integral holds the mean bit speed at the setpoint (near grazing the
        # motor saturates briefly in slip, and the mean rises by less than 0.1 %)
        assert branch.measure == pytest.approx(fold_diagram.fixed, rel=1e-3)
        assert branch.peak is not None and np.all(branch.peak > 1.5 * fold_diagram.fixed)
    # the fold where the stable stick-slip ends, just above grazing
    f2 = fold_diagram.point_values("F2")[0]
    assert 26.1e3 < scale.wob_to_si(f2) < 26.4e3


def test_f2_is_where_simulated_stick_slip_ends(
    system: DrillString, fold_diagram: SpeedBifurcationDiagram
) -> None:
    """From the orbit at F2, simulated at F2 + delta (the side of its stable cycles) the
    string keeps stick-slipping; at F2 - delta from the same start it rotates."""
    fold = next(p for p in fold_diagram.points if p.type == "F2")
    branch = fold_diagram.continuation_branches[fold.branch]
    special = next(s for s in branch.special_points if s.value == fold.value)
    k = special.index
    before = branch.points[k - 1]
    assert before.stable and not branch.points[k + 1].stable
    side = math.copysign(1.0, before.param - fold.value)
    path = SpeedPath("eps", fold_diagram.fixed)
    orbit = StickSlipProblem(system, path).orbit(special.state, special.value)
    delta = 0.005 * fold.value
    for shift, sticks in ((side * delta, True), (-side * delta, False)):
        point = path.point(fold.value + shift)
        run = simulate(system, orbit.hybrid_state(system), point, 40.0 * orbit.period, 0.05)
        late = run.bit_speed[run.t > 30.0 * orbit.period]
        if sticks:
            assert float(np.mean(late == 0.0)) > 0.05
        else:
            assert float(np.min(late)) > 0.9 * point.setpoint  # held near the setpoint


# -- the command ------------------------------------------------------------------------------
def _bifurcation(
    arguments: list[str], capsys: pytest.CaptureFixture[str]
) -> tuple[int, str, str]:
    code = main(["bifurcation", "--drive", "speed", "--rig", "paper", "--quiet", *arguments])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_command_along_the_setpoint_writes_si_json_and_a_plot(
    system: DrillString, scale: SIScale, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """20 kN, 1.85-1.95 rad/s: the Hopf setpoint (1.893 rad/s) is in range."""
    plot = tmp_path / "speed.png"
    code, out, err = _bifurcation(
        ["--controller", "stiff_pi", "--vary", "speed", "--fixed", "20000", "--range", "1.85",
         "1.95", "--json", "-", "--plot", str(plot)], capsys,
    )
    assert code == 0, err
    document = json.loads(out)  # standard output is only the JSON document
    assert document["drive"] == "speed" and document["controller"] == "stiff_pi"
    assert document["rig"] == "paper" and document["vary"] == "setpoint"
    assert document["fixed_si"] == {"wob_n": pytest.approx(20000.0, rel=1e-12)}
    assert document["range_si"] == pytest.approx([1.85, 1.95], rel=1e-12)
    assert document["units"]["param_si"] == "rad/s"
    eps = scale.wob_from_si(20000.0)
    assert document["eps"] == pytest.approx(eps, rel=1e-12)
    hopf = next(p for p in document["points"] if p["type"] == "H")
    assert hopf["value"] == pytest.approx(hopf_setpoint(system, eps), rel=1e-12)
    assert hopf["param_si"] == pytest.approx(scale.speed_to_si(hopf["value"]), rel=1e-12)
    assert hopf["param_rpm"] == pytest.approx(hopf["param_si"] * 60.0 / (2.0 * math.pi))
    assert hopf["measure_rpm"] == pytest.approx(hopf["param_rpm"])  # held at the setpoint
    names = [b["name"] for b in document["branches"]]
    assert names[:3] == ["rotation", "sticking", "torsional"] and "stick_slip" in names
    rotation = document["branches"][0]["points"]
    for entry in rotation:
        assert entry["stable"] == (entry["param"] > hopf["value"])
        assert entry["peak_rpm"] == pytest.approx(entry["param_rpm"])
    torsional = document["branches"][2]["points"]
    assert torsional[0]["param"] == pytest.approx(hopf["value"], rel=1e-2)
    assert not any(entry["stable"] for entry in torsional)  # subcritical
    assert all(entry["peak_rpm"] > entry["param_rpm"] for entry in torsional)
    assert plot.stat().st_size > 10_000
    assert "  H      setpoint" in err  # the summary goes to standard error


def test_command_along_the_wob_converts_units(
    scale: SIScale, capsys: pytest.CaptureFixture[str]
) -> None:
    """20 rpm (2.0944 rad/s), 1-10 kN: the held rotation only (H at 23.8 kN)."""
    code, out, _ = _bifurcation(
        ["--vary", "wob", "--fixed", "2.0944", "--range", "1000", "10000", "--json", "-"], capsys
    )
    assert code == 0
    document = json.loads(out)
    assert document["vary"] == "eps" and document["units"]["param_si"] == "N"
    assert document["fixed_si"]["setpoint_rad_s"] == pytest.approx(2.0944, rel=1e-12)
    assert document["range"] == pytest.approx(
        [scale.wob_from_si(1000.0), scale.wob_from_si(10000.0)], rel=1e-12)
    rotation = document["branches"][0]["points"]
    assert all(entry["stable"] for entry in rotation)
    assert rotation[0]["param_si"] == pytest.approx(1000.0, rel=1e-12)
    assert rotation[-1]["measure_rpm"] == pytest.approx(2.0944 * 60.0 / (2.0 * math.pi))
    assert [p["type"] for p in document["points"]] == []
    assert any("no stick-slip cycle found" in m for m in document["messages"])


@pytest.mark.parametrize(
    ("arguments", "flag"),
    [
        (["--vary", "eps", "--fixed", "2", "--range", "1", "2"], "--vary"),
        (["--vary", "wob", "--fixed", "nan", "--range", "1", "2"], "--fixed"),
        (["--vary", "wob", "--fixed", "-2", "--range", "1", "2"], "--fixed"),
        (["--vary", "wob", "--fixed", "2", "--range", "5", "5"], "--range"),
        (["--vary", "wob", "--fixed", "2", "--range", "-1", "5"], "--range"),
        (["--vary", "wob", "--fixed", "2", "--range", "1", "5", "--gain", "kp=1"], "--gain"),
        (["--vary", "wob", "--fixed", "2", "--range", "1", "5", "--gain",
          "kp_nms_per_rad=-1"], "--gain"),
        (["--vary", "wob", "--fixed", "2", "--range", "1", "5", "--controller", "pid"],
         "--controller"),
        (["--vary", "wob", "--fixed", "2", "--range", "1", "5", "--rig", "no_such_rig"],
         "--rig"),
    ],
)
def test_bad_speed_arguments_exit_2_naming_the_flag(
    arguments: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _bifurcation(arguments, capsys)
    assert code == 2 and out == ""
    assert flag in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("arguments", "flag"),
    [
        (["--vary", "wob", "--fixed", "2", "--range", "1", "2"], "--vary"),
        (["--vary", "eps", "--fixed", "129", "--range", "150", "160", "--rig", "paper"], "--rig"),
        (["--vary", "eps", "--fixed", "129", "--range", "150", "160", "--controller",
          "stiff_pi"], "--controller"),
    ],
)
def test_speed_flags_are_refused_in_torque_mode(
    arguments: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["bifurcation", "--quiet", *arguments])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    assert flag in captured.err and "Traceback" not in captured.err
