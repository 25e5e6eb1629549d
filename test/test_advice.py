"""The advice logic (no ROS): the truth check against the model, margins, recommendation,
levels, command validation, and the boundary library (interpolation, bad files)."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from drillstring_twin.analysis.advice import (
    Action,
    AdviceError,
    AdviceSettings,
    BoundaryLibrary,
    Command,
    Level,
    Selection,
    advise,
    assess,
    auto_apply_step,
    curve_margins,
    rate_limited,
    recommend,
    twin_model_check,
)
from drillstring_twin.analysis.advice_history import ChangeHistory, format_history
from drillstring_twin.analysis.basins import (
    BASIN_LABELS,
    UNRESOLVED,
    BasinSettings,
    classify_batch,
    default_slice,
)
from drillstring_twin.analysis.boundaries import (
    BoundaryOptions,
    StickSlipSamples,
    StickSlipTask,
    compute_boundaries,
    interpolation_error,
    stick_slip_samples,
)
from drillstring_twin.analysis.boundary_file import write_boundaries
from drillstring_twin.analysis.families import stick_slip_families
from drillstring_twin.analysis.family_windows import family_windows
from drillstring_twin.analysis.twin_inputs import (
    UNKNOWN_TWIN_MODEL,
    PipeCountTracker,
    check_twin_model,
    model_values,
)
from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    SIScale,
    disk_names,
    rotating_state,
    stable_rotation,
    sticking_state,
)
from drillstring_twin.model.equilibria import sticking_exists
from drillstring_twin.model.pipes import DiskNamesError, pipe_count
from drillstring_twin.nodes.simulator_settings import SimulatorSettings, default_values

SCALE = SIScale()
SETTINGS = AdviceSettings()
FIG4_UPS = 129.42
FIG4_TORQUE_NM = SCALE.torque_to_si(FIG4_UPS)  # 3191.2 N m
STICK_SLIP_POINT = Command(FIG4_TORQUE_NM, SCALE.wob_to_si(174.72))  # Fig. 3: tristable


@pytest.fixture(scope="module")
def shipped(repo_root: Path) -> BoundaryLibrary:
    """The boundary files the package ships (the advisor's default)."""
    library = BoundaryLibrary(repo_root / "config" / "boundaries", ModelParameters())
    assert library.problems == []
    return library


def _command(eps: float, ups: float) -> Command:
    return Command(SCALE.torque_to_si(ups), SCALE.wob_to_si(eps))


# -- truth check: the advisor's attractors are those the model reaches -------------------
def reached_attractors(n_pipes: int, eps: float, ups: float) -> set[str]:
    """Attractors the model reaches from a spread of initial conditions (the 6 x 4 slice
    grid of the basins, Fig. 5) plus slightly perturbed stable equilibria."""
    system = DrillString(ModelParameters(n_pipes=n_pipes))
    point = OperatingPoint(ups=ups, eps=eps)
    states, modes = default_slice(system, point, (6, 4)).initial_states(system, point)
    extra: list[HybridState] = []
    rotation = stable_rotation(system, point)
    if rotation is not None:
        state = rotating_state(system, rotation.speed, ups)
        speeds = system.speeds(state.y).copy() * 1.005
        extra.append(HybridState(system.make_state(system.twists(state.y).copy(), speeds),
                                 Mode.SLIP_FORWARD))
    if sticking_exists(system, point):
        state = sticking_state(system, ups)
        twists = system.twists(state.y).copy() * 0.998
        extra.append(HybridState(system.make_state(twists, np.zeros(system.n_disks)),
                                 Mode.STICK))
    rows = np.vstack([states, *(s.y[None, :] for s in extra)])
    row_modes = np.concatenate([modes, np.array([int(s.mode) for s in extra], dtype=np.int64)])
    outcome = classify_batch(system, point, rows, row_modes, BasinSettings())
    labels = {BASIN_LABELS[int(code)] for code in outcome.codes}
    return labels - {UNRESOLVED}


FIG4_SWEEP = (  # eps at ups = 129.42, one point inside each region of Fig. 4
    (155.0, "monostable_rotation", Level.OK),
    (163.5, "bistable_rotation_sticking", Level.WARN),
    (170.0, "tristable", Level.WARN),
    (177.0, "tristable", Level.WARN),
    (182.7, "bistable_stick_slip_sticking", Level.ERROR),  # rotation impossible
    (187.0, "monostable_sticking", Level.ERROR),
)


@pytest.mark.parametrize(("eps", "region", "level"), FIG4_SWEEP)
def test_fig4_sweep_attractors_equal_what_the_model_reaches(
    shipped: BoundaryLibrary, eps: float, region: str, level: Level
) -> None:
    advice = assess(shipped.select(1), SCALE, SETTINGS, _command(eps, FIG4_UPS))
    assert advice.region == region
    assert advice.level is level
    assert set(advice.attractors) == reached_attractors(1, eps, FIG4_UPS)


@pytest.mark.parametrize(("eps", "ups"), [(235.0, 168.0), (300.0, 215.0), (368.0, 246.0)])
def test_paper_points_p1_p3_are_tristable_as_the_model_says(
    shipped: BoundaryLibrary, eps: float, ups: float
) -> None:
    advice = assess(shipped.select(10), SCALE, SETTINGS, _command(eps, ups), "constant_rotation")
    assert advice.region == "tristable"
    assert advice.level is Level.WARN
    assert advice.attractors == ("constant_rotation", "stick_slip", "bit_sticking")
    assert set(advice.attractors) == reached_attractors(10, eps, ups)


# -- every stable stick-slip family (issue 15) ------------------------------------------
def test_at_p3_the_advisor_reports_a_whole_string_family_the_census_finds(
    shipped: BoundaryLibrary,
) -> None:
    """A whole-string (period about 7) family that simulation finds at P3 is in the
    advisory with its window and period, beside the period-1 family (index 0). The file's
    census is a lower bound; it has both whole-string families these 12 starts reach, of
    periods 7.2812 and 7.2886 (README)."""
    boundaries = shipped.select(10).boundaries
    advice = assess(shipped.select(10), SCALE, SETTINGS, _command(368.0, 246.0))
    values = advice.key_values()
    indices = [int(i) for i in values["stick_slip_families"].split(",")]
    periods = [float(p) for p in values["stick_slip_period_s"].split(",")]
    assert indices[0] == 0 and len(indices) == len(periods) >= 3
    assert "stick-slip cycles coexist" in advice.message
    system = DrillString(ModelParameters(n_pipes=10))
    census = stick_slip_families(system, OperatingPoint(ups=246.0, eps=368.0), 12)
    windows = family_windows(system, census, "ups", (200.0, 300.0))
    assert boundaries.families is not None
    matched = []
    for found in windows:
        if found.window is None or found.cycle.period < 5.0:
            continue
        for index in indices[1:]:
            band = boundaries.families.band_window(index, 368.0)
            assert band is not None
            if abs(band[0] - found.window.low.value) < 1e-3 * band[0] and (
                abs(band[1] - found.window.high.value) < 1e-3 * band[1]
            ):
                matched.append(index)
                seconds = SCALE.time_to_si(found.cycle.period)
                assert periods[indices.index(index)] == pytest.approx(seconds, rel=0.01)
    assert len(set(matched)) >= 2


def test_the_advisory_has_the_margins_to_every_band_and_they_agree_with_its_families(
    shipped: BoundaryLibrary,
) -> None:
    """At P3 (n = 10) band k is listed exactly where its born margin is positive and its
    dies margin negative, and the margins are the band's ends in N m."""
    boundaries = shipped.select(10).boundaries
    assert boundaries.families is not None
    eps, ups = 368.0, 246.0
    values = assess(shipped.select(10), SCALE, SETTINGS, _command(eps, ups)).key_values()
    listed = {int(i) for i in values["stick_slip_families"].split(",")} - {0}
    inside = set()
    for k in range(1, len(boundaries.families.bands) + 1):
        born, dies = float(values[f"margin_family{k}_born_nm"]), float(
            values[f"margin_family{k}_dies_nm"])
        window = boundaries.families.band_window(k, eps)
        if window is None:
            assert math.isnan(born) and math.isnan(dies)
            continue
        assert born == pytest.approx(SCALE.torque_to_si(ups - window[0]), rel=1e-8)
        assert dies == pytest.approx(SCALE.torque_to_si(ups - window[1]), rel=1e-8)
        if born > 0.0 > dies:
            inside.add(k)
    assert inside == listed and listed


def test_below_f2_a_family_band_is_stick_slip_that_simulation_reaches(
    shipped: BoundaryLibrary,
) -> None:
    """Where a whole-string band reaches below the period-1 window, the advisor counts
    stick-slip (the old boundaries did not), and a census there settles on that family."""
    boundaries = shipped.select(10).boundaries
    families, samples = boundaries.families, boundaries.stick_slip
    assert families is not None and samples is not None
    below = [
        (float(eps), k, float(born), min(float(dies), float(f2)), float(period))
        for k, band in enumerate(families.bands, start=1)
        for eps, born, dies, f2, period in zip(
            families.eps, band.born, band.dies, samples.f2, band.period, strict=True
        )
        if born < f2 - 1.0
    ]
    assert below
    eps, k, born, top, period = below[len(below) // 2]
    ups = 0.5 * (born + top)  # inside band k, below the period-1 window
    advice = assess(shipped.select(10), SCALE, SETTINGS, _command(eps, ups))
    assert "stick_slip" in advice.attractors
    listed = advice.key_values()["stick_slip_families"].split(",")
    assert str(k) in listed and "0" not in listed
    system = DrillString(ModelParameters(n_pipes=10))
    census = stick_slip_families(system, OperatingPoint(ups=ups, eps=eps), 32)
    assert any(abs(f.period - period) < 0.01 * period for f in census.families), (
        eps, ups, period, [f.period for f in census.families])


# -- margins -----------------------------------------------------------------------------
def test_margins_agree_with_the_boundaries_and_have_their_signs(shipped: BoundaryLibrary) -> None:
    boundaries = shipped.select(1).boundaries
    eps, ups = 174.72, FIG4_UPS
    fast = {m.curve: m for m in curve_margins(boundaries, SCALE, eps, ups)}
    assert set(fast) == {"H", "F1", "BEB", "F2", "GR-SL"}
    for name, margin in fast.items():  # in SI, the curve's own value at eps and its crossing
        curve_ups = boundaries.curve_torque(name, eps)
        assert margin.torque_nm == pytest.approx(SCALE.torque_to_si(ups - curve_ups), abs=1e-6)
        crossing = eps - SCALE.wob_from_si(margin.wob_n)
        assert boundaries.curve_torque(name, crossing) == pytest.approx(ups, abs=0.05)
    beb = fast["BEB"]  # below the BEB line (sticking possible): negative torque margin
    assert beb.torque_nm == pytest.approx(FIG4_TORQUE_NM - SCALE.torque_to_si(0.8 * eps))
    assert beb.torque_nm < 0.0 < beb.wob_n
    assert beb.wob_n == pytest.approx(SCALE.wob_to_si(eps - ups / 0.8))


# -- recommendation ----------------------------------------------------------------------
def _margins_hold(library: BoundaryLibrary, command: Command, settings: AdviceSettings) -> bool:
    advice = assess(library.select(1), SCALE, settings, command)
    return (
        advice.region == "monostable_rotation"
        and advice.monostable_margin_nm >= settings.margin_torque_nm - 1e-6
        and advice.monostable_margin_n >= settings.margin_wob_n - 1e-3
    )


def test_stick_slip_point_raises_the_torque_only_and_by_the_least_amount(
    shipped: BoundaryLibrary,
) -> None:
    advice = assess(shipped.select(1), SCALE, SETTINGS, STICK_SLIP_POINT, "stick_slip")
    assert advice.region == "tristable" and advice.level is Level.ERROR
    rec = advice.recommendation
    assert rec is not None and rec.action is Action.RAISE_TORQUE
    assert rec.command.wob_n == STICK_SLIP_POINT.wob_n and rec.wob_change_n == 0.0
    assert rec.torque_change_nm > 0.0
    assert rec.torque_margin_nm >= SETTINGS.margin_torque_nm - 1e-6
    assert rec.wob_margin_n >= SETTINGS.margin_wob_n - 1e-3
    assert _margins_hold(shipped, rec.command, SETTINGS)
    less = replace(rec.command, surface_torque_nm=rec.command.surface_torque_nm - 1.0)
    assert not _margins_hold(shipped, less, SETTINGS)
    assert "raise the surface torque to" in advice.message


def test_torque_limit_forces_the_least_wob_reduction(shipped: BoundaryLibrary) -> None:
    limited = replace(SETTINGS, max_surface_torque_nm=3300.0)
    rec = recommend(shipped.select(1).boundaries, SCALE, limited, STICK_SLIP_POINT)
    assert rec.action is Action.RAISE_TORQUE_LOWER_WOB
    assert rec.command.surface_torque_nm == 3300.0
    assert rec.command.wob_n < STICK_SLIP_POINT.wob_n
    assert _margins_hold(shipped, rec.command, limited)
    more = replace(rec.command, wob_n=rec.command.wob_n + 5.0)
    assert not _margins_hold(shipped, more, limited)


def test_no_command_within_the_limits_is_an_error(shipped: BoundaryLibrary) -> None:
    limited = replace(SETTINGS, max_surface_torque_nm=1000.0, min_wob_n=20000.0)
    with pytest.raises(AdviceError, match="no command within the limits"):
        recommend(shipped.select(1).boundaries, SCALE, limited, STICK_SLIP_POINT)
    advice = assess(shipped.select(1), SCALE, limited, Command(900.0, 27692.2))
    assert advice.level is Level.ERROR and advice.recommendation is None
    assert "no command within the limits" in advice.message


def test_monostable_rotation_with_margin_holds_and_is_ok(shipped: BoundaryLibrary) -> None:
    command = Command(3700.0, 27692.2)
    advice = assess(shipped.select(1), SCALE, SETTINGS, command, "constant_rotation")
    assert (advice.region, advice.level) == ("monostable_rotation", Level.OK)
    assert advice.recommendation is not None
    assert advice.recommendation.action is Action.HOLD
    assert advice.recommendation.command == command
    values = advice.key_values()
    assert values["coexisting_attractors"] == "constant_rotation"
    assert values["recommendation"] == "hold"
    assert float(values["monostable_margin_nm"]) == pytest.approx(
        3700.0 - SCALE.torque_to_si(0.8 * SCALE.wob_from_si(27692.2)), rel=1e-5
    )


@pytest.mark.parametrize(("observed", "level"), [
    ("constant_rotation", Level.WARN), ("transient", Level.WARN), ("unknown", Level.WARN),
    ("stick_slip", Level.ERROR), ("bit_sticking", Level.ERROR),
])
def test_level_in_a_multistable_region_follows_the_observed_regime(
    shipped: BoundaryLibrary, observed: str, level: Level
) -> None:
    advice = assess(shipped.select(1), SCALE, SETTINGS, STICK_SLIP_POINT, observed)
    assert advice.level is level
    assert advice.key_values()["observed_regime"] == observed


def test_rejected_commands_and_uncovered_points_are_errors(shipped: BoundaryLibrary) -> None:
    advice = assess(shipped.select(1), SCALE, SETTINGS, Command(3700.0, 27692.2),
                    "constant_rotation", rejected="WOB command -5 N is negative")
    assert advice.level is Level.ERROR
    assert advice.message.startswith("command rejected: WOB command -5 N is negative")
    assert advice.region == "monostable_rotation"  # the last good command is still assessed
    far = assess(shipped.select(1), SCALE, SETTINGS, Command(3191.2, SCALE.wob_to_si(600.0)))
    assert far.level is Level.ERROR and "outside the range" in far.message
    assert far.region == "unknown"


@pytest.mark.parametrize(("torque", "wob", "reason"), [
    (math.nan, 1e4, "not finite"), (3000.0, math.inf, "not finite"),
    (3000.0, -5.0, "negative"), (25000.0, 1e4, "above the limit"),
    (-1.0, 1e4, "below the limit"), (3000.0, 2e5, "above the limit"),
])
def test_absurd_commands_are_refused(torque: float, wob: float, reason: str) -> None:
    refusal = SETTINGS.command_refusal(torque, wob)
    assert refusal is not None and reason in refusal
    assert SETTINGS.command_refusal(3000.0, 1e4) is None


def test_rate_limit_moves_each_axis_by_at_most_its_step() -> None:
    start, goal = Command(3000.0, 20000.0), Command(3100.0, 19000.0)
    step = rate_limited(start, goal, 10.0, 500.0)
    assert step == Command(3010.0, 19500.0)
    assert rate_limited(Command(3095.0, 19200.0), goal, 10.0, 500.0) == goal
    with pytest.raises(ValueError, match="torque step"):
        rate_limited(start, goal, -1.0, 1.0)


# -- the boundary library ----------------------------------------------------------------
def test_interpolated_pipe_count_states_its_error_bound_and_keeps_it(
    shipped: BoundaryLibrary,
) -> None:
    selection = shipped.select(3)
    assert selection.interpolated
    assert "between n = 2" in selection.source and "n = 5" in selection.source
    bound = selection.error_bound_ups
    assert bound is not None and bound > 0.0
    advice = assess(selection, SCALE, SETTINGS, STICK_SLIP_POINT, "stick_slip")
    values = advice.key_values()
    assert values["interpolated"] == "true"
    assert float(values["interpolation_error_bound_nm"]) == pytest.approx(
        SCALE.torque_to_si(bound), rel=1e-5
    )
    plain = assess(replace(selection, error_bound_ups=None), SCALE, SETTINGS, STICK_SLIP_POINT)
    assert advice.recommendation is not None and plain.recommendation is not None
    assert advice.recommendation.command.surface_torque_nm - (
        plain.recommendation.command.surface_torque_nm
    ) == pytest.approx(SCALE.torque_to_si(bound), rel=1e-6)


def test_interpolation_bound_holds_against_a_directly_computed_file(
    shipped: BoundaryLibrary,
) -> None:
    """n = 3 lies between the shipped n = 2 and 5, where F2 and GR-SL vary most with n: the
    stated bound must cover the error against F2/GR-SL computed directly for n = 3."""
    estimate = shipped.select(3)
    assert estimate.interpolated and estimate.error_bound_ups is not None
    params = ModelParameters(n_pipes=3)
    eps = (160.0, 300.0, 460.0)
    rows, stopped = stick_slip_samples(StickSlipTask(params, eps, (0.6, 1.2)))
    assert not stopped and [r.status for r in rows] == ["ok"] * 3
    closed = compute_boundaries(
        params, (100.0, 500.0), BoundaryOptions(closed_form_samples=50, with_stick_slip=False)
    )
    direct = replace(closed, stick_slip=StickSlipSamples(
        np.array(eps), np.array([r.f2 for r in rows]), np.array([r.grsl for r in rows]),
        tuple(r.status for r in rows), tuple(r.message for r in rows), "direct",
    ))
    measured = interpolation_error(estimate.boundaries, direct)
    assert 0.0 < measured <= estimate.error_bound_ups


def test_missing_path_and_no_extrapolation(shipped: BoundaryLibrary, tmp_path: Path) -> None:
    missing = BoundaryLibrary(tmp_path / "nowhere", ModelParameters())
    assert missing.problems == [f"boundary path {tmp_path / 'nowhere'} does not exist"]
    with pytest.raises(AdviceError, match="does not exist"):
        missing.select(1)
    with pytest.raises(AdviceError, match="no extrapolation"):
        shipped.select(max(shipped.pipe_counts) + 1)


def _closed_form_file(path: Path, **changes: float) -> Path:
    params = replace(ModelParameters(n_pipes=3), **changes)
    options = BoundaryOptions(closed_form_samples=50, with_stick_slip=False)
    return write_boundaries(compute_boundaries(params, (150.0, 200.0), options), path)


def test_corrupt_and_mismatched_files_are_listed_and_make_errors(
    shipped: BoundaryLibrary, tmp_path: Path
) -> None:
    shutil.copy(shipped.files[1], tmp_path / "boundaries_n1.json")
    _closed_form_file(tmp_path / "other_model.json", mu_sb=0.81)
    text = shipped.files[2].read_text()
    (tmp_path / "truncated.json").write_text(text[: len(text) // 3])
    tampered = json.loads(shipped.files[5].read_text())
    tampered["curves"]["BEB"]["ups"][4] = 1.0
    (tmp_path / "tampered.json").write_text(json.dumps(tampered))
    library = BoundaryLibrary(tmp_path, ModelParameters())
    assert library.pipe_counts == [1]
    problems = "\n".join(library.problems)
    assert len(library.problems) == 3
    assert "other_model.json: computed for other model parameters (mu_sb: file 0.81, " \
        "expected 0.8)" in problems
    assert "truncated.json: not valid JSON" in problems
    assert "tampered.json: content hash mismatch" in problems
    advice = assess(library.select(1), SCALE, SETTINGS, Command(3700.0, 27692.2),
                    "constant_rotation", tuple(library.problems))
    assert advice.level is Level.ERROR and "mu_sb: file 0.81" in advice.message
    assert advice.region == "monostable_rotation"  # the good file still answers


def test_a_library_for_another_model_refuses_every_shipped_file(repo_root: Path) -> None:
    library = BoundaryLibrary(repo_root / "config" / "boundaries", ModelParameters(mu_cb=0.44))
    assert library.pipe_counts == []
    assert all("mu_cb: file 0.45, expected 0.44" in p for p in library.problems)
    with pytest.raises(AdviceError, match="no usable boundary file"):
        library.select(1)


def test_selection_without_interpolation_is_exact(shipped: BoundaryLibrary) -> None:
    selection: Selection = shipped.select(10)
    assert not selection.interpolated and selection.error_bound_ups is None
    assert selection.source.endswith("boundaries_n10.json")


# -- what the advisor knows about the twin -----------------------------------------------
def published(**overrides: float) -> dict[str, str]:
    """What the simulator publishes in its model-parameters status, with ``overrides``."""
    settings = SimulatorSettings.from_values(default_values() | overrides)
    return {name: repr(value) for name, value in settings.model_values().items()}


@pytest.mark.parametrize("n_pipes", [1, 2, 10, 200])
def test_pipe_count_is_the_inverse_of_disk_names(n_pipes: int) -> None:
    assert pipe_count(disk_names(n_pipes)) == n_pipes


@pytest.mark.parametrize(("names", "reason"), [
    (["rotary_table", "collar", "bit"], "at least 4"),
    ([], "at least 4"),
    (["rotary_table", "pipe_1", "bit", "collar"], "name 2 is 'bit', expected 'collar'"),
    (["a", "b", "c", "d", "e", "f"], "name 0 is 'a', expected 'rotary_table'"),
    (["rotary_table", "pipe_2", "collar", "bit"], "name 1 is 'pipe_2'"),
])
def test_pipe_count_refuses_names_that_are_no_drill_string(names: list[str], reason: str) -> (
    None
):
    with pytest.raises(DiskNamesError, match=reason):
        pipe_count(names)


def test_twin_model_check_names_every_differing_field(shipped: BoundaryLibrary) -> None:
    assert twin_model_check(published(), "sim", SCALE, shipped).matches
    check = twin_model_check(published(mu_sb=0.81, n_pipes=7), "sim", SCALE, shipped)
    assert check.known and not check.matches  # (the pipe count is not compared)
    assert check.differences == ("mu_sb: twin 0.81, advisor 0.8, boundary files 0.8",)
    scaled = twin_model_check(published(bit_radius=0.2), "sim", SCALE, shipped)
    assert scaled.differences == (f"bit_radius: twin 0.2, advisor {SCALE.bit_radius!r}",)
    broken = published()
    del broken["beta_p"]
    broken["gamma_p"] = "'fast'"
    broken["new_field"] = "1.0"
    assert check_twin_model(broken, "sim", {"advisor": model_values(ModelParameters(), SCALE)}
                            ).differences == (
        "beta_p: not published by the twin", "gamma_p: twin value \"'fast'\" is not a number",
        "new_field: twin 1.0, unknown to the advisor",
    )
    assert UNKNOWN_TWIN_MODEL.summary() == "unknown" and not UNKNOWN_TWIN_MODEL.matches
    assert twin_model_check(published() | {"drive_mode": "'torque'"}, "sim", SCALE, shipped
                            ).matches
    speed = twin_model_check(published() | {"drive_mode": "'speed'"}, "sim", SCALE, shipped)
    assert speed.differences == (
        "drive_mode: the twin is driven by 'speed' (a top drive's speed loop), the advice is "
        "for the torque-driven model",
    )


def _observe(tracker: PipeCountTracker, counts: list[int]) -> list[bool]:
    return [tracker.observe(disk_names(n)) for n in counts]


def test_pipe_count_tracker_takes_real_changes_at_once() -> None:
    tracker = PipeCountTracker(window=5)
    assert _observe(tracker, [1, 1, 2, 2, 3]) == [True, False, True, False, True]
    assert tracker.pipe_count == 3 and tracker.errors() == [] and tracker.conflicts == 0
    _observe(tracker, [3] * 5)  # a pipe removed after more than the window: no conflict
    assert _observe(tracker, [2]) == [True] and tracker.pipe_count == 2 and not tracker.conflict


def test_pipe_count_tracker_holds_the_count_while_names_alternate() -> None:
    tracker = PipeCountTracker(window=5)
    tracker.set_publishers(2)
    assert _observe(tracker, [1, 3, 1]) == [True, True, True]
    assert tracker.conflict == (1, 3) and tracker.conflicts == 1
    assert "alternate between 1 and 3 pipes (2 publishers" in tracker.errors()[0]
    assert tracker.warnings() == []  # the error says it
    held = []
    for n in [3, 1, 1, 3, 1, 1, 1, 1]:
        tracker.observe(disk_names(n))
        held.append(tracker.pipe_count)
    assert held == [3] * 8  # no flip-flop: the count before the conflict is held
    assert tracker.set_publishers(1)  # the second twin went
    assert _observe(tracker, [1]) == [True]  # five 1s in a row (window)
    assert tracker.pipe_count == 1 and tracker.conflict == () and tracker.errors() == []
    assert tracker.conflicts == 1  # counted


def test_pipe_count_tracker_counts_bad_names_and_publishers() -> None:
    tracker = PipeCountTracker(window=3)
    with pytest.raises(DiskNamesError):
        tracker.observe(["rotary_table", "collar", "bit"])
    assert (tracker.rejected, tracker.samples, tracker.pipe_count) == (1, 0, None)
    assert tracker.set_publishers(2) and not tracker.set_publishers(3)
    assert tracker.warnings() == [
        "3 publishers on joint_states (two twins with one name?): the pipe count may come "
        "from either"
    ]
    with pytest.raises(ValueError, match="at least 2"):
        PipeCountTracker(window=1)


def test_advise_refuses_a_twin_with_other_parameters_and_warns_while_unknown(
    shipped: BoundaryLibrary,
) -> None:
    pipes = PipeCountTracker()
    command = Command(3700.0, 27692.2)  # monostable rotation: OK when everything is known
    waiting = advise(shipped, UNKNOWN_TWIN_MODEL, pipes, SCALE, SETTINGS, command)
    assert waiting.level is Level.STALE and "waiting for joint_states" in waiting.message
    pipes.observe(disk_names(1))
    match = twin_model_check(published(), "sim: model parameters", SCALE, shipped)
    ok = advise(shipped, match, pipes, SCALE, SETTINGS, command, "constant_rotation")
    assert (ok.level, ok.region) == (Level.OK, "monostable_rotation")
    unknown = advise(shipped, UNKNOWN_TWIN_MODEL, pipes, SCALE, SETTINGS, command,
                     "constant_rotation")
    assert (unknown.level, unknown.region) == (Level.WARN, "monostable_rotation")
    assert "model parameters are not known yet" in unknown.message
    other = twin_model_check(published(mu_sb=0.81), "sim: model parameters", SCALE, shipped)
    wrong = advise(shipped, other, pipes, SCALE, SETTINGS, STICK_SLIP_POINT, "stick_slip")
    assert wrong.level is Level.ERROR and wrong.recommendation is None
    assert wrong.region == "unknown"  # not the advisor's model's "tristable"
    assert "mu_sb: twin 0.81, advisor 0.8, boundary files 0.8" in wrong.message
    assert "from sim: model parameters" in wrong.message
    pipes.set_publishers(2)
    shared = advise(shipped, match, pipes, SCALE, SETTINGS, command, "constant_rotation")
    assert shared.level is Level.WARN and "2 publishers on joint_states" in shared.message


def test_auto_apply_step_counts_at_most_two_periods() -> None:
    start, goal = Command(3000.0, 20000.0), Command(3500.0, 20000.0)
    assert auto_apply_step(start, goal, 0.1, 0.1, 50.0, 500.0) == Command(3005.0, 20000.0)
    assert auto_apply_step(start, goal, 100.0, 0.1, 50.0, 500.0) == Command(3010.0, 20000.0)
    assert auto_apply_step(start, goal, -5.0, 0.1, 50.0, 500.0) == start


def test_change_history_is_bounded_and_counts_what_it_drops(shipped: BoundaryLibrary) -> None:
    history = ChangeHistory(limit=4)
    selection = shipped.select(1)
    regimes = ["stick_slip", "constant_rotation"] * 5  # ERROR, WARN, ERROR, ... (10 changes)
    for k, regime in enumerate(regimes):
        advice = assess(selection, SCALE, SETTINGS, STICK_SLIP_POINT, regime)
        assert history.observe(advice, float(k))
        assert not history.observe(advice, float(k) + 0.5)  # no change: not recorded
    assert (history.total, history.dropped) == (10, 6)
    assert [c.time_s for c in history.changes] == [0.0, 1.0, 8.0, 9.0]
    record = history.record()
    assert (record["changes_total"], record["changes_dropped"]) == (10, 6)
    text = format_history(history, "advisor")
    assert "10 changes of level or region" in text
    assert "... 6 changes dropped (bounded memory) ..." in text
    assert text.splitlines()[-1] == "Final advisory: WARN tristable"
    with pytest.raises(ValueError, match="at least 2"):
        ChangeHistory(limit=1)
