# Baruh & Tadikonda, Section V: "selection of a torque profile ... when the torque profile
# contains discontinuities, excited the elastic motion more."  The seed maneuver (2 rad in 1 s)
# with a bang-bang torque (+A for T/2, -A for T/2, A = 4 I1 theta_f / T^2).
name: seed-bang-bang
source: Baruh & Tadikonda, Section V (discontinuous torque)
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
  profile: bang-bang
  theta_final: 2.0
  maneuver_time: 1.0
