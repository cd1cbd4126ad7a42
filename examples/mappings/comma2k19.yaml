# Mapping for the comma2k19 example segment (a folder of per-channel NumPy arrays, each NAME.npy with its
# own time base NAME_t.npy; see /work/shared/data/comma2k19-example/README.md) to the canonical signals of
# diagbench (ISO 8855: x forward, y left, z up; steer, ay and yaw rate positive to the left; roll rate
# positive right side down).
#
#   diagbench compare --vehicle sedan --data <folder> --mapping examples/mappings/comma2k19.yaml --out out/c
#   python examples/comma2k19_to_csv.py <folder> out/comma2k19.csv
#
# The folder is read as it comes: the channels used are put on one uniform grid (the IMU's own time
# stamps, 104.4 Hz, uniform within 1 %; the CAN channels at about 89 Hz with jitter interpolated
# linearly onto it; the span all channels cover), and every step is said as a note.
#
# The phone's device frame, as the data show it: x forward, y right, z down.
#   * gravity: the accelerometer reads about (-0.57, -0.13, -9.66) m/s^2 on average, so z points down
#     (an accelerometer at rest reads +g on an axis pointing up) and the phone is tilted by about 3.4 deg
#     in pitch and 0.8 deg in roll: the rotation is NOT corrected here (the phone's mounting is unknown;
#     estimate it with explain's imu_misalignment effect);
#   * yaw: gyro axis z follows speed x steering-wheel angle with correlation -0.91 (0.5 Hz low-pass;
#     -0.67 raw), so the yaw rate (z up) is -gyro z;
#   * lateral: accelerometer y against speed x yaw rate: correlation -0.82 (low-pass), ratio 1.1, so
#     ay (y left) is -accelerometer y;
#   * longitudinal: accelerometer x follows d(speed)/dt (correlation +0.32): x points forward;
#   * roll: about x, which both frames share: roll rate is +gyro x (a right-handed frame turned by 180 deg
#     about x keeps the sign of the rotation about x).
# The CAN steering-wheel angle is in degrees, positive to the left (it follows the yaw rate's sign),
# quantised to 0.1 deg; the CAN speed is in m/s.
format: npy
# Not in the data set: the Toyota RAV4's overall steering ratio must come from its specification.
# 15 is an assumption of this example (the data give steering-wheel angle / curvature of 59-75 m at
# 8-20 m/s, i.e. ratio x (wheelbase 2.66 m + understeer)); it overrides the vehicle file's ratio.
steering_ratio: 15.0
columns:
  speed: {column: can_speed, unit: m/s}
  steering_wheel: {column: can_steering_angle, unit: deg}
  yaw_rate: {column: imu_gyro.z, unit: rad/s, sign: -1}
  roll_rate: {column: imu_gyro.x, unit: rad/s}
  ay: {column: imu_accelerometer.y, unit: m/s^2, sign: -1}
