# The main job's scenario: ramp the weight on bit through the multistable window of
# Fig. 4 (n = 1, surface torque 3191.2 N m = ups 129.42) and back.
#
# Up the ramp the bit keeps rotating well past the Hopf point (28.78 kN) and the fold F1
# (29.07 kN) before it falls into sticking; down the ramp it stays stuck until the
# boundary-equilibrium value (25.64 kN, BEB: eps = ups / mu_sb = 161.78) and then spins up
# through a few stick-slip cycles back to constant rotation: the hysteresis of Fig. 4.
#
# Times in simulated seconds, commands in SI. Each command is a list of [time, value]
# breakpoints, linear in between; a time given twice is a step. WOB 23774.2 N is
# eps = 150, 30114.0 N is eps = 190.
name: fig4_wob_sweep
description: WOB ramp 23.8 kN -> 30.1 kN -> 23.8 kN at 3191 N m, one pipe, starting in rotation
simulator:  # parameters the main job passes to the simulator node
  n_pipes: 1
  initial_state: rotating
commands:
  surface_torque_nm:
    - [0.0, 3191.2]
  wob_n:
    - [0.0, 23774.2]
    - [40.0, 23774.2]
    - [440.0, 30114.0]
    - [500.0, 30114.0]
    - [900.0, 23774.2]
duration_s: 1000.0
