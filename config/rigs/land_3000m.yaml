# A 3000 m vertical land well: 2800 m of 5" drill pipe above 200 m of 6 1/2" drill collars,
# an 8 1/2" bit, a top drive of 2900 kg m^2. A realistic string, not a measured rig.
#
# Where the numbers come from:
# - drill pipe 5" 19.5 lb/ft: OD 127.0 mm, wall 9.19 mm (0.362 in), ID 108.6 mm
#   (4.276 in), the nominal dimensions of that size and weight in API Spec 5DP;
# - drill collars 6 1/2" with a 2 13/16" bore (165.1 mm x 71.4 mm), a standard collar
#   size of API Spec 7-1; 200 m of them stand for the whole BHA;
# - bit 8 1/2" (215.9 mm), the usual bit below 9 5/8" casing;
# - top drive I_TD = 2900 kg m^2, the value Aarsnes & Shor call measured (also used by the
#   open simulators built on their work);
# - steel: shear modulus 79.3 GPa, density 7850 kg/m^3 (handbook values of carbon steel),
#   so c = sqrt(G / rho) = 3178 m/s and a uniform 3000 m string fixed at the top has
#   c / (4 L) = 0.265 Hz. The heavier BHA lowers f1 of this string to 0.2033 Hz (the
#   continuous two-section string, tan(w L_dp / c) tan(w L_bha / c) = Ip_dp / Ip_bha);
#   20 pipe elements give 0.2002 Hz, 1.5 % below it (inertia lumped at each element's
#   lower end converges as 1/n);
# - damping: the least known numbers of a real string and an ASSUMPTION here, not data:
#   the drill pipe's link damping keeps the paper's ratio to the pipe's impedance,
#   c = 0.1071 sqrt(k J) = 0.1071 * 296.5 N m s/rad, and the other dampings keep Table 1's
#   ratios to it (the defaults, so they are not repeated below);
# - friction: the paper's law (Liu et al. 2019, Table 1: mu_sb = 0.8, mu_cb = 0.45) with its
#   decay rate in SI, a = 0.14 per unit of nondimensional speed = 0.86 per rad/s at the
#   paper's speed unit of 0.1628 rad/s (see MODEL_NOTES on a = 0.14).
# - top drive limits: a motor torque of 60 kN m (the open peers' limit; MODEL_NOTES) and a
#   setpoint ramp of 2 rad/s^2 (about 19 rpm/s; our choice, the package default).
name: land_3000m
description: 3000 m land string, 5" drill pipe, 6 1/2" collars, 8 1/2" bit, I_TD 2900 kg m^2
top_drive_inertia_kg_m2: 2900.0
bit_diameter_m: 0.2159
pipe_elements: 20
steel:
  shear_modulus_pa: 7.93e+10
  density_kg_m3: 7850.0
drill_pipe:
  length_m: 2800.0
  outer_diameter_m: 0.127
  inner_diameter_m: 0.1086
bha:
  length_m: 200.0
  outer_diameter_m: 0.1651
  inner_diameter_m: 0.0714
damping:
  drill_pipe_nms_per_rad: 31.75
friction:
  static: 0.8
  kinetic: 0.45
  decay_s_per_rad: 0.86
top_drive:
  max_torque_nm: 60000.0
  speed_ramp_rad_s2: 2.0
