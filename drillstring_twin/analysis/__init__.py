"""Bifurcation analysis of the hybrid drill-string model (uses the model layer only, no ROS).

Modules: :mod:`.continuation` (generic pseudo-arclength continuation, with the spectrum
checks of :mod:`.spectrum_tests`), :mod:`.periodic` (stick-slip and torsional periodic
orbits as hybrid segment sequences: segments, shooting problems, branches and the F2/GR-SL
search), :mod:`.bifurcation` (the one-parameter diagrams of Fig. 4, 6 and 7),
:mod:`.families` and :mod:`.family_windows` (every stable stick-slip family at a point),
the boundary modules (Fig. 8, with the families' bands of :mod:`.family_bands`) and
:mod:`.cli`.
"""
