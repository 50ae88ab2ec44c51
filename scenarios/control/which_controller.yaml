# "Which controller copes with the elasticity of my arm?" (issue 21): nine controllers on the
# same plant — the seed link on the exact engine, the Fig. 9 triangular reference (1.5 rad/s
# peak in 0.6 s), 3 s — from the paper's deadbeat laws to flexsim's recommended design
# (exact_single.yaml).  Run:  flexsim sweep scenarios/control/which_controller.yaml --out DIR
# The summary table (DIR/summary.csv) and plots answer the question; docs/notes-issue21.md
# lists the numbers.  The paper's laws and encoder PD on the bare link diverge: their rows
# say when (diverged_at_s).  Labels: "paper Fig9" / "paper Fig10" the paper's deadbeat
# pointwise-optimal laws (rigid model; modal model, 1 mode; frame feedback, one sample of delay
# with prediction), "CT30" computed torque at omega = 30 rad/s on the frame angle, "ZVD2" /
# "ZVD7" ZVD shapers on modes 1, 2 / 1, 1, 1, 2, 3, 4, 5, "ZVD10" the robust frozen shaper of
# exact_single.yaml (ZVD at ten frequencies spread around modes 1-5), "PPF" the PPF damping layer, "PD10
# enc" encoder PD at omega = 10 with rigid feedforward, "LQG" law lqg on the 3-mode model,
# "(rec.)" flexsim's recommended design, exact_single.yaml.  (noise_seed differs from case to case only to keep the labelled
# controller mappings distinct: no sensor has noise.)
name: control-which-controller
source: issue 21 (Fig. 9 reference of Baruh & Tadikonda on the exact plant)
links:
  - length: 3.657
    mass_per_length: 4.015
    EI: 756.65
    modes: 3             # the estimator's and the shaper's modal model (the plant is exact)
    shape: pinned-free
model:
  engine: exact
  kinematics: second-order        # the controller's modal model: the paper's
  kinetic_energy: quadratic
  orientation_constraints: false
simulation:
  duration: 3.0
  dt: 0.001
controller:
  law: computed-torque
  omega: 30.0            # [rad/s] closed-loop bandwidth: C1 = 2 zeta omega, C2 = omega^2
  zeta: 1.0
  sample_time: 0.002
  model: rigid
  feedback: frame
reference:
  shape: triangular-velocity
  peak_rate: 1.5
  duration: 0.6
  shaper: {kind: zvd, modes: [1, 1, 1, 2, 3, 4, 5]}
sensors:
  - {kind: encoder}
  - {kind: slope, at: 0.0}
sweep:
  mode: zip
  vary:
    controller:
      "paper Fig9":
        {law: pointwise-optimal, sample_time: 0.002, noise_seed: 1, model: rigid, feedback: frame,
         weights: {position: 250000.0, velocity: 1.0}, delay_steps: 1, predict: true}
      "paper Fig10":
        {law: pointwise-optimal, sample_time: 0.002, noise_seed: 2, model: modal, modes: 1, feedback: frame,
         weights: {position: 250000.0, velocity: 1.0}, delay_steps: 1, predict: true}
      "CT30":
        {law: computed-torque, omega: 30.0, sample_time: 0.002, noise_seed: 3, model: rigid, feedback: frame}
      "CT30 ZVD2":
        {law: computed-torque, omega: 30.0, sample_time: 0.002, noise_seed: 4, model: rigid, feedback: frame}
      "CT30 ZVD2 PPF":
        {law: computed-torque, omega: 30.0, sample_time: 0.002, noise_seed: 5, model: rigid, feedback: frame,
         damping: {kind: ppf, sensor: 1, gain: 0.5}}
      "PD10 enc":
        {law: pd, omega: 10.0, sample_time: 0.002, noise_seed: 6, model: rigid, feedback: encoder}
      "LQG":
        {law: lqg, sample_time: 0.002, noise_seed: 8, model: rigid, feedback: frame,
         lqg: {position: 1.0e+6, rate: 1000.0, modal: 1000.0, modal_rate: 10.0, effort: 0.001,
               process_noise: 0.1}}
      "CT30 ZVD7":
        {law: computed-torque, omega: 30.0, sample_time: 0.002, noise_seed: 7, model: rigid, feedback: frame}
      "CT30 ZVD10 (rec.)":
        {law: computed-torque, omega: 30.0, sample_time: 0.002, noise_seed: 9, model: rigid, feedback: frame}
    reference.shaper:
      - null
      - null
      - null
      - {kind: zvd, modes: [1, 2]}
      - {kind: zvd, modes: [1, 2]}
      - {kind: zvd, modes: [1, 1, 1, 2, 3, 4, 5]}
      - {kind: zvd, modes: [1, 1, 1, 2, 3, 4, 5]}
      - {kind: zvd, modes: [1, 1, 1, 2, 3, 4, 5]}
      - {kind: zvd, frequencies: [11.19, 13.31, 15.83, 22.38, 36.27, 51.29, 72.53, 107.0, 182.9, 279.0]}
  metrics: [max_abs_tracking_error_rad, max_abs_tip_angle_error_rad, residual_tip_vibration_m,
            max_abs_torque_Nm]
