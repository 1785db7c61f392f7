# pipetopo default configuration: every tunable of every stage, with its meaning and unit.
# A partial YAML given with --config is merged over this file; --set section.key=value applies
# last. Unknown keys are an error. Angles are degrees, lengths metres, times seconds.

mission:
  # MCAP form: a new visit begins where two consecutive images are more than this apart (s).
  visit_gap_s: 3.0
  # Largest image (width x height, pixels) that is ever decoded; checked from the file header
  # first, so a decompression bomb is refused before it is decoded.
  max_image_pixels: 25000000
  # MCAP form: topic names (contract section 1b).
  topics:
    # sensor_msgs/msg/CompressedImage (png or jpeg): the images.
    image_compressed: /camera/image/compressed
    # sensor_msgs/msg/Image (mono8, rgb8, bgr8): the images, if there is no compressed topic.
    image_raw: /camera/image_raw
    # sensor_msgs/msg/CameraInfo: intrinsics, where mission.yaml has no camera.
    camera_info: /camera/camera_info
    # sensor_msgs/msg/JointState, position[0] in rad: camera pan per image.
    pan: /camera/pan
    # sensor_msgs/msg/Imu: heading from orientation, else integrated angular_velocity.z.
    imu: /imu
    # nav_msgs/msg/Odometry: path length is the length of the pose track.
    odometry: /odom
    # sensor_msgs/msg/Range: the forward time-of-flight range.
    range_front: /range/front
    # sensor_msgs/msg/Range: the left time-of-flight range.
    range_left: /range/left
    # sensor_msgs/msg/Range: the right time-of-flight range.
    range_right: /range/right

render:
  # Simulator renderer: a lamp at the camera lights the pipe walls (Lambertian); values below
  # are linear radiance units where a white wall at lamp_reference_m, lit head-on, is lamp_power.
  # Lamp radiance on a surface lamp_reference_m away, at normal incidence (linear units).
  lamp_power: 1.0
  # Distance at which the lamp gives lamp_power (m).
  lamp_reference_m: 0.1
  # Lamp fall-off: irradiance goes as (lamp_reference_m / distance) ** falloff_exponent (2 = inverse square).
  falloff_exponent: 2.0
  # Lamp beam shape: irradiance times cos(angle off the optical axis) ** this (0 = uniform).
  lamp_beam_exponent: 1.0
  # Ambient light as a fraction of lamp_power, reaching every surface regardless of distance.
  ambient: 0.004
  # Camera gain applied to radiance before gamma (dimensionless).
  exposure: 1.0
  # Standard deviation of the log exposure change between visits (auto-exposure; dimensionless).
  exposure_jitter_visit: 0.15
  # Standard deviation of the log exposure change between images of one visit (dimensionless).
  exposure_jitter_image: 0.03
  # Display gamma: output = linear ** (1 / gamma).
  gamma: 2.2
  # Vignetting strength: 0 none, 1 full cos^4 fall-off towards the image corners.
  vignetting: 0.5
  # Optical blur, Gaussian standard deviation (pixels; 0 = none).
  blur_sigma_px: 0.6
  # Sensor read noise, standard deviation in linear units (0..1 full scale).
  noise_read: 0.004
  # Sensor shot noise: variance added per unit of linear signal (linear units).
  noise_shot: 0.0008
  # JPEG quality of the delivered images, 1..100 (0 = no compression, lossless PNG).
  jpeg_quality: 0
  # Height of the optical centre above the pipe axis (m; negative = below the axis).
  camera_height_m: 0.0
  # Scale of every texture feature size (aggregate, bricks, mottling; dimensionless).
  texture_scale: 1.0
  # Scale of every material's texture contrast (dimensionless).
  texture_contrast: 1.0
  # Darkening at the centre of a pipe joint (fraction of the wall albedo removed, 0..1).
  joint_depth: 0.6
  # Width of a pipe joint's dark ring along the pipe axis (m).
  joint_width_m: 0.008
  # Albedo of deposits at the invert relative to a mid-grey wall (dimensionless).
  sediment_albedo: 0.35
  # Grey level of the robot body silhouette in the occluded bottom rows (linear, 0..1).
  body_level: 0.02

stitch:
  # Panorama method: cylinder (undistort, cylinder warp, NCC alignment by FFT, loop closure,
  # exposure compensation, feathered seams) | thesis (the thesis's Algorithm 5 baseline).
  method: cylinder
  # Panorama scale in pixels per degree of heading; null = the camera's own resolution at the
  # optical axis (fx * pi / 180). Rounded so that one turn is a whole number of pixels.
  px_per_deg: null
  # Half-width of the search window around the nominal pan step when pans are not logged (deg).
  search_deg: 8.0
  # Half-width of the search window around a logged pan step (deg).
  search_logged_deg: 3.0
  # Smallest overlap between two images that is aligned; less keeps the nominal step (deg).
  min_overlap_deg: 4.0
  # Smallest peak NCC (-1..1) accepted as a match; weaker keeps the nominal step and warns.
  min_ncc: 0.2
  # Rows averaged together before alignment (1 = none); speed, without losing horizontal detail.
  align_row_bin: 4
  # Gaussian noise blur before alignment, standard deviation (cylinder pixels; 0 = none).
  smooth_px: 1.0
  # High-pass before alignment: subtract a Gaussian blur of this standard deviation (deg), so
  # what turns with the camera (lamp beam, vignetting) does not pull the match to zero shift.
  highpass_deg: 2.0
  # Fit one exposure gain per image over the overlaps (true/false).
  exposure_compensation: true
  # Feather the seams (blend weight grows with distance from an image's edge); false = average.
  feather: true
  # A loop residual (aligned steps minus 360°) larger than this gives a warning (deg).
  max_loop_residual_deg: 3.0
  # An image whose grey-level standard deviation is below this is blank and left out (0..1).
  blank_std: 0.004
  # An image with more than this fraction of pixels at full scale is saturated and left out.
  saturated_fraction: 0.5
  # thesis method: width of the matched strip of each new image, as a fraction of the nominal
  # overlap with the previous image (0..1).
  thesis_template_fraction: 0.8

exits:
  # Exit detector: profile (circular darkness profile over heading, multi-scale, sub-degree)
  # | template (the thesis's Algorithm 7 baseline: blurred panorama, NCC with an exit template).
  method: profile
  # profile: half-height of the band of elevations around the horizon that is averaged per
  # heading (deg); the open ends of pipes all lie on the horizon.
  band_deg: 10.0
  # profile: circular smoothing scales of the profile, Gaussian standard deviations (deg); the
  # first finds candidate exits, later (finer) ones place them.
  smooth_deg: [2.0, 0.5]
  # profile: smallest depth of an exit, its darkening relative to the walls either side
  # (natural log of the brightness ratio; 0.7 = half as bright).
  min_depth: 0.7
  # profile: narrowest exit, width at half depth (deg).
  min_width_deg: 3.0
  # Exits closer than this are one exit (deg).
  min_separation_deg: 12.0
  # Headings where less than this fraction of the band is valid are not searched (0..1).
  min_valid_fraction: 0.5
  # template: width of the exit template (deg).
  template_width_deg: 30.0
  # template: height of the exit template (deg of elevation).
  template_height_deg: 20.0
  # template: Gaussian blur of the panorama before matching, standard deviation (pixels).
  template_blur_px: 3.0
  # template: smallest NCC (-1..1) of a detected exit.
  template_threshold: 0.4
