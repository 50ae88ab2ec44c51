# Maneuver time T from 0.2 to 3 s for the seed link: theta(T) error and max tip deflection
# against T; the plot marks the first natural period T1 = 2 pi / omega1 (omega1 = sqrt(250.48)
# rad/s, T1 = 0.397 s): the paper's resonance remark.  Short T near T1 excites the first mode.
name: sweep-maneuver-time
source: Baruh & Tadikonda, Figs. 5-8 (Section V)
links:
  - length: 3.657          # [m] (12 ft)
    mass_per_length: 4.015 # [kg/m]
    EI: 756.65             # [N m^2]
    modes: 3
    shape: pinned-free
model:
  kinematics: second-order        # the paper's model, explicit (the defaults are exact):
  kinetic_energy: quadratic       #   second-order field (Eq. 35), energy to quadratic
  orientation_constraints: false  #   order (Eq. 38), no orientation constraints (Eq. 13)
  stiffening: true
gravity: 0.0
simulation:
  duration: 3.0   # [s]
  dt: 0.001       # [s]
input:
  profile: sine
  theta_final: 2.0     # [rad]
  maneuver_time: 1.0   # [s]
sweep:
  vary:
    input.maneuver_time: "0.2:3:57"
  metrics: [theta_error_at_T_rad, max_abs_tip_deflection_m, residual_vibration_energy_J, max_abs_torque_Nm]
