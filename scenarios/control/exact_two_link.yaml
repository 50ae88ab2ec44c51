# The paper's planar two-link arm (scenarios/planar_two_link.yaml: two 1.8 m NASA Langley beams)
# on the exact plant, with motor rotors at the joints (hub_inertia: 10 % of the rigid arm's
# inertia about each joint): joint PD on the encoders at omega = 10 rad/s (kp = J omega^2,
# kd = 2 zeta omega J, J the rigid arm's joint inertia) with feedforward: flexible - the rigid
# arm's inverse dynamics plus the quasi-static lead that keeps each link's chord, not its
# encoder, on the reference (from the 3-mode control model at the start) - and
# the references ZV-shaped on the closed loop's own first mode (joint: loop; 3.45 rad/s,
# damping 0.05 from flexsim loop).  Without the rotors no sampled linear loop of the laws
# tried is stable on this arm (docs/control.md).  A gentle move: 0.5 and 0.6 rad in 1.5 s.
# Measured (exact plant, 16 + 16 segments): tip-angle error 0.0105 rad, residual tip
# vibration 0.38 mm, encoder error 0.076 rad (the lead), peak torque 189 N m; with
# feedforward: rigid the tip-angle error was 0.092 rad (docs/control.md, "Targets").
name: control-exact-two-link
source: issue 21 (the planar two-link arm of Baruh & Tadikonda, Sec. IV, on the exact plant)
links:
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: pinned-free   # the control model's functions and the links' frames (the paper's)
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
