# Kane, Ryan & Banerjee (1987) spin-up benchmark: a cantilever (clamped-free shape functions) on
# a hub whose angle follows  Ω(t) = (Ω_s/T_s)[t − (T_s/2π) sin(2πt/T_s)]  for t < T_s, Ω_s after.
# L = 10 m, m = 1.2 kg/m, EI = 14000 N m² (first clamped bending frequency 3.80 rad/s).
# Model: centrifugal stiffening (S = m − h): the tip deflection stays bounded.
# RK4: 4 modes, ω_max ≈ 131 rad/s, dt·ω_max ≈ 0.66 (limit 2.83); the run takes about a second.
name: spinup-6-stiffening
source: Kane, Ryan & Banerjee, J. Guidance 10(2) 1987, spin-up maneuver; issue 6
links:
  - length: 10.0           # [m]
    mass_per_length: 1.2   # [kg/m]
    EI: 14000.0            # [N m^2]
    modes: 4
    shape: clamped-free
model:
  kinematics: second-order        # the paper's model, explicit (the defaults are exact):
  kinetic_energy: quadratic       #   second-order field (Eq. 35), energy to quadratic
  orientation_constraints: false  #   order (Eq. 38), no orientation constraints (Eq. 13)
  stiffening: true
simulation:
  duration: 20.0  # [s]
  dt: 0.005       # [s]
input:
  prescribe: spin-up
  omega_s: 6.0   # [rad/s]
  t_s: 15.0       # [s]
