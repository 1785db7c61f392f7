# sim-realistic: errors of a small crawler with a MEMS gyro and wheel encoders, as in the
# thesis's real-robot runs; JPEG-compressed camera output.
simulate:
  errors:
    # Stops within 3 cm of the junction centre (m).
    off_centre_m: 0.03
    # Body heading error at each stop, standard deviation (deg).
    arrival_heading_deg: 2.0
    # Camera step error, standard deviation (deg).
    pan_step_deg: 0.5
    # Logged pan error, standard deviation (deg).
    pan_log_deg: 0.1
    # Gyro bias, standard deviation (deg/s).
    imu_bias_deg_s: 0.005
    # Angle random walk (deg per sqrt(s)).
    imu_random_walk_deg_sqrt_s: 0.02
    # Heading sample noise, standard deviation (deg).
    imu_noise_deg: 0.1
    # Odometry scale error, standard deviation (fraction): wheel wear, slip.
    odometry_scale: 0.02
    # Odometry noise per sqrt(metre) (m).
    odometry_noise_m_sqrt_m: 0.01
    # Range noise, standard deviation (m).
    range_noise_m: 0.01
render:
  # The camera delivers JPEG (quality 1..100).
  jpeg_quality: 85
