# Baruh & Tadikonda, Sec. V, last paragraph: the closed loop tracking the gentle open-loop
# maneuver (the rigid trajectory of the sine torque of Figs. 5-7, θ_f = 1 rad in T = 1 s) with a
# 1-mode control model and one slope sensor. The paper: one or three sensors give almost the
# same accuracy and the desired profile is followed extremely closely.
name: closed-loop-gentle-one-sensor
source: Baruh & Tadikonda, Section V (last paragraph)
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
simulation:
  duration: 1.5
  dt: 0.001
controller:
  law: pointwise-optimal
  sample_time: 0.002    # [s]; the paper does not give it (see README)
  weights: {position: 250000.0, velocity: 1.0, effort: 0.0}  # rho = Q1 h^2/Q2 = 1
  model: modal
  modes: 1
  feedback: frame
  delay_steps: 1        # one sample of computation delay ...
  predict: true         # ... compensated by the one-step prediction of Eq. 25 (as the paper)
reference:
  shape: rest-to-rest   # the rigid trajectory of the open-loop sine maneuver (Figs. 5-7)
  profile: sine
  theta_final: 1.0     # [rad]; 2 rad collapses the Eq. 54 inertia coefficient (README)
  maneuver_time: 1.0
sensors:
  - {kind: encoder}
  - {kind: slope, at: 0.0}
