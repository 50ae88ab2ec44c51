# The paper's planar two-link arm (scenarios/planar_two_link.yaml: two 1.8 m NASA Langley beams,
# pinned-free and free-free) on the exact plant, with motor rotors at the joints (hub_inertia:
# 10 % of the rigid arm's inertia about each joint): joint PD on the encoders at omega = 10 rad/s
# (kp = J omega^2, kd = 2 zeta omega J, J the rigid arm's joint inertia) with the rigid arm's
# inverse dynamics as feedforward, the references ZV-shaped on the closed loop's own first mode
# (joint: loop; 3.45 rad/s, damping 0.05 from flexsim loop).  Without the rotors no sampled
# linear loop of the laws tried is stable on this arm (encoder feedback: |z| = 25 to 270; frame
# feedback: the inertial coupling of link 2 to link 1's modes, |z| = 2 to 420; docs/notes-
# issue21.md).  A gentle move: 0.5 and 0.6 rad in 1.5 s; the tip-angle error scales with the
# reference's acceleration.  Measured (exact plant, 16 + 16 segments): frame error 0.13 rad,
# encoder error 0.031 rad, tip-angle error 0.092 rad, residual tip vibration 0.45 mm, peak
# torque 60 N m (docs/notes-issue21.md).
name: control-exact-two-link
source: issue 21 (the planar two-link arm of Baruh & Tadikonda, Sec. IV, on the exact plant)
links:
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: pinned-free
    hub_inertia: 6.0     # [kg m^2] shoulder rotor (rigid arm about joint 1: 62 kg m^2)
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: free-free
    hub_inertia: 0.8     # [kg m^2] elbow rotor (link 2 about joint 2: 7.8 kg m^2)
model:
  engine: exact
  kinematics: second-order
  kinetic_energy: quadratic
  orientation_constraints: false
plane: horizontal
simulation:
  duration: 3.0
  dt: 0.0005
controller:
  law: pd
  omega: 10.0            # [rad/s]
  zeta: 1.0
  feedforward: flexible  # the rigid arm's inverse dynamics plus the quasi-static lead that
                         # keeps each link's chord on its reference (docs/control.md)
  feedback: encoder
  sample_time: 0.002
  model: rigid
reference:                # absolute frame angles theta_1, theta_2
  - {shape: rest-to-rest, profile: sine, theta_final: 0.5, maneuver_time: 1.5,
     shaper: {kind: zv, joint: loop, modes: [1]}}
  - {shape: rest-to-rest, profile: sine, theta_final: 0.6, maneuver_time: 1.5,
     shaper: {kind: zv, joint: loop, modes: [1]}}
sensors:
  - {kind: encoder, link: 0}
  - {kind: encoder, link: 1}
