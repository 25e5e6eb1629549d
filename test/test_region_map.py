"""The region map picture: its geometry (pixel), the regions' colours against the analysis,
the overlay's markers, points off the map, and the PNG."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from drillstring_twin.analysis.advice import BoundaryLibrary
from drillstring_twin.analysis.boundary_model import Boundaries
from drillstring_twin.analysis.boundary_plot import REGION_COLOURS
from drillstring_twin.analysis.speed_advice import SpeedBoundaryLibrary
from drillstring_twin.analysis.speed_boundary_model import SpeedBoundaries
from drillstring_twin.model import ModelParameters, ParameterError
from drillstring_twin.region_map import (
    CURRENT_COLOUR,
    INKS,
    RECOMMENDED_COLOUR,
    RegionMap,
    region_label,
)

SIZE = (640, 480)
WOB_RANGE_N, TORQUE_RANGE_NM = (15e3, 80e3), (1500.0, 10500.0)


def rgb(hex_colour: str) -> tuple[int, int, int]:
    red, green, blue = (round(255 * c) for c in to_rgb(hex_colour))
    return red, green, blue


@pytest.fixture(scope="module")
def boundaries(repo_root: Path) -> Boundaries:
    library = BoundaryLibrary(repo_root / "config" / "boundaries", ModelParameters(n_pipes=10))
    return library.select(10).boundaries


@pytest.fixture(scope="module")
def torque_map(boundaries: Boundaries) -> RegionMap:
    return RegionMap.for_torque(
        boundaries, boundaries.si_scale, size=SIZE, wob_range_n=WOB_RANGE_N,
        torque_range_nm=TORQUE_RANGE_NM, note="a test",
    )


def in_plot(region_map: RegionMap, picture: np.ndarray, colour: tuple[int, int, int]) -> (
    tuple[np.ndarray, np.ndarray]
):
    """Rows and columns of the pixels of ``colour`` in the plotted area (not the legend)."""
    left, top = region_map.pixel((WOB_RANGE_N[0], TORQUE_RANGE_NM[1]))  # type: ignore[misc]
    right, bottom = region_map.pixel((WOB_RANGE_N[1], TORQUE_RANGE_NM[0]))  # type: ignore[misc]
    rows, columns = np.nonzero(np.all(picture[top:bottom + 1, left:right + 1] == colour, axis=-1))
    return rows + top, columns + left


@pytest.fixture(scope="module")
def speed_boundaries(repo_root: Path) -> SpeedBoundaries:
    path = repo_root / "config" / "boundaries" / "speed_paper_n1_stiff_pi.json"
    return SpeedBoundaryLibrary(path).maps[0][1]


@pytest.fixture(scope="module")
def speed_map(speed_boundaries: SpeedBoundaries) -> RegionMap:
    return RegionMap.for_speed(speed_boundaries, size=SIZE)


def colour_at(picture: np.ndarray, pixel: tuple[int, int] | None) -> tuple[int, int, int]:
    assert pixel is not None
    column, row = pixel
    red, green, blue = (int(v) for v in picture[row, column])
    return red, green, blue


def test_frame_is_an_rgb_array_of_the_size(torque_map: RegionMap) -> None:
    picture = torque_map.frame()
    assert (torque_map.width, torque_map.height) == SIZE
    assert picture.shape == (480, 640, 3)
    assert picture.dtype == np.uint8
    np.testing.assert_array_equal(picture, torque_map.background)
    assert "n = 10" in torque_map.title


def test_pixel_is_monotone_in_both_commands_and_none_off_the_map(torque_map: RegionMap) -> None:
    columns = [torque_map.pixel((wob, 5000.0)) for wob in np.linspace(20e3, 75e3, 12)]
    rows = [torque_map.pixel((40e3, torque)) for torque in np.linspace(2000.0, 10000.0, 12)]
    assert all(p is not None for p in columns + rows)
    assert np.all(np.diff([p[0] for p in columns if p]) > 0)  # WOB to the right
    assert len({p[1] for p in columns if p}) == 1
    assert np.all(np.diff([p[1] for p in rows if p]) < 0)  # torque upwards
    assert torque_map.pixel((WOB_RANGE_N[1], TORQUE_RANGE_NM[1])) is not None  # the corner
    for outside in ((10e3, 5000.0), (90e3, 5000.0), (40e3, 500.0), (40e3, 12000.0)):
        assert torque_map.pixel(outside) is None
    with pytest.raises(ValueError, match="not finite"):
        torque_map.pixel((math.nan, 5000.0))


def test_speed_plane_puts_the_setpoint_across_and_the_wob_up(speed_map: RegionMap) -> None:
    across = [speed_map.pixel((30e3, rad_s)) for rad_s in (1.0, 2.0, 3.0)]  # 9.5 to 29 rpm
    up = [speed_map.pixel((wob, 2.0)) for wob in (10e3, 30e3, 50e3)]
    assert np.all(np.diff([p[0] for p in across if p]) > 0) and None not in across
    assert np.all(np.diff([p[1] for p in up if p]) < 0) and None not in up
    assert speed_map.pixel((30e3, 10.0)) is None  # 95 rpm: beyond the map's 60 rpm


@pytest.mark.parametrize("point", [(33e3, 9300.0), (73e3, 3300.0), (64e3, 7550.0)])
def test_region_colours_are_the_regions_the_analysis_finds(
    torque_map: RegionMap, boundaries: Boundaries, point: tuple[float, float]
) -> None:
    scale = boundaries.si_scale
    region = boundaries.region(scale.wob_from_si(point[0]), scale.torque_from_si(point[1]))
    expected = {(33e3, 9300.0): "monostable_rotation", (73e3, 3300.0): "monostable_sticking",
                (64e3, 7550.0): "bistable_rotation_sticking"}[point]
    assert region.name == expected  # far from every curve and grid line
    assert colour_at(torque_map.background, torque_map.pixel(point)) == rgb(
        REGION_COLOURS[region.name])


def test_speed_region_colour_is_the_region_the_analysis_finds(
    speed_map: RegionMap, speed_boundaries: SpeedBoundaries
) -> None:
    scale = speed_boundaries.si_scale
    wob_n, speed_rad_s = 15e3, 1.5 * 2 * math.pi * 0.2345  # 17.6 rpm, 15 kN
    region = speed_boundaries.region(scale.speed_from_si(speed_rad_s), scale.wob_from_si(wob_n))
    near = {speed_boundaries.region(scale.speed_from_si(speed_rad_s * f),
                                    scale.wob_from_si(wob_n * g)).name
            for f in (0.95, 1.05) for g in (0.95, 1.05)}
    assert near == {region.name}  # no boundary close by
    pixel = speed_map.pixel((wob_n, speed_rad_s))
    assert colour_at(speed_map.background, pixel) == rgb(REGION_COLOURS[region.name])


def test_current_point_is_a_disc_of_its_colour_that_moves(torque_map: RegionMap) -> None:
    first, second = (40e3, 4000.0), (60e3, 8000.0)
    before = torque_map.frame(current=first)
    after = torque_map.frame(current=second)
    assert colour_at(before, torque_map.pixel(first)) == CURRENT_COLOUR
    assert colour_at(after, torque_map.pixel(second)) == CURRENT_COLOUR
    assert colour_at(after, torque_map.pixel(first)) == colour_at(
        torque_map.background, torque_map.pixel(first))
    rows, columns = in_plot(torque_map, after, CURRENT_COLOUR)
    assert abs(columns.mean() - torque_map.pixel(second)[0]) <= 1  # type: ignore[index]
    assert abs(rows.mean() - torque_map.pixel(second)[1]) <= 1  # type: ignore[index]


def test_recommended_star_trail_and_guide(torque_map: RegionMap) -> None:
    trail = [(30e3, 3000.0), (40e3, 4000.0), (50e3, 5000.0), (60e3, 6000.0), (70e3, 7000.0)]
    picture = torque_map.frame(trail, current=trail[-1], recommended=(45e3, 8500.0))
    assert colour_at(picture, torque_map.pixel((45e3, 8500.0))) == RECOMMENDED_COLOUR
    oldest = torque_map.pixel((35e3, 3500.0))  # the middle of the first piece
    newest = torque_map.pixel((65e3, 6500.0))
    assert colour_at(picture, oldest) == INKS[0]  # the faintest shade
    assert colour_at(picture, newest) == CURRENT_COLOUR
    assert sum(colour_at(picture, oldest)) > sum(CURRENT_COLOUR)  # fainter: nearer white


def test_a_point_off_the_map_is_marked_at_the_edge_not_drawn_there(
    torque_map: RegionMap,
) -> None:
    off = (95e3, 5000.0)
    assert torque_map.pixel(off) is None
    picture = torque_map.frame(current=off)
    edge = torque_map.pixel((WOB_RANGE_N[1], 5000.0))
    assert edge is not None
    rows, columns = in_plot(torque_map, picture, CURRENT_COLOUR)
    assert columns.size > 20  # the arrow
    assert columns.max() <= edge[0] and columns.min() >= edge[0] - 40
    assert abs(rows.mean() - edge[1]) <= 3
    cut = torque_map.frame([(60e3, 5000.0), off])  # the trail runs to the edge, no further
    rows, columns = in_plot(torque_map, cut, CURRENT_COLOUR)
    assert columns.max() >= edge[0] - 1 and abs(rows.mean() - edge[1]) <= 2


def test_png_decodes_to_the_frame(torque_map: RegionMap) -> None:
    trail = [(30e3, 3000.0), (50e3, 5000.0)]
    data = torque_map.png(trail, current=trail[-1], recommended=(40e3, 9000.0))
    decoded = Image.open(io.BytesIO(data))
    assert decoded.format == "PNG" and decoded.size == SIZE
    np.testing.assert_array_equal(
        np.asarray(decoded.convert("RGB")),
        torque_map.frame(trail, current=trail[-1], recommended=(40e3, 9000.0)),
    )


def test_bad_input_is_refused(torque_map: RegionMap, boundaries: Boundaries) -> None:
    with pytest.raises(ValueError, match="current point"):
        torque_map.frame(current=(40e3, math.inf))
    with pytest.raises(ValueError, match="trail point"):
        torque_map.png([(40e3, 5000.0), (math.nan, 5000.0)])
    with pytest.raises(ParameterError, match="size"):
        RegionMap.for_torque(boundaries, boundaries.si_scale, size=(100, 80))
    with pytest.raises(ParameterError, match="torque range"):
        RegionMap.for_torque(boundaries, boundaries.si_scale, torque_range_nm=(5000.0, 2000.0))


def test_region_labels_read_as_words() -> None:
    assert region_label("bistable_rotation_stick_slip") == "bistable: rotation + stick-slip"
    assert region_label("monostable_sticking") == "monostable: sticking"
    assert region_label("tristable") == "tristable"
    assert region_label("unknown") == "not assessed"
