# The string of Liu et al. (2019), Table 1, with the SI scale of Navarro-Lopez & Cortes
# (2007, J. Sound Vib. 307, 152-171): J0 = 930 kg m^2, k_p = 698.063 N m/rad,
# c_p = sqrt(J0 k_p / beta_p), R_b = 0.155575 m. Its derived ModelParameters and SIScale
# are the package defaults (to 1e-12, test/test_rig.py).
#
# The paper's string is not made of steel tubes (its pipe has about ten times the inertia a
# steel pipe of its stiffness would have), so it is given lumped: the SI inertia of each
# disk and the stiffness of the link above it. The numbers written to 17 digits are Table 1
# times the SI scale; the formula is beside each.
name: paper
description: Liu et al. (2019) Table 1, one pipe, SI scale of Navarro-Lopez & Cortes (2007)
top_drive_inertia_kg_m2: 930.0      # the rotary table, J0
bit_diameter_m: 0.31115             # 2 R_b (12 1/4 in)
pipe_elements: 1                    # the paper's n = 1 (Fig. 3-5)
drill_pipe:
  inertia_kg_m2: 2864.4             # gamma_p J0 = 3.08 * 930
  stiffness_nm_per_rad: 698.063     # k_p
collar:
  inertia_kg_m2: 762.6              # gamma_r J0 = 0.82 * 930
  stiffness_nm_per_rad: 1077.0537562698694  # beta_r c_p^2 / J0 = 43.68 * 698.063 / 28.31
bit:
  inertia_kg_m2: 455.7              # gamma_b J0 = 0.49 * 930
  stiffness_nm_per_rad: 907.4079265277287   # beta_b c_p^2 / J0 = 36.80 * 698.063 / 28.31
damping:
  drill_pipe_nms_per_rad: 151.43241530167012  # c_p = sqrt(930 * 698.063 / 28.31)
  collar: 1.27                      # zeta_r (ratios to the drill pipe's damping)
  bit: 1.20                         # zeta_b
  top_drive: 2.73                   # zeta_rt
  bit_ground: 0.53                  # zeta_rb
friction:
  static: 0.8                       # mu_sb
  kinetic: 0.45                     # mu_cb
  decay_s_per_rad: 0.8597894958000056  # a / speed unit = 0.14 * 930 / c_p (MODEL_NOTES: a = 0.14)
