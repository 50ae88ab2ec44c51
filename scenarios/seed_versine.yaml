# The seed maneuver (2 rad in 1 s) with a smooth torque whose value and derivative are continuous:
# F = A sin(2πt/T)(1 - cos(2πt/T)), A = 8π I1 theta_f / (3 T^2).  The contrast to the sine and
# bang-bang profiles is the paper's remark on discontinuities (Section V).
name: seed-versine
source: Baruh & Tadikonda, Section V (torque shape)
links:
  - length: 3.657
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: pinned-free
model:
  kinematics: second-order        # the paper's model, explicit (the defaults are exact):
  kinetic_energy: quadratic       #   second-order field (Eq. 35), energy to quadratic
  orientation_constraints: false  #   order (Eq. 38), no orientation constraints (Eq. 13)
  stiffening: true
simulation:
  duration: 3.0
  dt: 0.001
input:
  profile: versine
  theta_final: 2.0
  maneuver_time: 1.0
