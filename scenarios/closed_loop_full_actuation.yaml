# Baruh & Tadikonda, Sec. III approach 3 (Eq. 30): the elastic motion is controlled together
# with the trajectory, by as many actuators as coordinates of the control model.  The Fig. 11
# arm, reference, sensors, sampling and one-sample delay (with prediction), plus two point
# torquers (e.g. reaction wheels) at 1.2 m, 2.4 m and the tip: four inputs for the four
# coordinates (theta, three modes); the control model is the whole of Eq. 20 on the three modes
# (T = B^-1 M {...}), so the modal coordinates are driven to zero while the frame angle tracks.
# The paper judges such actuation "unfeasible" with the technology of 1989 and shows no
# results.  With fewer modes in the control model than in the arm (modes: 2, two torquers) the
# loop goes unstable within 0.01 s: the unmodelled third mode spills over (see README).
name: closed-loop-full-actuation
source: Baruh & Tadikonda, Eq. 30 (Section III, third approach); compare Fig. 11
links:
  - length: 3.657
    mass_per_length: 4.015
    EI: 756.65
    modes: 3
    shape: pinned-free
model:
  kinematics: second-order        # the paper's model, explicit (the defaults are exact):
  kinetic_energy: quadratic       #   second-order field (Eq. 35), energy to quadratic
  orientation_constraints: false  #   order (Eq. 38), no orientation constraints (Eq. 13)
simulation:
  duration: 1.0
  dt: 0.001
controller:
  law: pointwise-optimal
  sample_time: 0.002
  weights: {position: 250000.0, velocity: 1.0, effort: 0.0}  # rho = Q1 h^2/Q2 = 1
  model: full
  modes: 3
  feedback: frame
  delay_steps: 1
  predict: true
reference:
  shape: triangular-velocity
  peak_rate: 1.5
  duration: 0.6
sensors:
  - {kind: encoder}
  - {kind: slope, at: 0.0}
  - {kind: slope, at: 1.8285}
  - {kind: slope, at: 3.657}
actuators:
  - {link: 0, at: 1.2}
  - {link: 0, at: 2.4}
  - {link: 0, at: 3.657}
