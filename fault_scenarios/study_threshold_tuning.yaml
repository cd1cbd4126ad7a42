# Threshold-tuning study: ten-second ISO 3888-1 double lane changes (the paper's manoeuvre) at five entry
# speeds, half of the runs fault-free, the other half with a yaw-rate, roll-rate or lateral-acceleration
# bias of random size starting at a random time. Ready for
#   diagbench tune fault_scenarios/study_threshold_tuning.yaml --out out/tune
# which answers "which thresholds give fewer than one false alarm per 10 h of driving, and which faults
# do they detect within 100 ms?". 24,000 runs hold 12,000 fault-free runs (33 h of driving): enough to
# show 0.1 false alarms per hour at 95 % confidence (about 10,800 runs without a false alarm are needed).
name: study_threshold_tuning
description: >
  Double lane changes at 60-85 km/h, 10 s each; random yaw-rate, roll-rate and lateral-acceleration
  biases and fault-free runs, for threshold tuning.
scenario: paper_dlc_85kmh.yaml
runs: 24000
seed: 2024
batch_size: 1000
axes:
  speed: [60 km/h, 70 km/h, 75 km/h, 80 km/h, 85 km/h]
  duration: [10 s]
  fault.sensor: {choice: [none, ay, yaw_rate, roll_rate], weights: [3, 1, 1, 1]}
  fault.kind: [bias]
  fault.magnitude:
    ay: {choice: [0.3 m/s^2, 0.5 m/s^2, 1 m/s^2, 1.5 m/s^2, 2 m/s^2, 3 m/s^2]}
    yaw_rate: {choice: [1 deg/s, 2 deg/s, 3 deg/s, 5 deg/s, 8 deg/s, 12 deg/s]}
    roll_rate: {choice: [1 deg/s, 2 deg/s, 3 deg/s, 5 deg/s, 8 deg/s, 12 deg/s]}
  fault.start: {uniform: [2 s, 7.5 s]}
tune:
  false_alarm_rate: 0.1 /h        # the target: fewer than one false alarm per 10 h of fault-free driving
  confidence: 0.95
  detect_within: 100 ms
  detection_probability: 0.95
  horizon: 2 s
