"""The region map of one command plane as a picture, for watching a run: the background
once (matplotlib, Agg), the operating point, its trail and the recommendation per frame
(Pillow).

Points are always ``(wob_n, drive_value)`` in SI: the drive value is the surface torque in
N m in the torque plane (Fig. 8: x = WOB in kN, y = surface torque in N m) and the speed
setpoint in rad/s in the speed plane (x = setpoint in rpm, y = WOB in kN, as
:mod:`.analysis.speed_boundary_plot`). The regions and curves are those of
:mod:`.analysis.boundary_plot` and :mod:`.analysis.speed_boundary_plot`; the
nondimensional values become SI with the model's :class:`~.model.SIScale`.

A point outside the plotted area is not drawn, and never moved onto the map: the current
point off the map shows as an arrow on the edge point nearest to it, pointing at it, with
the words "operating point: off the map"; the recommended point off the map as an arrow
where the line from the current point to it leaves the map ("recommended: off the map").
The trail is drawn as it is, cut at the edge of the plotted area. A coordinate that is NaN
or infinite is refused (ValueError).
"""

from __future__ import annotations

import io
import math
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw, ImageFont

from .analysis.boundary_model import Boundaries
from .analysis.boundary_plot import CURVE_STYLES, REGION_COLOURS, region_grid
from .analysis.speed_boundary_model import SpeedBoundaries
from .analysis.speed_boundary_plot import SPEED_CURVE_STYLES, speed_region_grid
from .model import ParameterError, SIScale
from .model.parameters import RPM_PER_RAD_S

Point = tuple[float, float]
RGB = tuple[int, int, int]

CURRENT_COLOUR: RGB = (214, 0, 120)
"""The current operating point (a filled disc) and its trail (fainter when older)."""
RECOMMENDED_COLOUR: RGB = (255, 200, 0)
"""The recommended point: a star with a black outline."""
OUTLINE_COLOUR: RGB = (0, 0, 0)
RING_COLOUR: RGB = (255, 255, 255)
GUIDE_COLOUR: RGB = (40, 40, 40)
"""The thin line from the current to the recommended point."""
TRAIL_SHADES = 4
"""The trail is drawn in this many pieces, the oldest faintest."""


def _faded(colour: RGB, strength: float) -> RGB:
    """``colour`` mixed with white: ``strength`` 1 is the colour itself, 0 white."""
    red, green, blue = (round(255 - strength * (255 - c)) for c in colour)
    return red, green, blue


INKS: tuple[RGB, ...] = (
    *(_faded(CURRENT_COLOUR, 0.3 + 0.7 * (k + 1) / TRAIL_SHADES) for k in range(TRAIL_SHADES)),
    CURRENT_COLOUR, RECOMMENDED_COLOUR, OUTLINE_COLOUR, RING_COLOUR, GUIDE_COLOUR,
)
"""The overlay's colours, the last entries of the frame's palette (the trail shades, oldest
first, then one ink per constant above)."""
PALETTE_SIZE = 256
MIN_SIZE = (640, 480)
BASE_SIZE = (800, 600)
"""The size the fonts are chosen for; they grow and shrink with the picture."""
GRID_RESOLUTION = (300, 160)
"""Region grid points along each axis: torque plane (cheap, vectorised), speed plane."""
DPI = 100


def region_label(name: str) -> str:
    """A region's name as a legend reads it: ``bistable_rotation_stick_slip`` ->
    ``bistable: rotation + stick-slip``."""
    if name == "unknown":
        return "not assessed"
    kind, _, rest = name.partition("_")
    if kind not in ("monostable", "bistable") or not rest:
        return name.replace("_", " ")
    return f"{kind}: " + " + ".join(rest.replace("stick_slip", "stick-slip").split("_"))


def _check_point(what: str, point: Point) -> Point:
    x, y = (float(v) for v in point)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"region map: the {what} ({x:g}, {y:g}) is not finite")
    return x, y


@dataclass(frozen=True)
class _PlotArea:
    """The plotted area: its pixel box (left, top, right, bottom; rows grow downwards) and
    the axis ranges it shows."""

    box: tuple[int, int, int, int]
    x_range: tuple[float, float]
    y_range: tuple[float, float]

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        """Column and row in the area's own pixels (may lie outside it)."""
        left, top, right, bottom = self.box
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        return ((x - x0) / (x1 - x0) * (right - left - 1),
                (y1 - y) / (y1 - y0) * (bottom - top - 1))

    def inside(self, column: float, row: float) -> bool:
        left, top, right, bottom = self.box
        return 0.0 <= column <= right - left - 1 and 0.0 <= row <= bottom - top - 1


class RegionMap:
    """The region map of one command plane (Fig. 8 in SI units) as a picture: the background
    (regions shaded, boundary curves, axes, legend, title) is rendered once with matplotlib
    (Agg) into an RGB array; overlays are drawn per frame with Pillow (cheap)."""

    width: int
    height: int
    title: str

    def __init__(
        self, background: NDArray[np.uint8], area: _PlotArea, title: str,
        to_axes: Callable[[Point], Point],
    ) -> None:
        self.height, self.width = background.shape[:2]
        self.title = title
        self._image = _indexed(background, INKS)
        self.background: NDArray[np.uint8] = np.asarray(self._image.convert("RGB"))
        """The background as every frame shows it (its colours in the frame's palette)."""
        self._ink = {colour: PALETTE_SIZE - len(INKS) + k for k, colour in enumerate(INKS)}
        self._area = area
        self._to_axes = to_axes
        scale = min(self.width, self.height)
        self._radius = max(4, round(scale / 90))
        self._line = max(3, round(scale / 160))  # the trail's width
        self._font_size = max(10, round(scale / 45))
        self._font = ImageFont.load_default(size=self._font_size)
        self._star = _star_offsets(1.6 * self._radius)

    # -- construction ------------------------------------------------------------------
    @classmethod
    def for_torque(
        cls, boundaries: Boundaries, scale: SIScale, *, size: tuple[int, int] = (800, 600),
        wob_range_n: tuple[float, float] | None = None,
        torque_range_nm: tuple[float, float] | None = None, note: str = "",
    ) -> RegionMap:
        """The (WOB, surface torque) plane of ``boundaries``; the WOB range defaults to the
        boundaries' eps range, the torque range to 0.9 x the lowest to 1.05 x the highest
        curve value."""
        lo, hi = boundaries.eps_range
        kn_range = _range("WOB range", (scale.wob_to_si(lo) / 1e3, scale.wob_to_si(hi) / 1e3)
                          if wob_range_n is None else (wob_range_n[0] / 1e3, wob_range_n[1] / 1e3))
        curves = boundaries.curves()
        if torque_range_nm is None:
            values = np.concatenate([c.ups[np.isfinite(c.ups)] for c in curves.values()])
            torque_range_nm = (0.9 * scale.torque_to_si(float(values.min())),
                               1.05 * scale.torque_to_si(float(values.max())))
        nm_range = _range("torque range", torque_range_nm)
        eps = np.linspace(kn_range[0] * 1e3 / scale.wob_unit, kn_range[1] * 1e3 / scale.wob_unit,
                          GRID_RESOLUTION[0])
        ups = np.linspace(nm_range[0] / scale.torque_unit, nm_range[1] / scale.torque_unit,
                          GRID_RESOLUTION[0])
        title = f"Region map, n = {boundaries.n_pipes} pipes, torque drive"
        figure, axes = _figure(size)
        regions = _shade(axes, region_grid(boundaries, eps, ups), (*kn_range, *nm_range))
        for name, curve in curves.items():
            colour, style = CURVE_STYLES[name]
            axes.plot(curve.eps * scale.wob_unit / 1e3, curve.ups * scale.torque_unit,
                      color=colour, linestyle=style, linewidth=1.6, label=name)
        missing = boundaries.missing_curves
        extra = f"stick-slip not assessed ({', '.join(missing)} missing)" if missing else ""
        notes = "; ".join(t for t in (note, extra) if t)
        background, area = _render(figure, axes, regions, (title, notes),
                                   ("weight on bit (kN)", "surface torque (N m)"))
        return cls(background, area, title, lambda p: (p[0] / 1e3, p[1]))

    @classmethod
    def for_speed(
        cls, boundaries: SpeedBoundaries, *, size: tuple[int, int] = (800, 600), note: str = "",
    ) -> RegionMap:
        """The (setpoint, WOB) plane of a closed-loop map, over the map's ranges."""
        scale = boundaries.si_scale
        setpoints = np.linspace(*boundaries.setpoint_range, GRID_RESOLUTION[1])
        eps = np.linspace(*boundaries.eps_range, GRID_RESOLUTION[1])
        rpm = setpoints * scale.speed_unit * RPM_PER_RAD_S
        kn = eps * scale.wob_unit / 1e3
        title = (f"Region map, n = {boundaries.n_pipes} pipes, {boundaries.rig_name}, "
                 f"speed drive ({boundaries.controller})")
        figure, axes = _figure(size)
        regions = _shade(axes, speed_region_grid(boundaries, setpoints, eps),
                         (rpm[0], rpm[-1], kn[0], kn[-1]))
        for name, (colour, style) in SPEED_CURVE_STYLES.items():
            values = np.array([boundaries.curve_or_nan(name, float(w)) for w in setpoints])
            shown = values * scale.wob_unit / 1e3
            if (np.isfinite(shown) & (shown >= kn[0]) & (shown <= kn[-1])).any():
                axes.plot(rpm, shown, color=colour, linestyle=style, linewidth=1.5, label=name)
        background, area = _render(figure, axes, regions, (title, note),
                                   ("speed setpoint (rpm)", "weight on bit (kN)"))
        return cls(background, area, title, lambda p: (p[1] * RPM_PER_RAD_S, p[0] / 1e3))

    # -- per frame ---------------------------------------------------------------------
    def pixel(self, point: tuple[float, float]) -> tuple[int, int] | None:
        """(column, row) of a command-plane point, None outside the plotted area."""
        column, row = self._local(_check_point("point", point))
        if not self._area.inside(column, row):
            return None
        left, top = self._area.box[:2]
        return left + round(column), top + round(row)

    def frame(self, trail: Sequence[tuple[float, float]] = (),
              current: tuple[float, float] | None = None,
              recommended: tuple[float, float] | None = None, *,
              start: tuple[float, float] | None = None) -> NDArray[np.uint8]:
        """H x W x 3 RGB picture: the background, the trail as a line (older parts fainter),
        the current operating point as a filled disc, the recommended point as a star with
        a thin line from current to recommended, and ``start`` (a recorded run's first
        point) as a hollow square marked "start" (module docstring: points off the map)."""
        return np.asarray(self._draw(trail, current, recommended, start).convert("RGB"))

    def png(self, trail: Sequence[tuple[float, float]] = (),
            current: tuple[float, float] | None = None,
            recommended: tuple[float, float] | None = None, *,
            start: tuple[float, float] | None = None) -> bytes:
        """frame() encoded as PNG (Pillow; a palette PNG, 8 bits per pixel)."""
        stream = io.BytesIO()
        self._draw(trail, current, recommended, start).save(stream, format="PNG",
                                                            compress_level=1)
        return stream.getvalue()

    def _local(self, point: Point) -> tuple[float, float]:
        return self._area.pixel(*self._to_axes(point))

    def _draw(self, trail: Sequence[Point], current: Point | None, recommended: Point | None,
              start: Point | None) -> Image.Image:
        """The frame as a palette image: overlays drawn on the plotted area alone, so that
        Pillow cuts them at its edge."""
        image = self._image.copy()
        box = self._area.box
        plot = image.crop(box)
        draw = ImageDraw.Draw(plot)
        path = [self._local(_check_point("trail point", p)) for p in trail]
        self._draw_trail(draw, path)
        if start is not None:
            self._draw_start(draw, self._local(_check_point("start", start)))
        here = None if current is None else self._local(_check_point("current point", current))
        goal = None if recommended is None else self._local(
            _check_point("recommended point", recommended))
        if here is not None and goal is not None and self._area.inside(*here):
            draw.line([here, goal], fill=self._ink[GUIDE_COLOUR], width=1)
        if goal is not None:
            if self._area.inside(*goal):
                draw.polygon([(goal[0] + dx, goal[1] + dy) for dx, dy in self._star],
                             fill=self._ink[RECOMMENDED_COLOUR], outline=self._ink[OUTLINE_COLOUR],
                             width=1)
            else:
                origin = here if here is not None and self._area.inside(*here) else None
                self._off_map(draw, goal, origin, RECOMMENDED_COLOUR, "recommended: off the map")
        if here is not None:
            if self._area.inside(*here):
                r = self._radius
                draw.ellipse([here[0] - r, here[1] - r, here[0] + r, here[1] + r],
                             fill=self._ink[CURRENT_COLOUR], outline=self._ink[RING_COLOUR],
                             width=1)
            else:
                self._off_map(draw, here, None, CURRENT_COLOUR, "operating point: off the map")
        image.paste(plot, box[:2])
        return image

    def _draw_trail(self, draw: ImageDraw.ImageDraw, path: list[tuple[float, float]]) -> None:
        if len(path) < 2:
            return
        pieces = min(TRAIL_SHADES, len(path) - 1)
        edges = np.linspace(0, len(path) - 1, pieces + 1).round().astype(int)
        for k in range(pieces):
            shade = TRAIL_SHADES - pieces + k  # the newest piece in the full colour
            draw.line(path[edges[k]:edges[k + 1] + 1], fill=PALETTE_SIZE - len(INKS) + shade,
                      width=self._line, joint="curve")

    def _draw_start(self, draw: ImageDraw.ImageDraw, where: tuple[float, float]) -> None:
        if not self._area.inside(*where):
            self._off_map(draw, where, None, OUTLINE_COLOUR, "start: off the map")
            return
        r = self._radius + 1
        draw.rectangle([where[0] - r, where[1] - r, where[0] + r, where[1] + r],
                       outline=self._ink[OUTLINE_COLOUR], width=2)
        draw.text((where[0] + r + 3, where[1] - r - self._font_size), "start",
                  fill=self._ink[OUTLINE_COLOUR], font=self._font)

    def _off_map(self, draw: ImageDraw.ImageDraw, where: tuple[float, float],
                 origin: tuple[float, float] | None, colour: RGB, text: str) -> None:
        """An arrow on the edge of the plotted area, pointing at ``where`` (outside it):
        where the line from ``origin`` to ``where`` leaves the area, or without an origin
        the edge point nearest to ``where``; and ``text`` beside it."""
        left, top, right, bottom = self._area.box
        width, height = right - left - 1, bottom - top - 1
        if origin is None:
            tip = (min(max(where[0], 0.0), width), min(max(where[1], 0.0), height))
        else:
            dx, dy = where[0] - origin[0], where[1] - origin[1]
            reach = min((limit - a) / d for a, d, limit in (
                (origin[0], dx, width if dx > 0 else 0.0),
                (origin[1], dy, height if dy > 0 else 0.0),
            ) if d != 0.0)
            tip = (origin[0] + reach * dx, origin[1] + reach * dy)
        length = math.hypot(where[0] - tip[0], where[1] - tip[1])
        ux, uy = (where[0] - tip[0]) / length, (where[1] - tip[1]) / length
        size = 2.5 * self._radius
        base = (tip[0] - size * ux, tip[1] - size * uy)
        wing = (-uy * 0.6 * size, ux * 0.6 * size)
        draw.polygon([tip, (base[0] + wing[0], base[1] + wing[1]),
                      (base[0] - wing[0], base[1] - wing[1])],
                     fill=self._ink[colour], outline=self._ink[OUTLINE_COLOUR], width=1)
        text_width, text_height = draw.textlength(text, font=self._font), self._font_size
        away = 0.6 * size + abs(ux) * text_width / 2 + abs(uy) * text_height / 2 + 3.0
        centre = (base[0] - away * ux, base[1] - away * uy)
        x = min(max(centre[0] - text_width / 2, 2.0), width - text_width - 2)
        y = min(max(centre[1] - text_height / 2, 2.0), height - text_height - 4)
        draw.rectangle([x - 2, y - 1, x + text_width + 2, y + text_height + 3],
                       fill=self._ink[RING_COLOUR])
        draw.text((x, y), text, fill=self._ink[OUTLINE_COLOUR], font=self._font)


def _indexed(rgb: NDArray[np.uint8], inks: Sequence[RGB]) -> Image.Image:
    """``rgb`` as a palette image whose last entries are ``inks``: the most frequent colours
    (the regions, the curves, the text) kept exactly, each rarer one (anti-aliasing) mapped
    to the nearest kept colour. (Pillow's quantizers move the region colours a little; a
    palette frame encodes as PNG several times faster than an RGB one, see the bench.)"""
    packed = (rgb[..., 0].astype(np.int64) << 16) | (rgb[..., 1].astype(np.int64) << 8) | rgb[
        ..., 2]
    colours, inverse, counts = np.unique(packed.ravel(), return_inverse=True, return_counts=True)

    def unpack(values: NDArray[np.int64]) -> NDArray[np.int64]:
        return np.stack([(values >> 16) & 255, (values >> 8) & 255, values & 255], axis=-1)

    order = np.argsort(-counts, kind="stable")
    kept, rare = order[:PALETTE_SIZE - len(inks)], order[PALETTE_SIZE - len(inks):]
    lookup = np.empty(colours.size, dtype=np.uint8)
    lookup[kept] = np.arange(kept.size)
    kept_rgb = unpack(colours[kept])
    if rare.size:
        distance = ((unpack(colours[rare])[:, np.newaxis, :] - kept_rgb) ** 2).sum(axis=-1)
        lookup[rare] = distance.argmin(axis=1)
    palette = np.zeros((PALETTE_SIZE, 3), dtype=np.int64)
    palette[:kept.size] = kept_rgb
    palette[PALETTE_SIZE - len(inks):] = inks
    image = Image.fromarray(lookup[inverse].reshape(rgb.shape[:2]), "P")
    image.putpalette(palette.astype(np.uint8).ravel().tobytes())
    return image


def _range(what: str, values: tuple[float, float]) -> tuple[float, float]:
    low, high = (float(v) for v in values)
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ParameterError(f"region map: the {what} must be finite and increasing, got "
                             f"({low:g}, {high:g})")
    return low, high


def _star_offsets(radius: float) -> list[tuple[float, float]]:
    """The corners of a five-pointed star around (0, 0), its first point upwards."""
    corners = []
    for k in range(10):
        r = radius if k % 2 == 0 else 0.45 * radius
        angle = math.pi / 2 + k * math.pi / 5
        corners.append((r * math.cos(angle), -r * math.sin(angle)))
    return corners


def _figure(size: tuple[int, int]) -> tuple[Any, Any]:
    """A figure of exactly ``size`` pixels (Agg, no pyplot state) with its one axes."""
    from matplotlib.figure import Figure

    width, height = size
    if not (isinstance(width, int) and isinstance(height, int)
            and width >= MIN_SIZE[0] and height >= MIN_SIZE[1]):
        raise ParameterError(f"region map: the size must be whole pixels of at least "
                             f"{MIN_SIZE[0]} x {MIN_SIZE[1]}, got {size!r}")
    figure = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    return figure, figure.add_subplot()


def _shade(axes: Any, codes: NDArray[np.int64], extent: tuple[float, float, float, float]) -> (
    list[Any]
):
    """The regions of ``codes`` (indices into REGION_COLOURS, rows upwards) over ``extent``;
    returns a legend entry for each region shown."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    names = list(REGION_COLOURS)
    axes.imshow(codes, origin="lower", aspect="auto", interpolation="nearest",
                cmap=ListedColormap([REGION_COLOURS[n] for n in names]),
                vmin=0, vmax=len(names) - 1, extent=extent)
    axes.set_xlim(extent[0], extent[1])
    axes.set_ylim(extent[2], extent[3])
    return [Patch(facecolor=REGION_COLOURS[names[code]], edgecolor="grey",
                  label=region_label(names[code]))
            for code in sorted(set(codes.ravel().tolist()))]


def _render(figure: Any, axes: Any, regions: list[Any], titles: tuple[str, str],
            labels: tuple[str, str]) -> tuple[NDArray[np.uint8], _PlotArea]:
    """The figure as an RGB array of its exact pixel size, with the title and the note
    (``titles``), the axis ``labels``, the legend (``regions``, the curves, the overlay's
    markers) right of the axes, and where the axes are in it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.lines import Line2D

    def hex_colour(rgb: RGB) -> str:
        return "#" + "".join(f"{c:02x}" for c in rgb)

    width_px, height_px = (v * DPI for v in figure.get_size_inches())
    points = 10.0 * min(width_px / BASE_SIZE[0], height_px / BASE_SIZE[1])  # the font size
    overlays = [
        Line2D([], [], color=hex_colour(CURRENT_COLOUR), linewidth=0.2 * points,
               label="path (older: fainter)"),
        Line2D([], [], color=hex_colour(CURRENT_COLOUR), marker="o", linestyle="",
               markeredgecolor="white", markersize=0.8 * points, label="operating point"),
        Line2D([], [], color=hex_colour(RECOMMENDED_COLOUR), marker="*", linestyle="",
               markeredgecolor="black", markersize=1.2 * points, label="recommended"),
    ]
    curves, _ = axes.get_legend_handles_labels()
    axes.legend(handles=regions + curves + overlays, loc="upper left", frameon=False,
                bbox_to_anchor=(1.02, 1.0), fontsize=0.8 * points, borderaxespad=0.0)
    title, note = titles
    lines = textwrap.wrap(note, width=round(0.7 * width_px / (0.6 * points))) if note else []
    figure.suptitle("\n".join([title, *lines]), fontsize=points, y=1.0 - 8.0 / height_px,
                    verticalalignment="top")
    axes.set_xlabel(labels[0], fontsize=points)
    axes.set_ylabel(labels[1], fontsize=points)
    axes.tick_params(labelsize=0.9 * points)
    axes.grid(True, color="#999999", linewidth=0.4, alpha=0.6)
    figure.subplots_adjust(left=0.1, right=0.68, bottom=0.1,
                           top=1.0 - (3.0 + 1.5 * len(lines)) * points / height_px)
    canvas: Any = FigureCanvasAgg(figure)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    width, height = (round(v * DPI) for v in figure.get_size_inches())
    picture = np.full((height, width, 3), 255, dtype=np.uint8)
    rows, columns = min(height, rgba.shape[0]), min(width, rgba.shape[1])
    picture[:rows, :columns] = rgba[:rows, :columns, :3]
    bounds = axes.get_window_extent(canvas.get_renderer())
    box = (math.ceil(bounds.x0), math.ceil(rgba.shape[0] - bounds.y1),
           math.floor(bounds.x1), math.floor(rgba.shape[0] - bounds.y0))
    return picture, _PlotArea(box, axes.get_xlim(), axes.get_ylim())
