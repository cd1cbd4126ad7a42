# Thresholds tuned on measured logs: three fault-free 30 s logs of one car (examples/logs/, made by
# examples/make_study_logs.py) are the base instead of a scenario; biases of the study's magnitudes are
# injected onto the logged signals at drawn times. Ready for
#   diagbench tune fault_scenarios/study_tune_on_logs.yaml --out out/tune_logs
# which recommends thresholds from the logs' fault-free windows (exposure: the hours of logged driving)
# and cross-validates them leave-one-log-out. 1.5 min of logs can only show a large rate (the target
# below); 0.1 false alarms per hour at 95 % needs about 30 h of fault-free logs.
name: study_tune_on_logs
description: >
  Three fault-free logs of the sedan (random steer, 54-90 km/h, a rolling accelerometer the model
  lacks); random-time biases on a_y, yaw rate and roll rate; thresholds tuned and cross-validated over logs.
base:
  logs: [../examples/logs/day1_*.csv]
  vehicle: sedan
  settle: 0.5 s
  window: 5 s
runs: 90
seed: 2027
axes:
  fault.sensor: {choice: [ay, yaw_rate, roll_rate]}
  fault.kind: [bias]
  fault.magnitude:
    ay: {choice: [0.5 m/s^2, 1 m/s^2, 2 m/s^2]}
    yaw_rate: {choice: [1 deg/s, 2 deg/s, 5 deg/s]}
    roll_rate: {choice: [2 deg/s, 3 deg/s, 5 deg/s]}
tune:
  false_alarm_rate: 300 /h        # what 1.5 min of logs can show (see above)
  confidence: 0.95
  detect_within: 100 ms
  detection_probability: 0.95
  horizon: 1 s
