# Mode-count convergence: 1 to 10 pinned-free modes for the seed maneuver (sine, 2 rad, T = 1 s).
# Each mode count is its own structure, so each runs as its own batch.
name: sweep-mode-count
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
  dt: 0.001       # [s] (mode 10: omega = 1064 rad/s, RK4 limit dt < 2.66 ms)
input:
  profile: sine
  theta_final: 2.0     # [rad]
  maneuver_time: 1.0   # [s]
sweep:
  vary:
    links.0.modes: "1:10:10"
  metrics: [theta_error_at_T_rad, max_abs_tip_deflection_m, residual_vibration_energy_J]
