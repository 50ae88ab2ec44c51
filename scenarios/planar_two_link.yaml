# A planar two-link flexible arm in a horizontal plane (Baruh & Tadikonda, Section IV with the
# base rotation locked): link 1 pinned-free and link 2 free-free about its mass centre (Eqs.
# 42-47), joined through the displacement constraint of Eq. 50.  Both links are the paper's
# NASA Langley beam cut to 1.8 m; sine torques at both joints.
name: planar-two-link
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
