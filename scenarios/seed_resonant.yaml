# Baruh & Tadikonda, Section V: "selecting the maneuver period T close to the period of the first
# natural frequency (of the small motions model) leads to violent vibrations".  The seed link's
# first period is 2π/15.83 = 0.397 s; T = 0.4 s.  theta_f is 0.2 rad, so the torque stays in the
# range where the small-motions model holds (with 2 rad the elastic motion leaves it and the
# inertia coefficient of Eq. 54 collapses).  Compare with `flexsim run seed_open_loop.yaml
# --set input.theta_final=0.2`.
name: seed-resonant
source: Baruh & Tadikonda, Section V (maneuver time near the first natural period)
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
  profile: sine
  theta_final: 0.2     # [rad]
  maneuver_time: 0.4   # [s], ≈ first natural period 0.397 s
