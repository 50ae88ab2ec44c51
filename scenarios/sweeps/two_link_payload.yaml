# Payload mass at the end of the planar two-link arm (scenarios/planar_two_link.yaml: two 1.8-m
# NASA Langley beams, link 1 pinned-free and link 2 free-free, 3 modes each, sine torques of
# 60 and 15 N m at the joints for T = 1 s).  Every mass is its own set of link-2 integrals
# (the payload enters them as a Dirac mass, flexsim.model.chain.link_integrals); the cases share
# one structure and are integrated together along the batch axis.  Per-link tip deflections
# and per-joint angles are columns of their own (max_abs_tip_deflection_link2_m, theta2_end_rad).
name: sweep-two-link-payload
source: Baruh & Tadikonda, Section IV (two-link manipulator, planar)
links:
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: pinned-free
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: free-free
model:
  kinematics: second-order        # the paper's model, explicit (the defaults are exact):
  kinetic_energy: quadratic       #   second-order field (Eq. 35), energy to quadratic
  orientation_constraints: false  #   order (Eq. 38), no orientation constraints (Eq. 13)
  stiffening: true
plane: horizontal
simulation:
  duration: 2.0
  dt: 0.0002
initial:
  theta: [0.0, 0.0]
  theta_dot: [0.0, 0.0]
input:
  - profile: sine
    amplitude: 60.0       # [N m]
    maneuver_time: 1.0
  - profile: sine
    amplitude: 15.0
    maneuver_time: 1.0
payload:
  mass: 0.0             # [kg], varied
sweep:
  vary:
    payload.mass: "0:2:5"
  metrics: [max_abs_tip_deflection_link1_m, max_abs_tip_deflection_link2_m, theta1_end_rad,
            theta2_end_rad, residual_vibration_energy_J]
