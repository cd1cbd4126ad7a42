# Tuning study of the robust method (issue 10): ten-second ISO 3888-1 double lane changes at 80-120 km/h,
# where the paper's fixed thresholds false-alarm from model error (the tyres leave their linear range),
# half of the runs fault-free, the other half with a yaw-rate, roll-rate or lateral-acceleration bias of
# random size starting at a random time. Ready for
#   diagbench tune fault_scenarios/study_robust_tuning.yaml --out out/tune_robust
# which recommends each sensor's k_sigma (the adaptive limit k_sigma x std + floor, in standard
# deviations of the residual) for fewer than one false alarm per 10 h of driving, and shows which faults
# they detect within 100 ms. 22,000 runs hold about 11,000 fault-free runs: enough to show 0.1 false
# alarms per hour at 95 % confidence (10,785 runs without a false alarm are needed).
name: study_robust_tuning
description: >
  Robust method: double lane changes at 80-120 km/h, 10 s each; random yaw-rate, roll-rate and
  lateral-acceleration biases and fault-free runs, for tuning k_sigma per sensor.
scenario: robust_dlc_100kmh.yaml
runs: 22000
seed: 2025
batch_size: 500
axes:
  speed: [80 km/h, 90 km/h, 100 km/h, 110 km/h, 120 km/h]
  duration: [10 s]
  fault.sensor: {choice: [none, ay, yaw_rate, roll_rate], weights: [3, 1, 1, 1]}
  fault.kind: [bias]
  fault.magnitude:
    ay: {choice: [0.2 m/s^2, 0.3 m/s^2, 0.5 m/s^2, 1 m/s^2, 2 m/s^2, 3 m/s^2]}
    yaw_rate: {choice: [0.5 deg/s, 1 deg/s, 2 deg/s, 3 deg/s, 5 deg/s, 12 deg/s]}
    roll_rate: {choice: [0.5 deg/s, 1 deg/s, 2 deg/s, 3 deg/s, 5 deg/s, 12 deg/s]}
  fault.start: {uniform: [2 s, 7.5 s]}
tune:
  false_alarm_rate: 0.1 /h        # the target: fewer than one false alarm per 10 h of fault-free driving
  confidence: 0.95
  detect_within: 100 ms
  detection_probability: 0.95
  horizon: 2 s
