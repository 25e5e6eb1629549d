# WOB steps across the boundaries of Fig. 4 (n = 1, surface torque 3191.2 N m = ups 129.42):
# from 23774.2 N (eps 150, constant rotation) to 30114.0 N (eps 190, above the fold F1:
# only bit sticking remains), then down to 24566.7 N (eps 155, below the
# boundary-equilibrium value 25641 N: the sticking equilibrium is gone, the bit spins up).
name: wob_steps
description: WOB steps 23.8 kN -> 30.1 kN -> 24.6 kN at 3191 N m, one pipe
simulator:
  n_pipes: 1
  initial_state: rotating
commands:
  surface_torque_nm:
    - [0.0, 3191.2]
  wob_n:
    - [0.0, 23774.2]
    - [60.0, 23774.2]
    - [60.0, 30114.0]
    - [300.0, 30114.0]
    - [300.0, 24566.7]
duration_s: 500.0
