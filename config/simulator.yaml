# Parameters of the simulator node (drillstring_simulator), with their defaults.
#   simulator --ros-args --params-file config/simulator.yaml
# `/**` so that the file still applies after the node is renamed (-r __node:=...).
# Doubles need a decimal point (ROS parameters are typed: 10 is an integer).
/**:
  ros__parameters:
    # -- the model: Table 1 of Liu et al. (2019), nondimensional; all change live ------
    n_pipes: 1                 # pipes between rotary table and collar (live: added/removed at the top)
    gamma_p: 3.08              # pipe inertia / table inertia
    gamma_r: 0.82              # collar inertia / table inertia
    gamma_b: 0.49              # bit inertia / table inertia
    zeta_r: 1.27               # pipe-collar link damping
    zeta_b: 1.2                # collar-bit link damping
    zeta_rt: 2.73              # rotary-table damping to ground
    zeta_rb: 0.53              # bit damping to ground
    beta_p: 28.31              # pipe link stiffness
    beta_r: 43.68              # pipe-collar link stiffness
    beta_b: 36.8               # collar-bit link stiffness
    mu_cb: 0.45                # Coulomb friction coefficient, eq. (4)
    mu_sb: 0.8                 # static friction coefficient, eq. (4)
    friction_decay: 0.14       # a in exp(-a |w|), eq. (4) (see MODEL_NOTES.md)
    # -- SI scales (Navarro-Lopez & Cortes 2007): 1 time unit = 6.141 s ------------------
    table_inertia: 930.0               # J0, kg m^2
    pipe_damping: 151.43241530167012   # c_p = sqrt(J0 k_p / beta_p), N m s/rad (k_p = 698.063 N m/rad)
    bit_radius: 0.155575               # R_b, m
    # -- stepping and pacing ----------------------------------------------------------------
    integration_step: 0.002    # largest integration step, nondimensional time
    publish_rate_hz: 100.0     # per second of simulated time
    real_time_factor: 1.0      # 1 = wall clock, 10 = ten times faster, 0 = as fast as possible
    publish_clock: true        # publish /clock (simulated time)
    start_paused: false        # start paused (read-only); resume with ~/pause false
    # -- initial state and commands (apply at start and at ~/reset) -------------------------
    initial_state: rest        # rest | rotating | sticking
    initial_surface_torque_nm: 3191.2   # N m (ups = 129.42)
    initial_wob_n: 27692.2              # N (eps = 174.72): stick-slip from rest, Fig. 3
    # -- command limits: commands outside them are rejected (and counted) ------------------
    min_surface_torque_nm: 0.0
    max_surface_torque_nm: 20000.0
    min_wob_n: 0.0
    max_wob_n: 150000.0
    # -- regime classification --------------------------------------------------------------
    regime_window_s: 20.0      # bit-speed window, seconds of simulated time
    regime_update_hz: 10.0     # classifications per second of simulated time (<= publish_rate_hz)
    # -- drive: the paper's torque drive, or a top drive's speed loop -------------------------
    drive_mode: torque         # torque | speed (read-only); speed: cmd/surface_speed sets the setpoint
    rig: ""                    # a rig file (.yaml) or a shipped rig (paper, land_3000m); read-only
    top_drive_controller: stiff_pi   # stiff_pi | soft_torque | z_torque (speed mode; live, bumpless)
    top_drive_kp_nms_per_rad: -1.0   # gains: -1 = the controller's design from the string
    top_drive_ki_nm_per_rad: -1.0
    top_drive_impedance_gain: -1.0   # rad/s per N m
    top_drive_high_pass_s: -1.0
    top_drive_low_pass_s: -1.0
    top_drive_max_torque_nm: -1.0    # -1 = the rig's limit, else 60000 N m
    top_drive_speed_ramp_rad_s2: -1.0   # -1 = the rig's ramp, else 2 rad/s^2
    initial_surface_speed_rad_s: 0.0    # speed setpoint at start and reset (speed mode)
    max_surface_speed_rad_s: 30.0       # larger speed commands are rejected (and counted)
