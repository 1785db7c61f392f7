# sim-hard: dark, noisy, drifting and off-centre; pans not logged, and driven by joystick
# (random route), not by the thesis's right-most rule.
simulate:
  capture:
    # No pan encoder: pans are only the nominal i * yaw_step_deg.
    log_pan: false
  errors:
    # Stops within 5 cm of the junction centre (m).
    off_centre_m: 0.05
    # Body heading error at each stop, standard deviation (deg).
    arrival_heading_deg: 5.0
    # Camera step error, standard deviation (deg).
    pan_step_deg: 1.0
    # Gyro bias, standard deviation (deg/s): a poorly calibrated gyro.
    imu_bias_deg_s: 0.02
    # Angle random walk (deg per sqrt(s)).
    imu_random_walk_deg_sqrt_s: 0.05
    # Heading sample noise, standard deviation (deg).
    imu_noise_deg: 0.3
    # Odometry scale error, standard deviation (fraction): slipping wheels.
    odometry_scale: 0.05
    # Odometry noise per sqrt(metre) (m).
    odometry_noise_m_sqrt_m: 0.03
    # Range noise, standard deviation (m).
    range_noise_m: 0.02
  route:
    # Joystick-like driving (random), covering every pipe and returning to the entry.
    rule: random
  scene:
    # Deeper deposits at the invert (fraction of the diameter).
    sediment_max: 0.2
render:
  # A weak lamp (linear units at lamp_reference_m).
  lamp_power: 0.45
  # Almost no ambient light (fraction of lamp_power).
  ambient: 0.001
  # Restless auto-exposure between visits (std of log gain).
  exposure_jitter_visit: 0.35
  # Flicker within a visit (std of log gain).
  exposure_jitter_image: 0.08
  # Noisy sensor: read noise (linear units).
  noise_read: 0.012
  # Noisy sensor: shot noise (variance per unit signal).
  noise_shot: 0.003
  # Soft optics (Gaussian blur, pixels).
  blur_sigma_px: 1.0
  # Heavier JPEG compression in the camera (quality 1..100).
  jpeg_quality: 70
