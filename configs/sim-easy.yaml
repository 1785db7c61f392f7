# sim-easy: a careful robot in clean, well-lit pipes. Small errors everywhere; a first check
# that a configuration works before trying sim-realistic and sim-hard.
simulate:
  errors:
    # Stops within 1 cm of the junction centre (m).
    off_centre_m: 0.01
    # Body heading error at each stop, standard deviation (deg).
    arrival_heading_deg: 0.5
    # Camera step error, standard deviation (deg).
    pan_step_deg: 0.1
    # Logged pan error, standard deviation (deg).
    pan_log_deg: 0.02
    # Gyro bias, standard deviation (deg/s).
    imu_bias_deg_s: 0.0005
    # Angle random walk (deg per sqrt(s)).
    imu_random_walk_deg_sqrt_s: 0.003
    # Heading sample noise, standard deviation (deg).
    imu_noise_deg: 0.02
    # Odometry scale error, standard deviation (fraction).
    odometry_scale: 0.003
    # Odometry noise per sqrt(metre) (m).
    odometry_noise_m_sqrt_m: 0.002
    # Range noise, standard deviation (m).
    range_noise_m: 0.002
render:
  # Brighter lamp (linear units at lamp_reference_m).
  lamp_power: 1.3
  # Steady auto-exposure between visits (std of log gain).
  exposure_jitter_visit: 0.05
  # Steady exposure within a visit (std of log gain).
  exposure_jitter_image: 0.01
  # Clean sensor: read noise (linear units).
  noise_read: 0.002
  # Clean sensor: shot noise (variance per unit signal).
  noise_shot: 0.0003
