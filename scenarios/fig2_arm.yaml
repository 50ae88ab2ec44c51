# Baruh & Tadikonda, Fig. 2: the three-degree-of-freedom manipulator — base rotation ψ about the
# vertical, two flexible links in the vertical plane that turns with ψ, gravity, in-plane and
# out-of-plane modes (Eqs. 31-53).  Link data: aluminium tubes, 1 m and 0.8 m (kg/m, N m^2).
# The arm starts raised (θ1 = 0.6 rad, θ2 = 0.3 rad from the horizontal) and all three joints
# run sine torques.  Gravity torques are not compensated: the open-loop torques add to them.
name: fig2-arm
source: Baruh & Tadikonda, Fig. 2 and Eqs. 31-53
links:
  - length: 1.0
    mass_per_length: 1.5
    EI: 400.0
    modes: 3
    modes_out: 3
    EI_out: 400.0
    shape: pinned-free
  - length: 0.8
    mass_per_length: 1.2
    EI: 250.0
    modes: 3
    modes_out: 3
    EI_out: 250.0
    shape: free-free
payload:
  mass: 0.5        # [kg]
  inertia: 0.002   # [kg m^2]
base_rotation: true
gravity: 9.81
model:
  kinematics: second-order        # the paper's model, explicit (the defaults are exact):
  kinetic_energy: quadratic       #   second-order field (Eq. 35), energy to quadratic
  orientation_constraints: false  #   order (Eq. 38), no orientation constraints (Eq. 13)
  stiffening: true
simulation:
  duration: 1.5
  dt: 0.0001
initial:
  psi: 0.0
  theta: [0.6, 0.3]
input:
  - profile: sine     # ψ
    amplitude: 4.0
    maneuver_time: 1.0
  - profile: sine     # θ1
    amplitude: 8.0
    maneuver_time: 1.0
  - profile: sine     # θ2
    amplitude: 2.0
    maneuver_time: 1.0
