# The paper's planar two-link arm (scenarios/planar_two_link.yaml: two 1.8 m NASA Langley beams)
# on the exact plant, with motor rotors at the joints (hub_inertia: 10 % of the rigid arm's
# inertia about each joint): joint PD on the encoders at omega = 10 rad/s (kp = J omega^2,
# kd = 2 zeta omega J, J the rigid arm's joint inertia) with feedforward: flexible - the rigid
# arm's inverse dynamics plus the quasi-static lead that keeps each link's chord, not its
# encoder, on the reference (from the 3-mode control model at the start) - and
# the references ZV-shaped at 3.0 rad/s, damping 0.05, frozen (third pass): the closed loop's
# own first mode is 3.45 rad/s (flexsim loop; joint: loop designs there), 2.52 at EI/2 and
# 4.65 at EI x 2; the softer arm vibrates more for the same excitation, so the frozen design
# sits below the nominal mode (docs/control.md, "Targets").  Without the rotors no sampled
# linear loop of the laws tried is stable on this arm (docs/control.md).  A gentle move: 0.5
# and 0.6 rad in 1.5 s.
# The rate feedback is the drives' own (third pass): each joint's servo amplifier closes an
# analog velocity loop, T = c (w_cmd - qdot), far faster than the 2 ms sample; its passive part
# -c qdot is links[j].joint_damping (c = 0.95 x 2 omega J_j: 1300 and 164 N m s/rad), the
# command c w_cmd comes with the rigid feedforward (the control model carries c), and the
# sampled PD keeps its position gain and 5 % of its rate gain (zeta 0.05).  A sampled rate
# feedback anti-damps every mode between the Nyquist frequency pi/h and 2 pi/h (aliased):
# with the whole rate gain sampled the loop was unstable by 1e-5 at 32 segments (a mode at
# 1908 rad/s, seen at 1233).  Measured (exact plant, this file): tip-angle error 0.0119 rad,
# residual 2.2 mm at 16 and at 32 segments; loop max|z| = 1 - 5.7e-5 (16 + 16 segments),
# 1 - 7.9e-6 (32 + 32), 1 - 1.4e-6 (64 + 64) (docs/control.md, "Targets").  The logged torque is
# the sampled command; the motor's is the command minus c qdot.
name: control-exact-two-link
source: issue 21 (the planar two-link arm of Baruh & Tadikonda, Sec. IV, on the exact plant)
links:
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: pinned-free   # the control model's functions and the links' frames (the paper's)
    hub_inertia: 6.0     # [kg m^2] shoulder rotor (rigid arm about joint 1: 62 kg m^2)
    joint_damping: 1300.0  # [N m s/rad] the shoulder drive's analog velocity loop (above)
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: free-free
    hub_inertia: 0.8     # [kg m^2] elbow rotor (link 2 about joint 2: 7.8 kg m^2)
    joint_damping: 164.0   # [N m s/rad] the elbow drive's analog velocity loop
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
  omega: 10.0            # [rad/s] kp = J omega^2
  zeta: 0.05             # the sampled rate gain 2 zeta omega J: 5 % (the drives carry the rest)
  feedforward: flexible  # the rigid arm's inverse dynamics plus the quasi-static lead that
                         # keeps each link's chord on its reference (docs/control.md)
  feedback: encoder
  sample_time: 0.002
  model: rigid
reference:                # absolute frame angles theta_1, theta_2
  - {shape: rest-to-rest, profile: sine, theta_final: 0.5, maneuver_time: 1.5,
     shaper: {kind: zv, frequencies: [3.0], damping: 0.05}}
  - {shape: rest-to-rest, profile: sine, theta_final: 0.6, maneuver_time: 1.5,
     shaper: {kind: zv, frequencies: [3.0], damping: 0.05}}
sensors:
  - {kind: encoder, link: 0}
  - {kind: encoder, link: 1}
