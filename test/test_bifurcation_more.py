"""Arguments and lookups of the bifurcation diagram that need no continuation run."""

from __future__ import annotations

import math

import pytest

from drillstring_twin.analysis.bifurcation import (
    BifurcationDiagram,
    DiagramPoint,
    bifurcation_diagram,
    checked_value,
)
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
