# Baruh & Tadikonda, Sec. V, first closed-loop case (no figure): the flexibility totally
# ignored. Control model I_1 θ̈ = T and the joint-encoder angle q = θ + u'(0) (Eq. 27) and its
# rate fed back as if they were the frame angle. The paper: "This approach leads to
# instabilities in the response". flexsim agrees: the run diverges (exit status 3, partial log).
name: closed-loop-rigid-joint
source: Baruh & Tadikonda, Section V (the case dropped before Fig. 9)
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
  feedback: joint
  delay_steps: 1        # one sample of computation delay ...
  predict: true         # ... compensated by the one-step prediction of Eq. 25 (as the paper)
reference:
  shape: triangular-velocity
  peak_rate: 1.5
  duration: 0.6
sensors:
  - {kind: encoder}
