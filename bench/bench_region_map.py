"""Benchmark of the region map picture (drillstring_twin.region_map): what one frame costs.

For the torque plane of n = 10 (the shipped boundary file) and the speed plane of the
paper string's soft_torque map, at each size: the background (matplotlib, once per map),
then ``frame()`` and ``png()`` with a trail of ``--trail`` points, the current and the
recommended point, over ``--frames`` frames whose points move. Printed: ms per background,
p50 and max ms per frame() and per png(), the ratios png()/frame() and background/png()
(how many frames one background costs), and png() against the baseline of encoding the
same frame as an RGB PNG with Pillow (what the palette frame saves).

Target: well below 20 ms per png() at 800 x 600 (the live view redraws a few times a second).

    .venv/bin/python bench/bench_region_map.py [--frames 200] [--trail 300]
"""

from __future__ import annotations

import argparse
import io
import time
from collections.abc import Callable

import numpy as np
from PIL import Image

from drillstring_twin.analysis.advice import BoundaryLibrary
from drillstring_twin.analysis.speed_advice import SpeedBoundaryLibrary
from drillstring_twin.model import ModelParameters
from drillstring_twin.region_map import RegionMap
from drillstring_twin.resources import config_file

SIZES = ((800, 600), (1280, 960))


def _timed(call: Callable[[], object]) -> float:
    started = time.perf_counter()
    call()
    return 1e3 * (time.perf_counter() - started)


def _torque_map(size: tuple[int, int]) -> RegionMap:
    selection = BoundaryLibrary(config_file("boundaries"), ModelParameters(n_pipes=10)).select(10)
    return RegionMap.for_torque(selection.boundaries, selection.boundaries.si_scale, size=size)


def _speed_map(size: tuple[int, int]) -> RegionMap:
    library = SpeedBoundaryLibrary(config_file("boundaries", "speed_paper_n10_soft_torque.json"))
    return RegionMap.for_speed(library.maps[0][1], size=size)


def _path(plane: str, frames: int, trail: int) -> list[tuple[float, float]]:
    """A wandering path of commands through the plane, (WOB in N, drive value)."""
    t = np.linspace(0.0, 6.0 * np.pi, frames + trail)
    wob = 45e3 + 20e3 * np.sin(t) if plane == "torque" else 30e3 + 15e3 * np.sin(t)
    drive = 5500.0 + 2000.0 * np.sin(1.7 * t) if plane == "torque" else 3.0 + 1.5 * np.sin(1.7 * t)
    return list(zip(wob.tolist(), drive.tolist(), strict=True))


def _bench(plane: str, size: tuple[int, int], frames: int, trail: int) -> None:
    build = _torque_map if plane == "torque" else _speed_map
    started = time.perf_counter()
    region_map = build(size)
    background_ms = 1e3 * (time.perf_counter() - started)
    path = _path(plane, frames, trail)
    recommended = (40e3, 8500.0) if plane == "torque" else (20e3, 4.5)
    frame_ms, png_ms, rgb_ms = [], [], []
    for k in range(frames):
        points = path[k:k + trail]
        frame_ms.append(_timed(lambda p=points: region_map.frame(p, p[-1], recommended)))
        png_ms.append(_timed(lambda p=points: region_map.png(p, p[-1], recommended)))
        picture = Image.fromarray(region_map.frame(points, points[-1], recommended))
        rgb_ms.append(_timed(lambda i=picture: i.save(io.BytesIO(), "PNG", compress_level=1)))
    frame_p50, png_p50 = float(np.median(frame_ms)), float(np.median(png_ms))
    rgb_p50 = float(np.median(rgb_ms))
    print(
        f"{plane:<6} {size[0]}x{size[1]}: background {background_ms:7.0f} ms | frame() p50 "
        f"{frame_p50:5.2f} max {max(frame_ms):5.2f} ms | png() p50 {png_p50:5.2f} max "
        f"{max(png_ms):5.2f} ms | png/frame {png_p50 / frame_p50:4.2f} | background/png "
        f"{background_ms / png_p50:5.0f} | RGB PNG {rgb_p50:5.2f} ms, png/RGB "
        f"{png_p50 / rgb_p50:4.2f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--trail", type=int, default=300, help="trail points per frame")
    args = parser.parse_args()
    _torque_map(SIZES[0])  # warm-up: matplotlib's import and font cache are not the map's cost
    for plane in ("torque", "speed"):
        for size in SIZES:
            _bench(plane, size, args.frames, args.trail)


if __name__ == "__main__":
    main()
