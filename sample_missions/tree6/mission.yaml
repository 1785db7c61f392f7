format: pipetopo.mission/1
name: sim-tree6-s1
robot: simulated-crawler
pipe_diameter_m: 0.2
camera:
  width: 320
  height: 240
  hfov_deg: 90.0
  distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
  occluded_bottom: 0.15
capture: {yaw_step_deg: 30.0, axis_offset_m: 0.03}
logs: {imu: imu.csv, odometry: odometry.csv, range: range.csv}
