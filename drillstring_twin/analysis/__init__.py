"""Bifurcation analysis of the hybrid drill-string model (uses the model layer only, no ROS).

Modules: :mod:`.continuation` (generic pseudo-arclength continuation), :mod:`.periodic`
(stick-slip and torsional periodic orbits as hybrid segment sequences: segments, shooting
problems, branches and the F2/GR-SL search),
:mod:`.bifurcation` (the one-parameter diagrams of Fig. 4, 6 and 7) and :mod:`.cli`.
"""
