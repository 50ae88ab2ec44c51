# flexsim's recommended controller for the seed link on the exact plant (issue 21, docs/notes-
# issue21.md): the Fig. 9 triangular reference (peak 1.5 rad/s in 0.6 s), passed through ZVD
# input shapers designed on the plant's own linearised frequencies (joint free, at the start:
# modes 1 (three times: ZVDDD), 2, 3, 4, 5 = 15.8, 51.3, 107, 183, 279 rad/s), tracked by
# computed torque on the rigid model at a chosen bandwidth (omega = 30 rad/s, zeta = 1), fed
# back on the frame angle theta = q - u'(0) from the encoder and a slope sensor at the pin, with
# the rigid feedforward that computed torque carries.  Frame feedback leaves the elastic modes
# alone (they decouple from the frame of pinned-free functions); the shaper keeps them from
# being excited.  Measured (exact plant, default 16 segments): frame error 1e-5 rad, tip-angle
# error 0.020 rad, residual tip vibration 1.4 mm (last 0.5 s of 3 s), peak torque 106 N m;
# the paper's deadbeat law on the same plant and reference diverges at 0.08 s.
name: control-exact-single
source: issue 21 (Fig. 9 reference of Baruh & Tadikonda on the exact plant)
links:
  - length: 3.657
    mass_per_length: 4.015
    EI: 756.65
    modes: 3             # the estimator's and the shaper's modal model (the plant is exact)
    shape: pinned-free
model:
  engine: exact
  kinematics: second-order        # the controller's modal model: the paper's
  kinetic_energy: quadratic
  orientation_constraints: false
simulation:
  duration: 3.0
  dt: 0.001
controller:
  law: computed-torque
  omega: 30.0            # [rad/s] closed-loop bandwidth: C1 = 2 zeta omega, C2 = omega^2
  zeta: 1.0
  sample_time: 0.002
  model: rigid
  feedback: frame
reference:
  shape: triangular-velocity
  peak_rate: 1.5
  duration: 0.6
  shaper: {kind: zvd, modes: [1, 1, 1, 2, 3, 4, 5]}
sensors:
  - {kind: encoder}
  - {kind: slope, at: 0.0}
