# The paper's open problem, answered: the fault-free ISO 3888-1 double lane change at 100 km/h, where
# the paper's linear observers raise false alarms (paper_dlc_100kmh.yaml), with the robust method:
# one extended Kalman filter per sensor on the nonlinear model and adaptive limits. No alarm.
name: robust_dlc_100kmh
description: >
  Fault-free double lane change at 100 km/h (peak |a_y| about 6.8 m/s^2, tyres beyond their linear range)
  diagnosed with the robust method: no false alarm.
vehicle: sedan
maneuver:
  kind: double_lane_change
  speed: 100 km/h
duration: 8 s
seed: 1
diagnosis:
  method: robust
