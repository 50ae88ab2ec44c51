# Baruh & Tadikonda, Sec. V, Fig. 11: three flexible modes in the control model (Eq. 54) and
# three slope (strain) sensors with their rates spread along the link (the paper does not give
# the positions: here the pin, the middle and the tip); modal coordinates by B_M^-1 (Eqs. 62-63).
# The paper: "the results are greatly improved".
name: closed-loop-fig11-modal3
source: Baruh & Tadikonda, Figs. 11-12 (Section V)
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
  duration: 1.0
  dt: 0.001
controller:
  law: pointwise-optimal
  sample_time: 0.002    # [s]; the paper does not give it (see README)
  weights: {position: 250000.0, velocity: 1.0, effort: 0.0}  # rho = Q1 h^2/Q2 = 1
  model: modal
  modes: 3
  feedback: frame
  delay_steps: 1        # one sample of computation delay ...
  predict: true         # ... compensated by the one-step prediction of Eq. 25 (as the paper)
reference:
  shape: triangular-velocity
  peak_rate: 1.5
  duration: 0.6
sensors:
  - {kind: encoder}
  - {kind: slope, at: 0.0}
  - {kind: slope, at: 1.8285}
  - {kind: slope, at: 3.657}
