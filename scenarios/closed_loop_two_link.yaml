# A flexible planar two-link arm under sampled closed-loop control (Baruh & Tadikonda, Sec. III,
# second approach, on the arm of scenarios/planar_two_link.yaml with one mode per link): the
# reduced control model of Eq. 28 (exact modal estimates: one slope sensor per mode; frame angles
# from Eq. 27 inverted) and pointwise-optimal control (Eq. 26, rho = Q1 h^2/Q2 = 1), tracking a
# gentle rest-to-rest reference (rigid-link trajectories of sine torques, T = 1.5 s) that bends
# the elbow by only 0.2 rad.  Tracks to 4e-6 rad.  What makes other settings fail (README,
# "Closed loop on a flexible two-link arm"): the rigid (Eq. 23, frame feedback) and top-row
# (Eq. 29) models under-predict the frame-angle response to the joint torques 11-fold (the
# inertial coupling of link 2 to link 1's mode), a sampled-loop pole at z = -14 per sample for
# every rho, h, reference and stiffness; the reduced model inverts that exactly, but the frame
# angles' zero dynamics are non-minimum phase once the elbow bends (|theta2 - theta1| > 0.55
# rad at rest with this truncation, ~0.22 rad in motion) -- the triangular-velocity reference
# of Figs. 9-11 on one joint only, or a versine profile in 1 s, diverges.
name: closed-loop-two-link
source: Baruh & Tadikonda, Sections III-IV (Eq. 28 on the two-link arm of Eqs. 42-50)
links:
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 1
    shape: pinned-free
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 1
    shape: free-free
model:
  kinematics: second-order        # the paper's model, explicit (the defaults are exact):
  kinetic_energy: quadratic       #   second-order field (Eq. 35), energy to quadratic
  orientation_constraints: false  #   order (Eq. 38), no orientation constraints (Eq. 13)
  stiffening: true
plane: horizontal
simulation:
  duration: 2.5
  dt: 0.0005
controller:
  law: pointwise-optimal
  sample_time: 0.002
  weights: {position: 250000.0, velocity: 1.0, effort: 0.0}  # rho = Q1 h^2/Q2 = 1
  model: reduced
  modes: 1
  feedback: frame
reference:                # absolute frame angles theta_1, theta_2
  - {shape: rest-to-rest, profile: sine, theta_final: 1.0, maneuver_time: 1.5}
  - {shape: rest-to-rest, profile: sine, theta_final: 1.2, maneuver_time: 1.5}
sensors:
  - {kind: encoder, link: 0}
  - {kind: encoder, link: 1}
  - {kind: slope, link: 0, at: 0.9}
  - {kind: slope, link: 1, at: 0.3}   # not 0.9: phi_1' vanishes at link 2's mass centre
