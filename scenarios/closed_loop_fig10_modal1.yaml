# Baruh & Tadikonda, Sec. V, Fig. 10: one flexible mode in the control model (Eq. 61), its
# modal coordinate extracted from the one slope sensor at the pin (Eq. 60:
# u_11 = u'(0)/φ'_1(0)), fed back θ = q − u'(0) (Eq. 58). The paper: less accurate than Fig. 9,
# because modes 2 and 3 leak into the extracted u_11 (Eq. 63).
name: closed-loop-fig10-modal1
source: Baruh & Tadikonda, Fig. 10 (Section V)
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
  modes: 1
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
