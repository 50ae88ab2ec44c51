# Sensor count for the closed loop (Baruh & Tadikonda, Sec. V, Figs. 10-11): 1, 2 and 3 slope
# (strain) sensors with their rates on the 3-mode link, the control model (Eq. 54) carrying as
# many modes as there are sensors, modal coordinates by B_M^-1 (Eqs. 62-63), pointwise-optimal
# law with the one-sample delay predicted (Eq. 25).  One sensor at the pin is Fig. 10, three
# (pin, middle, tip) are Fig. 11; two take the pin and the tip.  The tables and plots show the
# max and RMS tracking error (theta_a - theta) against the sensor set.
#
# A sensor list cannot be a start:stop:count range: each case is a list value of `sensors`,
# given as a mapping label -> list (the label names the case in summary.csv and the plots), and
# zipped with `controller.modes`.  Each sensor set is its own structure (its own batch).
name: sweep-sensor-count
source: Baruh & Tadikonda, Figs. 10-12 (Section V)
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
  sample_time: 0.002    # [s]
  weights: {position: 250000.0, velocity: 1.0, effort: 0.0}  # rho = Q1 h^2/Q2 = 1
  model: modal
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
sweep:
  mode: zip
  vary:
    sensors:
      "1 (pin)":
        - {kind: encoder}
        - {kind: slope, at: 0.0}
      "2 (pin, tip)":
        - {kind: encoder}
        - {kind: slope, at: 0.0}
        - {kind: slope, at: 3.657}
      "3 (pin, middle, tip)":
        - {kind: encoder}
        - {kind: slope, at: 0.0}
        - {kind: slope, at: 1.8285}
        - {kind: slope, at: 3.657}
    controller.modes: [1, 2, 3]
  metrics: [max_abs_tracking_error_rad, rms_tracking_error_rad, max_abs_tip_deflection_m,
            max_abs_torque_Nm]
