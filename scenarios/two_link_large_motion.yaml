# A planar two-link flexible arm at about 3 % tip deflection, on flexsim's default physics:
# exact kinematics, the full kinetic energy, orientation constraints at the joints and
# clamped-loaded functions in joint-tangent frames (the paper's Section IV arm of
# planar_two_link.yaml with three times its torques).  Compare the paper's model with
#   flexsim run scenarios/two_link_large_motion.yaml --set model.kinematics=second-order \
#     --set model.kinetic_energy=quadratic --set model.orientation_constraints=false
# and both with the exact engine (flexsim verify); README "Beyond the paper's model".
name: two-link-large-motion
source: Baruh & Tadikonda, Section IV arm; issue 15
links:
  - length: 1.8            # [m]
    mass_per_length: 4.015 # [kg/m]
    EI: 756.65             # [N m^2]
    modes: 5
  - length: 1.8
    mass_per_length: 4.015
    EI: 756.65
    modes: 5
plane: horizontal
simulation:
  duration: 3.0
  dt: 0.0005
initial:
  theta: [0.0, 0.0]
input:
  - profile: sine
    amplitude: 180.0      # [N m]
    maneuver_time: 1.0
  - profile: sine
    amplitude: 45.0
    maneuver_time: 1.0
