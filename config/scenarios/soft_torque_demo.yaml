# Stick-slip mitigation on the realistic rig: land_3000m (config/rigs/land_3000m.yaml),
# speed-driven top drive, WOB 50 kN, speed setpoint 50 rpm (5.236 rad/s). What the model
# gives (the top drive's controller switched live, bumpless):
#
#     0 - 150 s  stiff_pi     from rest the stiff speed loop reflects the torsional waves
#                             back down the string: the bit sticks and slips, bit speed
#                             0 <-> 118 rpm (a cycle about every 5.3 s, stuck 1.4 s of it),
#                             motor torque 0.9 - 5.9 kN m.
#   150 - 300 s  soft_torque  two more stops (the last ends 9 s after the switch), then
#                             decaying oscillations; from 200 s the bit turns at 50 +- 0.3 rpm
#                             (motor 3.0 kN m).
#   300 - 450 s  z_torque     a connection: the setpoint goes to 0 at 300 s (the bit stops at
#                             303 s) and back to 50 rpm at 330 s; the bit breaks free at 334 s
#                             (motor up to 20 kN m), overshoots to 68 rpm once and settles
#                             without sticking again (50 - 51.3 rpm from 360 s). Under stiff_pi
#                             the same restart goes back into stick-slip (0 <-> 118 rpm).
#
# The simulator must run in speed mode on the rig (both read-only, so set at start-up);
# paused, so that the scenario starts it at t = 0, and at 20 Hz of simulated time (as the
# main job does: fewer /clock messages, so the scenario's clock keeps up at high factors):
#
#   ros2 run drillstring_twin simulator --ros-args -p drive_mode:=speed -p rig:=land_3000m \
#       -p start_paused:=true -p initial_wob_n:=50000.0 -p publish_rate_hz:=20.0 \
#       -p real_time_factor:=10.0
#   ros2 run drillstring_twin scenario --ros-args -p profile:=soft_torque_demo \
#       -p use_sim_time:=true
#
# (without a ROS install: the console scripts `simulator` and `scenario` of the venv, or
# python -m drillstring_twin.nodes.simulator / .scenario, with the same --ros-args). The
# main job (./run.sh) runs torque-driven profiles only and refuses this one.
#
# The scenario node waits for the simulator, commands cmd/surface_speed and cmd/wob, and
# sets the simulator's live parameter top_drive_controller at the first command tick at or
# after 150 s and 300 s through drillstring_simulator/set_parameters (the simulator logs
# the bumpless switch). It checks the `simulator:` settings below against the running
# simulator and warns about any difference: a simulator started in torque mode rejects
# the speed commands and refuses the controller changes, and the report says so. At the
# end it prints the parameter changes with what the simulator answered (exit status 1 if
# one was refused) and the regimes the simulator reported; with the 20 s regime window:
#
#   0 - 13 s bit_sticking/transient (start-up), 13 - 172 s stick_slip, 172 - 202 s
#   transient, 202 - 302 s constant_rotation, 302 - 334 s transient/bit_sticking (the
#   connection), 334 - 367 s transient, 367 - 450 s constant_rotation
#
# (labels lag the motion by up to the window; the model alone gives the same sequence).
name: soft_torque_demo
description: land_3000m at 50 rpm and 50 kN, speed-driven; stiff_pi, then soft_torque, then z_torque across a connection
simulator:  # the simulator's start-up parameters this scenario is meant for
  drive_mode: speed
  rig: land_3000m
  top_drive_controller: stiff_pi  # (live; the simulator's default) switched below
commands:
  surface_speed_rad_s:  # 50 rpm = 5.236 rad/s; steps ramp at the top drive's 2 rad/s^2
    - [0.0, 5.236]
    - [300.0, 5.236]
    - [300.0, 0.0]
    - [330.0, 0.0]
    - [330.0, 5.236]
  wob_n:
    - [0.0, 50000.0]
parameters:
  - time_s: 150.0
    set: {top_drive_controller: soft_torque}
  - time_s: 300.0
    set: {top_drive_controller: z_torque}
duration_s: 450.0
