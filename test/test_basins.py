"""Basins of attraction (Fig. 5), proposed initial conditions, and the parallel runner
(local processes and a Dask LocalCluster on loopback)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drillstring_twin.analysis.basins import (
    BASIN_LABELS,
    NOT_COMPUTED,
    UNRESOLVED,
    BasinSettings,
    BasinSlice,
    compute_basins,
    default_slice,
    propose_initial_conditions,
    reached_attractor,
    slice_states,
)
from drillstring_twin.analysis.boundaries import ROTATION, STICK_SLIP, STICKING
from drillstring_twin.analysis.parallel import Executor, run_tasks
from drillstring_twin.cli import main as cli_main
from drillstring_twin.model import (
    DrillString,
    HybridState,
    Mode,
    ModelParameters,
    OperatingPoint,
    ParameterError,
    classify,
    simulate,
)

N1 = ModelParameters(n_pipes=1)
FIG5 = OperatingPoint(ups=129.42, eps=182.0)  # bistable: sticking and stick-slip
FIG3 = OperatingPoint(ups=129.42, eps=174.72)  # three attractors
SMALL = (10, 6)


@pytest.fixture(scope="module")
def fig3_basins() -> Any:
    system = DrillString(N1)
    grid = default_slice(system, FIG3, SMALL)
    return compute_basins(N1, FIG3, grid, BasinSettings(chunk_size=20))


def test_fig5_point_is_bistable_sticking_and_stick_slip() -> None:
    system = DrillString(N1)
    grid = default_slice(system, FIG5, SMALL)
    result = compute_basins(N1, FIG5, grid)
    fractions = result.fractions()
    assert fractions[ROTATION] == 0.0  # the rotation lost stability at the Hopf point
    assert fractions[UNRESOLVED] == 0.0
    assert fractions[STICK_SLIP] > 0.5  # "most initial conditions converge to stick-slip"
    assert result.labels[np.argmin(np.abs(grid.twist_scales - 1.0)), 0] == BASIN_LABELS.index(
        STICKING
    )
    assert sum(fractions.values()) == pytest.approx(1.0)
    assert set(result.markers) == {STICKING}


def test_fig3_point_has_three_basins_around_their_equilibria(fig3_basins: Any) -> None:
    fractions = fig3_basins.fractions()
    assert all(fractions[label] > 0.0 for label in (ROTATION, STICK_SLIP, STICKING))
    assert fractions[UNRESOLVED] == 0.0
    w_c, s_c = fig3_basins.markers[ROTATION]
    assert w_c == pytest.approx(12.12, abs=0.05)  # x_c of Fig. 3(c)
    assert s_c == pytest.approx(1.0 - 2.73 * w_c / 129.42)
    assert fig3_basins.computed_cells == SMALL[0] * SMALL[1]
    assert fig3_basins.throughput() > 0.0


def test_cells_agree_with_the_regime_classifier_of_full_simulations(fig3_basins: Any) -> None:
    system = DrillString(N1)
    grid = fig3_basins.grid
    transient, window = BasinSettings().durations(system)
    for i, j in ((0, 0), (2, 9), (5, 1), (3, 4)):
        states, modes = slice_states(
            system, FIG3, np.array([grid.speeds[j]]), np.array([grid.twist_scales[i]])
        )
        run = simulate(
            system, HybridState(states[0], Mode(int(modes[0]))), FIG3, transient + 2 * window,
            output_interval=0.01, max_step=BasinSettings().max_step,
        )
        tail = run.bit_speed[run.t >= transient]
        assert classify(tail, 0.01).regime.value == BASIN_LABELS[fig3_basins.labels[i, j]]


def test_proposed_initial_conditions_reach_their_attractors() -> None:
    system = DrillString(N1)
    proposals = propose_initial_conditions(system, FIG3)
    assert set(proposals) == {ROTATION, STICK_SLIP, STICKING}
    for label, state in proposals.items():
        assert reached_attractor(system, FIG3, state) == label
    assert set(propose_initial_conditions(system, FIG5)) == {STICK_SLIP, STICKING}


def test_interrupt_keeps_the_chunks_already_done() -> None:
    system = DrillString(N1)
    grid = default_slice(system, FIG3, SMALL)
    calls: list[int] = []

    def progress(done: int, total: int, message: str) -> None:
        calls.append(done)
        if len(calls) == 3:  # (0, total) at the start, then after each chunk
            raise KeyboardInterrupt

    result = compute_basins(N1, FIG3, grid, BasinSettings(chunk_size=15), progress=progress)
    assert result.interrupted
    assert result.computed_cells == 30
    assert np.all(result.labels.ravel()[30:] == NOT_COMPUTED)
    assert "not_computed" in json.dumps(result.to_document())


def test_picture_and_command_line(tmp_path: Path) -> None:
    png, out = tmp_path / "basins.png", tmp_path / "basins.json"
    code = cli_main([
        "basins", "--n", "1", "--eps", "182", "--ups", "129.42", "--grid", "6", "4",
        "--plot", str(png), "--json", str(out),
    ])
    assert code == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    document = json.loads(out.read_text())
    assert len(document["labels"]) == 4 and len(document["labels"][0]) == 6
    assert document["fractions"][STICK_SLIP] > 0.5
    assert cli_main(["basins", "--eps", "nan", "--ups", "129.42"]) == 2


def test_bad_settings_are_rejected() -> None:
    with pytest.raises(ParameterError, match="speeds must be >= 0"):
        BasinSlice((-1.0, 2.0), (0.0, 1.0), (4, 4))
    with pytest.raises(ParameterError, match="increasing"):
        BasinSlice((2.0, 1.0), (0.0, 1.0), (4, 4))
    with pytest.raises(ParameterError, match="finite"):
        BasinSlice((0.0, math.inf), (0.0, 1.0), (4, 4))
    with pytest.raises(ParameterError, match="max_step"):
        BasinSettings(max_step=0.0)
    with pytest.raises(ParameterError, match="chunk_size"):
        BasinSettings(chunk_size=0)
    with pytest.raises(ParameterError, match="workers"):
        Executor(workers=0)


# -- parallel runner ---------------------------------------------------------------------
def _square(x: int) -> int:
    return x * x


def test_local_processes_return_every_result() -> None:
    results = dict(run_tasks(_square, list(range(7)), Executor(workers=2)))
    assert results == {k: k * k for k in range(7)}


@pytest.fixture(scope="module")
def dask_scheduler() -> Iterator[str]:
    from distributed import LocalCluster  # the optional extra, pinned in requirements/dev.txt

    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
        host="127.0.0.1", scheduler_port=0, dashboard_address=None,
    )
    try:
        yield str(cluster.scheduler_address)
    finally:
        cluster.close()


def test_dask_cluster_run_equals_local_run(dask_scheduler: str, fig3_basins: Any) -> None:
    assert dask_scheduler.startswith("tcp://127.0.0.1:")  # loopback only
    on_dask = compute_basins(
        N1, FIG3, fig3_basins.grid, BasinSettings(chunk_size=20), Executor(scheduler=dask_scheduler)
    )
    assert on_dask.executor.startswith("dask scheduler")
    np.testing.assert_array_equal(on_dask.labels, fig3_basins.labels)
    assert dict(run_tasks(_square, [3, 4], Executor(scheduler=dask_scheduler))) == {0: 9, 1: 16}



def test_boundaries_on_dask_equal_local_and_the_shipped_file(
    dask_scheduler: str, repo_root: Path
) -> None:
    from drillstring_twin.analysis.boundaries import BoundaryOptions, compute_boundaries
    from drillstring_twin.analysis.boundary_file import read_boundaries

    options = BoundaryOptions(stick_slip_samples=3, samples_per_task=1)
    local = compute_boundaries(N1, (170.0, 180.0), options, Executor(workers=2))
    remote = compute_boundaries(N1, (170.0, 180.0), options, Executor(scheduler=dask_scheduler))
    assert local.complete and remote.complete
    assert local.stick_slip is not None and remote.stick_slip is not None
    np.testing.assert_allclose(remote.stick_slip.f2, local.stick_slip.f2, rtol=1e-12)
    np.testing.assert_allclose(remote.stick_slip.grsl, local.stick_slip.grsl, rtol=1e-12)
    shipped = read_boundaries(repo_root / "config" / "boundaries" / "boundaries_n1.json")
    for eps in (170.0, 180.0):
        for name in ("F2", "GR-SL"):
            assert local.curve_torque(name, eps) == pytest.approx(
                shipped.curve_torque(name, eps), abs=1e-6
            )


def test_interrupted_boundaries_keep_the_samples_done(tmp_path: Path) -> None:
    from drillstring_twin.analysis.boundaries import (
        SAMPLE_NOT_COMPUTED,
        SAMPLE_OK,
        BoundaryCoverageError,
        BoundaryOptions,
        compute_boundaries,
    )
    from drillstring_twin.analysis.boundary_file import read_boundaries, write_boundaries

    def stop(done: int, total: int, message: str) -> None:
        if done:  # after (0, total) at the start, the first sample
            raise KeyboardInterrupt

    options = BoundaryOptions(stick_slip_samples=3, samples_per_task=1)
    partial = compute_boundaries(
        N1, (170.0, 180.0), options, Executor(local="inline"), progress=stop
    )
    assert partial.provenance.interrupted and not partial.complete
    assert partial.stick_slip is not None
    assert partial.stick_slip.status == (SAMPLE_OK, SAMPLE_NOT_COMPUTED, SAMPLE_NOT_COMPUTED)
    back = read_boundaries(write_boundaries(partial, tmp_path / "partial.json"))
    assert back.stick_slip is not None and back.stick_slip.status == partial.stick_slip.status
    assert back.region(170.0, 129.42).name == "tristable"
    with pytest.raises(BoundaryCoverageError, match="not_computed"):
        back.region(172.0, 129.42)
