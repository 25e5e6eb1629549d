"""Arguments and lookups of the bifurcation diagram that need no continuation run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drillstring_twin.analysis.bifurcation import (
    BifurcationDiagram,
    DiagramPoint,
    Match,
    absence_evidence,
    bifurcation_diagram,
    checked_value,
    spectrum_through,
)
from drillstring_twin.analysis.continuation import Branch, BranchPoint
from drillstring_twin.model import ParameterError, drill_string


@pytest.mark.parametrize(
    ("bounds", "message"),
    [([150.0], "two numbers"), ([150.0, 160.0, 170.0], "two numbers"),
     ([150.0, math.nan], "different finite"), ([150.0, 150.0], "different finite"),
     ([-1.0, 150.0], "different finite"), ([150.0, math.inf], "different finite")],
)
def test_a_bad_range_is_refused_before_any_computation(bounds: list[float], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        bifurcation_diagram(drill_string(1), "eps", 129.42, bounds)


def test_points_are_looked_up_by_type_and_branch() -> None:
    diagram = BifurcationDiagram(1, "eps", 129.42, (150.0, 200.0))
    diagram.points = [
        DiagramPoint("F", "eps", 190.5, 0.0, "stick_slip"),
        DiagramPoint("BEB", "eps", 161.98, 0.0, "stick_slip"),
        DiagramPoint("H", "eps", 181.58, 12.1, "rotation"),
        DiagramPoint("F", "eps", 175.0, 0.0, "stick_slip_2"),
        DiagramPoint("BEB", "eps", 161.78, 0.0, "sticking"),
    ]
    assert diagram.point_values("F") == [175.0, 190.5]
    assert diagram.point_values("TR") == []
    assert checked_value(diagram, "H") == 181.58
    assert checked_value(diagram, "BEB") == 161.78  # the equilibria's BEB, not the orbits'
    assert checked_value(diagram, "GR-SL") is None


def _point(param: float, measure: float, moduli: list[float]) -> BranchPoint:
    """A branch point whose multipliers are complex pairs of the given moduli."""
    spectrum = np.array([m * np.exp(s * 1j) for m in moduli for s in (1.0, -1.0)])
    outside = int(np.sum(np.abs(spectrum) > 1.0))
    return BranchPoint(param, np.zeros(1), outside == 0, outside, spectrum,
                       {"measure": measure}, -1.0)


def _diagram(low_branch: list[BranchPoint]) -> BifurcationDiagram:
    diagram = BifurcationDiagram(10, "eps", 140.0, (150.0, 230.0))
    diagram.continuation_branches = {
        "stick_slip": Branch("s", "eps", [_point(178.0, 12.0, [0.9]), _point(180.0, 11.0, [0.93])]),
        "stick_slip/2": Branch("s", "eps", low_branch),
    }
    diagram.points = [
        DiagramPoint("TR", "eps", 179.89, 0.46, "stick_slip/2"),
        DiagramPoint("GR-SL", "eps", 177.38, 12.4, "stick_slip"),
        DiagramPoint("F", "eps", 188.69, 1.5, "stick_slip/2"),  # beyond 5 %
    ]
    return diagram


def test_the_multipliers_of_every_branch_through_a_value_are_reported() -> None:
    low = [_point(181.0, 0.6, [1.03, 1.5]), _point(179.5, 0.4, [0.99, 1.5]),
           _point(178.5, 0.3, [0.97, 1.5])]
    passings = spectrum_through(_diagram(low), 178.94)
    assert [p.branch for p in passings] == ["stick_slip", "stick_slip/2"]
    assert passings[0].measure == pytest.approx(11.53) and passings[0].stable
    assert passings[0].outside == (0, 0)
    assert passings[0].nearest == pytest.approx(0.9)  # at 178, the nearer of the two points
    assert passings[1].outside == (2, 2) and passings[1].nearest == pytest.approx(0.97)
    assert spectrum_through(_diagram(low), 190.0) == []


def test_a_value_is_not_in_the_model_only_where_no_multiplier_crosses_there() -> None:
    low = [_point(181.0, 0.6, [1.03, 1.5]), _point(179.5, 0.4, [0.99, 1.5]),
           _point(178.5, 0.3, [0.97, 1.5])]
    diagram = _diagram(low)
    tr = diagram.points[0]
    evidence = absence_evidence(diagram, 178.94, [Match(180.83, tr), Match(178.94, None)])
    assert evidence.holds
    # the nearest of each type within 5 %, nearest first, with the paper value it matches
    assert [(p.type, to) for p, to in evidence.nearest] == [("TR", 180.83), ("GR-SL", None)]
    crossing = [_point(179.5, 0.4, [1.01, 1.5]), _point(178.5, 0.3, [0.97, 1.5])]
    assert not absence_evidence(_diagram(crossing), 178.94, []).holds
    assert not absence_evidence(_diagram(low), 190.0, []).holds  # no branch passes there
