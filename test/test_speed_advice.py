"""The advice for a speed-driven twin (no ROS), on closed-loop maps of land_3000m with
synthetic stick-slip windows shaped as measured there (stiff_pi: F2 = 22.7 kN at 50 rpm,
no stick-slip from 90 rpm; soft_torque: none from 50 rpm; z_torque: none): regions,
margins, the least change, the controller recommendation, the rate limit and the refusal
of maps made for another twin, naming the field."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis import advice as advice_module
from drillstring_twin.analysis import speed_advice as sa
from drillstring_twin.analysis.advice import BoundaryLibrary, Command, Level
from drillstring_twin.analysis.advice_history import ChangeHistory, format_history
from drillstring_twin.analysis.provenance import Provenance
from drillstring_twin.analysis.speed_boundary_file import write_speed_boundaries
from drillstring_twin.analysis.speed_boundary_model import SpeedBoundaries, SpeedWindowSamples
from drillstring_twin.analysis.twin_inputs import (
    PipeCountTracker,
    SpeedTwin,
    published_drive_mode,
    speed_twin,
)
from drillstring_twin.model import (
    ControllerName,
    ModelParameters,
    ParameterError,
    SIScale,
    load_rig,
)
from drillstring_twin.model.top_drive import TopDrive
from drillstring_twin.nodes.simulator_settings import SimulatorSettings, default_values
from drillstring_twin.resources import config_file

LAND = load_rig(config_file("rigs", "land_3000m.yaml"))
SCALE = LAND.si_scale()
RAD_S_PER_RPM = 2.0 * math.pi / 60.0
SETPOINTS_RPM = (10.0, 30.0, 50.0, 70.0, 90.0, 110.0, 150.0, 200.0)
F2_KN: dict[str, tuple[float, ...]] = {  # NaN: no stable stick-slip at that setpoint
    "stiff_pi": (5.0, 15.0, 22.7, 35.0) + (math.nan,) * 4,
    "soft_torque": (5.0, 20.0) + (math.nan,) * 6,
    "z_torque": (math.nan,) * 8,
}
SETTINGS = sa.SpeedAdviceSettings()  # margins 0.5 rad/s and 1000 N


def rpm(value: float) -> float:
    return value * RAD_S_PER_RPM


def synthetic_map(controller: ControllerName = "stiff_pi") -> SpeedBoundaries:
    """land_3000m's closed forms under ``controller`` with the window of :data:`F2_KN`."""
    setpoints = np.array([SCALE.speed_from_si(rpm(r)) for r in SETPOINTS_RPM])
    f2 = np.array([SCALE.wob_from_si(1e3 * w) for w in F2_KN[controller]])
    status = tuple("absent" if math.isnan(v) else "ok" for v in f2)
    samples = SpeedWindowSamples(
        setpoints, f2, f2 - 1e-3, np.full(f2.size, np.nan), status, ("",) * f2.size, "synthetic"
    )
    return SpeedBoundaries(
        LAND.name, LAND.model_parameters(), SCALE, LAND.design_top_drive(controller),
        (float(setpoints[0]), float(setpoints[-1])),
        (SCALE.wob_from_si(1e3), SCALE.wob_from_si(300e3)), samples,
        Provenance.now("test", {}),
    )


def write_maps(directory: Path, controllers: tuple[ControllerName, ...] = (
    "stiff_pi", "soft_torque", "z_torque"
)) -> Path:
    """The synthetic maps as files named as shipped; returns ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    for controller in controllers:
        write_speed_boundaries(
            synthetic_map(controller), directory / f"speed_land_3000m_n20_{controller}.json"
        )
    return directory


def land_twin(controller: ControllerName = "stiff_pi") -> SpeedTwin:
    return SpeedTwin(LAND.name, LAND.model_parameters(), SCALE, LAND.design_top_drive(controller))


@pytest.fixture(scope="module")
def stiff() -> SpeedBoundaries:
    return synthetic_map("stiff_pi")


@pytest.fixture(scope="module")
def alternatives() -> dict[str, SpeedBoundaries]:
    return {c: synthetic_map(c) for c in ("soft_torque", "z_torque")}


def _assess(boundaries: SpeedBoundaries, speed_rpm: float, wob_n: float, observed: str = "unknown",
            alternatives: dict[str, SpeedBoundaries] | None = None) -> sa.SpeedAdvice:
    return sa.assess(sa.SpeedSelection(boundaries, "test"), SETTINGS,
                     sa.SpeedCommand(rpm(speed_rpm), wob_n), observed, alternatives)


def _qualifies(boundaries: SpeedBoundaries, command: sa.SpeedCommand) -> bool:
    """Monostable at the command and at the ends of the margins (independently of the code)."""
    w = SCALE.speed_from_si(command.surface_speed_rad_s)
    e = SCALE.wob_from_si(command.wob_n)
    dw = SCALE.speed_from_si(SETTINGS.margin_speed_rad_s)
    de = SCALE.wob_from_si(SETTINGS.margin_wob_n)
    return all(boundaries.monostable(*p) for p in ((w, e), (w, e + de), (w - dw, e), (w + dw, e)))


def test_the_bistable_point_is_assessed_with_margins_in_n_and_rad_s(
    stiff: SpeedBoundaries,
) -> None:
    advice = _assess(stiff, 50.0, 50e3)
    assert advice.region == "bistable_rotation_stick_slip"
    assert advice.attractors == ("constant_rotation", "stick_slip")
    assert advice.level is Level.WARN
    values = advice.key_values()
    assert float(values["margin_F2_n"]) == pytest.approx(50e3 - 22.7e3, rel=1e-9)
    assert float(values["margin_H_n"]) == pytest.approx(50e3 - 146.7e3, rel=1e-3)
    assert float(values["monostable_rotation_wob_n"]) == pytest.approx(22.7e3, rel=1e-6)
    assert float(values["monostable_margin_n"]) == pytest.approx(22.7e3 - 50e3, rel=1e-6)
    # at 50 kN the window ends where the 90 rpm sample (absent) is nearer: 80 rpm
    edge = float(values["monostable_rotation_setpoint_rad_s"])
    assert edge == pytest.approx(rpm(80.0), rel=1e-6)
    assert float(values["monostable_margin_rad_s"]) == pytest.approx(rpm(50.0) - edge, rel=1e-6)
    assert float(values["surface_speed_rpm"]) == pytest.approx(50.0)
    assert values["drive_mode"] == "speed" and values["controller"] == "stiff_pi"
    assert values["nearest_boundary"] == "F2"
    torque_keys = advice_module.unavailable("x", Command(0.0, 0.0)).key_values()
    assert set(torque_keys) <= set(values)  # the same keys (besides the curves' margins) ...
    assert values["surface_torque_nm"] == "nan"  # ... the torque's unknown
    observed = _assess(stiff, 50.0, 50e3, "stick_slip")
    assert observed.level is Level.ERROR and "stick_slip observed" in observed.message


def test_inside_monostable_rotation_it_holds(stiff: SpeedBoundaries) -> None:
    advice = _assess(stiff, 100.0, 50e3)
    assert (advice.region, advice.level) == ("monostable_rotation", Level.OK)
    assert advice.recommendation is not None
    assert advice.recommendation.action is sa.SpeedAction.HOLD
    assert advice.key_values()["recommended_surface_speed_rad_s"] == f"{rpm(100.0):.9g}"
    # the setpoint may fall to the window's edge at 80 rpm before leaving the region
    assert advice.monostable_margin_rad_s == pytest.approx(rpm(100.0) - rpm(80.0), rel=1e-6)


@pytest.mark.parametrize(("speed_rpm", "wob_n", "action"), [
    (50.0, 50e3, sa.SpeedAction.LOWER_WOB),  # -58 % WOB against +70 % speed
    (75.0, 45e3, sa.SpeedAction.RAISE_SETPOINT),  # +13 % speed against -24 % WOB
    (30.0, 14.5e3, sa.SpeedAction.RAISE_SETPOINT),  # inside, closer than the WOB margin
    (30.0, 25e3, sa.SpeedAction.LOWER_WOB),
])
def test_the_recommendation_is_the_least_relative_change(
    stiff: SpeedBoundaries, speed_rpm: float, wob_n: float, action: sa.SpeedAction
) -> None:
    command = sa.SpeedCommand(rpm(speed_rpm), wob_n)
    assert not _qualifies(stiff, command)
    rec = sa.recommend(stiff, SETTINGS, command)
    assert rec.action is action
    assert _qualifies(stiff, rec.command)
    assert rec.wob_margin_n >= SETTINGS.margin_wob_n - 1e-3
    assert abs(rec.speed_margin_rad_s) >= SETTINGS.margin_speed_rad_s - 1e-6
    speed_change = rec.command.surface_speed_rad_s - command.surface_speed_rad_s
    wob_change = rec.command.wob_n - command.wob_n
    assert (speed_change, wob_change) == (rec.speed_change_rad_s, rec.wob_change_n)
    # one command changes, by the least amount: a little less does not qualify
    if action is sa.SpeedAction.LOWER_WOB:
        assert speed_change == 0.0 and wob_change < 0.0
        assert not _qualifies(stiff, replace(rec.command, wob_n=rec.command.wob_n + 5.0))
        relative = abs(wob_change) / wob_n
    else:
        assert wob_change == 0.0 and speed_change > 0.0
        less = rec.command.surface_speed_rad_s - 1e-3
        assert not _qualifies(stiff, replace(rec.command, surface_speed_rad_s=less))
        relative = speed_change / command.surface_speed_rad_s
    # ... and the other command's least change is the larger one, relative to the command
    other = (
        _first_qualifying(stiff, [replace(command, surface_speed_rad_s=command.surface_speed_rad_s
                                          + k * 1e-2) for k in range(1, 2000)])
        if action is sa.SpeedAction.LOWER_WOB
        else _first_qualifying(stiff, [replace(command, wob_n=wob_n - 50.0 * k)
                                       for k in range(1, 1000)])
    )
    if other is not None:
        other_relative = max(
            abs(other.surface_speed_rad_s / command.surface_speed_rad_s - 1.0),
            abs(other.wob_n / wob_n - 1.0),
        )
        assert relative <= other_relative + 1e-2


def _first_qualifying(
    boundaries: SpeedBoundaries, commands: list[sa.SpeedCommand]
) -> sa.SpeedCommand | None:
    return next((c for c in commands if _qualifies(boundaries, c)), None)


def test_the_wob_recommendation_keeps_both_margins(stiff: SpeedBoundaries) -> None:
    """At 50 rpm, 50 kN: the WOB must be 1 kN below F2 there and below F2 at the setpoint
    0.5 rad/s lower (F2 falls with the setpoint)."""
    rec = sa.recommend(stiff, SETTINGS, sa.SpeedCommand(rpm(50.0), 50e3))
    w = SCALE.speed_from_si(rpm(50.0))
    f2_here = SCALE.wob_to_si(stiff.curve_wob("F2", w))
    f2_lower = SCALE.wob_to_si(stiff.curve_wob("F2", w - SCALE.speed_from_si(0.5)))
    assert f2_here == pytest.approx(22.7e3)
    assert rec.command.wob_n == pytest.approx(min(f2_here - 1000.0, f2_lower), abs=1.0)


def test_nothing_within_the_limits_is_an_error(stiff: SpeedBoundaries) -> None:
    tight = replace(SETTINGS, max_surface_speed_rad_s=rpm(60.0), min_wob_n=40e3)
    with pytest.raises(sa.AdviceError, match="no setpoint"):
        sa.recommend(stiff, tight, sa.SpeedCommand(rpm(50.0), 50e3))
    advice = sa.assess(sa.SpeedSelection(stiff, "test"), tight,
                       sa.SpeedCommand(rpm(50.0), 50e3))
    assert advice.level is Level.ERROR and advice.recommendation is None
    assert advice.region == "bistable_rotation_stick_slip"


def test_a_controller_that_alone_gives_monostable_rotation_is_recommended(
    stiff: SpeedBoundaries, alternatives: dict[str, SpeedBoundaries]
) -> None:
    advice = _assess(stiff, 50.0, 50e3, "stick_slip", alternatives)
    # both alternatives are monostable at 50 rpm, 50 kN; z_torque's WOB edge (the map's top,
    # 300 kN) is above soft_torque's (its Hopf WOB, 288 kN)
    assert advice.recommended_controller == "z_torque"
    assert advice.key_values()["recommended_controller"] == "z_torque"
    assert "switch the controller to z_torque" in advice.message
    only_soft = {"soft_torque": alternatives["soft_torque"]}
    assert sa.recommend_controller(only_soft, SETTINGS, sa.SpeedCommand(rpm(50.0), 50e3)) == (
        "soft_torque"
    )
    # at 30 rpm, 50 kN soft_torque is in stick-slip as well: no controller alone helps
    assert sa.recommend_controller(only_soft, SETTINGS, sa.SpeedCommand(rpm(30.0), 50e3)) is None
    held = _assess(stiff, 100.0, 50e3, alternatives=alternatives)
    assert held.recommended_controller is None  # nothing to change


def test_auto_apply_steps_are_rate_limited() -> None:
    current, target = sa.SpeedCommand(5.0, 50e3), sa.SpeedCommand(9.0, 20e3)
    step = sa.auto_apply_step(current, target, 0.1, 0.1, 0.2, 500.0)
    assert step == sa.SpeedCommand(pytest.approx(5.02), pytest.approx(49950.0))  # type: ignore[arg-type]
    capped = sa.auto_apply_step(current, target, 10.0, 0.1, 0.2, 500.0)  # a clock jump
    assert capped.surface_speed_rad_s == pytest.approx(5.04)
    assert sa.auto_apply_step(current, target, -1.0, 0.1, 0.2, 500.0) == current
    assert sa.auto_apply_step(current, target, 0.1, 0.1, 100.0, 1e6) == target  # no overshoot
    for rate in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ParameterError, match="speed rate limit"):
            sa.auto_apply_step(current, target, 0.1, 0.1, rate, 500.0)


def test_settings_and_commands_are_validated() -> None:
    with pytest.raises(ParameterError):
        sa.SpeedAdviceSettings(margin_speed_rad_s=-1.0)
    with pytest.raises(ParameterError, match="must be finite and not exceed"):
        sa.SpeedAdviceSettings(min_wob_n=2e5)
    for speed, wob, reason in (
        (math.nan, 1e3, "not finite"), (-1.0, 1e3, "negative"), (31.0, 1e3, "above the limit"),
        (5.0, -5.0, "WOB command -5 N is negative"), (5.0, math.inf, "not finite"),
    ):
        refusal = SETTINGS.command_refusal(speed, wob)
        assert refusal is not None and reason in refusal
    assert SETTINGS.command_refusal(5.0, 50e3) is None


# -- the maps of one rig and the twin's status -----------------------------------------------
def test_the_twin_is_read_from_what_the_simulator_publishes() -> None:
    settings = SimulatorSettings.from_values(default_values() | {
        "drive_mode": "speed", "rig": "land_3000m", "top_drive_controller": "soft_torque",
    })
    published = {k: repr(v) for k, v in settings.model_values().items()}
    published["drive_mode"] = repr("speed")
    assert published_drive_mode(published) == "speed"
    assert published_drive_mode({}) == "torque"
    twin = speed_twin(published)
    assert twin == land_twin("soft_torque")  # what the maps are keyed by
    for name, value, reason in (
        ("top_drive_kp_nms_per_rad", "'x'", "top_drive_kp_nms_per_rad: twin value"),
        ("top_drive_controller", "'pid'", "controller must be one of"),
        ("n_pipes", "20.5", "n_pipes must be an integer"),
        ("rig", "3", "rig: twin value"),
    ):
        with pytest.raises(ParameterError, match=reason):
            speed_twin(published | {name: value})
    with pytest.raises(ParameterError, match="table_inertia: not published"):
        speed_twin({k: v for k, v in published.items() if k != "table_inertia"})
    torque = SimulatorSettings.from_values(default_values())
    assert "rig" not in torque.model_values()  # torque mode publishes what it did


def test_the_library_picks_the_twin_s_map_and_its_alternatives(tmp_path: Path) -> None:
    library = sa.SpeedBoundaryLibrary(write_maps(tmp_path / "maps"))
    assert library.problems == []
    selection = library.select(land_twin("soft_torque"))
    assert selection.boundaries.controller == "soft_torque"
    assert selection.source.endswith("speed_land_3000m_n20_soft_torque.json")
    assert set(library.alternatives(land_twin("stiff_pi"))) == {"soft_torque", "z_torque"}


def _refusal(library: sa.SpeedBoundaryLibrary, twin: SpeedTwin) -> str:
    with pytest.raises(sa.AdviceError) as caught:
        library.select(twin)
    return str(caught.value)


def test_maps_made_for_another_twin_are_refused_naming_the_field(tmp_path: Path) -> None:
    directory = write_maps(tmp_path / "maps", ("stiff_pi",))
    file = directory / "speed_land_3000m_n20_stiff_pi.json"
    single = sa.SpeedBoundaryLibrary(file)
    twin = land_twin()
    top = twin.top_drive
    gains = replace(top.gains, kp_nms_per_rad=2.0 * top.gains.kp_nms_per_rad)
    stiffer = TopDrive(top.controller, gains, top.max_torque_nm, top.speed_ramp_rad_s2)
    cases = [
        (replace(twin, top_drive=land_twin("soft_torque").top_drive), "top_drive.controller"),
        (replace(twin, top_drive=stiffer), "top_drive.gains.kp_nms_per_rad"),
        (replace(twin, top_drive=replace(top, max_torque_nm=30e3)), "top_drive.max_torque_nm"),
        (replace(twin, rig_name="offshore"), "rig.name"),
        (replace(twin, params=twin.params.with_pipes(10)), "n_pipes"),
        (replace(twin, scale=SIScale(3000.0, SCALE.pipe_damping, SCALE.bit_radius)),
         "si_scale.table_inertia"),
    ]
    for other, field in cases:
        assert f"made for {field}" in _refusal(single, other), field
    # in a directory the map of the twin's rig, n and controller is the one checked
    library = sa.SpeedBoundaryLibrary(directory)
    refusal = _refusal(library, replace(twin, top_drive=stiffer))
    assert "made for top_drive.gains.kp_nms_per_rad" in refusal
    missing = _refusal(library, replace(twin, top_drive=land_twin("z_torque").top_drive))
    assert "top_drive.controller 'z_torque'" in missing and "n = 20, stiff_pi" in missing
    # torque-driven files are skipped in a directory, refused naming drive_mode as a file
    torque_file = config_file("boundaries", "boundaries_n1.json")
    (directory / "boundaries_n1.json").write_text(torque_file.read_text())
    assert sa.SpeedBoundaryLibrary(directory).problems == []
    refused = sa.SpeedBoundaryLibrary(torque_file).problems
    assert len(refused) == 1 and "drive_mode" in refused[0]
    (directory / "broken.json").write_text("{")
    assert "not valid JSON" in sa.SpeedBoundaryLibrary(directory).problems[0]


def test_advise_says_what_is_missing(tmp_path: Path) -> None:
    library = sa.SpeedBoundaryLibrary(write_maps(tmp_path / "maps", ("stiff_pi",)))
    pipes = PipeCountTracker()
    command = sa.SpeedCommand(rpm(50.0), 50e3)
    waiting = sa.advise(library, None, None, pipes, SETTINGS, command)
    assert waiting.level is Level.STALE and "waiting" in waiting.message
    no_rig = sa.advise(library, replace(land_twin(), rig_name=""), None, pipes, SETTINGS, command)
    assert no_rig.level is Level.ERROR and "the twin is driven by 'speed'" in no_rig.message
    advice = sa.advise(library, land_twin(), None, pipes, SETTINGS, command, "stick_slip")
    assert advice.level is Level.ERROR and advice.recommendation is not None
    assert advice.recommendation.action is sa.SpeedAction.LOWER_WOB
    assert advice.n_pipes == 20
    pipes.observe(["rotary_table", "pipe_1", "collar", "bit"])
    other = sa.advise(library, land_twin(), None, pipes, SETTINGS, command)
    assert other.level is Level.ERROR and "n_pipes: the joint_states names have 1" in other.message
    assert other.recommendation is None
    history = sa.history_view(advice)
    assert (history.level, history.region, history.command.wob_n) == (
        advice.level, advice.region, 50e3
    )
    changes = ChangeHistory(10)  # the exit summary names the setpoint, not a torque
    assert changes.observe(history, 12.5, advice.command.surface_speed_rad_s)
    text = format_history(changes, "advisor")
    assert f"speed {advice.command.surface_speed_rad_s * 60 / (2 * math.pi):7.1f} rpm" in text
    assert "nan" not in text
    (entry,) = changes.record()["changes"]  # type: ignore[misc]
    assert entry["surface_torque_nm"] is None
    assert entry["surface_speed_rad_s"] == advice.command.surface_speed_rad_s
    json.dumps(changes.record(), allow_nan=False)  # valid JSON (NaN is not)


def test_the_torque_library_skips_the_speed_maps_of_a_directory(tmp_path: Path) -> None:
    """Shipped side by side with the torque files, the closed-loop maps are no problem of
    the torque-driven advice (a speed map named as the file to use still is)."""
    directory = write_maps(tmp_path / "boundaries", ("stiff_pi",))
    torque_file = config_file("boundaries", "boundaries_n1.json")
    (directory / torque_file.name).write_text(torque_file.read_text())
    library = BoundaryLibrary(directory, ModelParameters())
    assert library.problems == [] and library.pipe_counts == [1]
    single = BoundaryLibrary(directory / "speed_land_3000m_n20_stiff_pi.json", ModelParameters())
    assert len(single.problems) == 1 and "speed-driven" in single.problems[0]
