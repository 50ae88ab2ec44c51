# flexsim's recommended controller for the seed link on the exact plant (issue 21,
# docs/control.md): the Fig. 9 triangular reference (peak 1.5 rad/s in 0.6 s), passed through a
# robust input shaper, tracked by computed torque on the rigid model at a chosen bandwidth
# (omega = 30 rad/s, zeta = 1), fed back on the frame angle theta = q - u'(0) from the encoder
# and a slope sensor at the pin, with the rigid feedforward that computed torque carries.
# Frame feedback leaves the elastic modes alone (they decouple from the frame of pinned-free
# functions); the shaper keeps them from being excited.  The shaper is frozen (as on a real
# arm) at frequencies spread around the plant's own linearised ones (joint free, at the start:
# 15.83, 51.29, 107.0, 182.9, 279.0 rad/s): ZVD on mode 1 at 15.83 x (2^-1/2, 2^-1/4, 1, 2^1/2),
# on mode 2 at 51.29 x (2^-1/2, 1, 2^1/2), on modes 3-5 at their frequencies, so that halving or
# doubling EI (frequencies x 2^-1/2 or 2^1/2) still meets the targets.  The shaped move lasts
# 2.2 s.  Measured: docs/control.md ("Targets"); the paper's deadbeat law on the same plant and
# reference diverges at 0.08 s.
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
  shaper:
    kind: zvd
    frequencies: [11.19, 13.31, 15.83, 22.38, 36.27, 51.29, 72.53, 107.0, 182.9, 279.0]
sensors:
  - {kind: encoder}
  - {kind: slope, at: 0.0}
