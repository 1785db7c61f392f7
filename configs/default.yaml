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
