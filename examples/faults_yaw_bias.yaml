# A 5 deg/s yaw-rate sensor bias from 20 s of log time, in the scenario's faults: format
# (a list; kinds bias, drift, stuck, scale, noise, dropout; values with units).
#
#   diagbench diagnose --vehicle VEHICLE --data examples/track_log.csv --faults examples/faults_yaw_bias.yaml --out DIR
- {sensor: yaw_rate, kind: bias, start: 20 s, magnitude: 5 deg/s}
