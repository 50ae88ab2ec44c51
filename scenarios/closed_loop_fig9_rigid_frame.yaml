# Baruh & Tadikonda, Sec. V, Fig. 9: closed-loop tracking of the triangular velocity reference
# (θ̇_a = 5t up to 0.3 s, 5(0.6 − t) after, peak 1.5 rad/s) with the pointwise-optimal law
# (Eq. 26). Control model: the rigid link I_1 θ̈ = T; fed back: the frame angle θ = q − u'(0)
# (Eq. 58) from the joint encoder and one slope (strain) sensor with its rate at the pin.
# The plant is the seed link with three pinned-free modes and centrifugal stiffening.
name: closed-loop-fig9-rigid-frame
source: Baruh & Tadikonda, Fig. 9 (Section V)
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
  model: rigid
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
