"""ROS 2 message definitions (ros2msg, as rosbag2 stores them) of the mission form's types.

Taken once from rosbags' ROS 2 Humble type store (``typestore.generate_msgdef``); a schema is the
type's own definition followed by each type it uses, after a separator line and ``MSG: <type>``,
as rosbag2 writes it. The RIHS01 type hashes are what ROS 2 Iron and later write into
metadata.yaml. tests/mission/test_rosbag2.py checks both against rosbags, so a drift is caught.
"""

SEPARATOR = "=" * 80 + "\n"

# The fields of every type (one line each), by the name used in definitions (pkg/Type).
DEFINITIONS: dict[str, tuple[str, ...]] = {
    "sensor_msgs/CompressedImage": (
        "std_msgs/Header header",
        "string format",
        "uint8[] data",
    ),
    "std_msgs/Header": (
        "builtin_interfaces/Time stamp",
        "string frame_id",
    ),
    "builtin_interfaces/Time": (
        "int32 sec",
        "uint32 nanosec",
    ),
    "sensor_msgs/Image": (
        "std_msgs/Header header",
        "uint32 height",
        "uint32 width",
        "string encoding",
        "uint8 is_bigendian",
        "uint32 step",
        "uint8[] data",
    ),
    "sensor_msgs/CameraInfo": (
        "std_msgs/Header header",
        "uint32 height",
        "uint32 width",
        "string distortion_model",
        "float64[] d",
        "float64[9] k",
        "float64[9] r",
        "float64[12] p",
        "uint32 binning_x",
        "uint32 binning_y",
        "sensor_msgs/RegionOfInterest roi",
    ),
    "sensor_msgs/RegionOfInterest": (
        "uint32 x_offset",
        "uint32 y_offset",
        "uint32 height",
        "uint32 width",
        "bool do_rectify",
    ),
    "sensor_msgs/JointState": (
        "std_msgs/Header header",
        "string[] name",
        "float64[] position",
        "float64[] velocity",
        "float64[] effort",
    ),
    "sensor_msgs/Imu": (
        "std_msgs/Header header",
        "geometry_msgs/Quaternion orientation",
        "float64[9] orientation_covariance",
        "geometry_msgs/Vector3 angular_velocity",
        "float64[9] angular_velocity_covariance",
        "geometry_msgs/Vector3 linear_acceleration",
        "float64[9] linear_acceleration_covariance",
    ),
    "geometry_msgs/Quaternion": (
        "float64 x",
        "float64 y",
        "float64 z",
        "float64 w",
    ),
    "geometry_msgs/Vector3": (
        "float64 x",
        "float64 y",
        "float64 z",
    ),
    "nav_msgs/Odometry": (
        "std_msgs/Header header",
        "string child_frame_id",
        "geometry_msgs/PoseWithCovariance pose",
        "geometry_msgs/TwistWithCovariance twist",
    ),
    "geometry_msgs/PoseWithCovariance": (
        "geometry_msgs/Pose pose",
        "float64[36] covariance",
    ),
    "geometry_msgs/Pose": (
        "geometry_msgs/Point position",
        "geometry_msgs/Quaternion orientation",
    ),
    "geometry_msgs/Point": (
        "float64 x",
        "float64 y",
        "float64 z",
    ),
    "geometry_msgs/TwistWithCovariance": (
        "geometry_msgs/Twist twist",
        "float64[36] covariance",
    ),
    "geometry_msgs/Twist": (
        "geometry_msgs/Vector3 linear",
        "geometry_msgs/Vector3 angular",
    ),
    "sensor_msgs/Range": (
        "uint8 ULTRASOUND=0",
        "uint8 INFRARED=1",
        "std_msgs/Header header",
        "uint8 radiation_type",
        "float32 field_of_view",
        "float32 min_range",
        "float32 max_range",
        "float32 range",
    ),
}

# Each mission type and the types its definition uses, in rosbag2's order.
USES: dict[str, tuple[str, ...]] = {
    "sensor_msgs/msg/CompressedImage": ("std_msgs/Header", "builtin_interfaces/Time"),
    "sensor_msgs/msg/Image": ("std_msgs/Header", "builtin_interfaces/Time"),
    "sensor_msgs/msg/CameraInfo": (
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "sensor_msgs/RegionOfInterest",
    ),
    "sensor_msgs/msg/JointState": ("std_msgs/Header", "builtin_interfaces/Time"),
    "sensor_msgs/msg/Imu": (
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Quaternion",
        "geometry_msgs/Vector3",
    ),
    "nav_msgs/msg/Odometry": (
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3",
    ),
    "sensor_msgs/msg/Range": ("std_msgs/Header", "builtin_interfaces/Time"),
}

RIHS01: dict[str, str] = {
    "sensor_msgs/msg/CompressedImage": (
        "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a"
    ),
    "sensor_msgs/msg/Image": "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47",
    "sensor_msgs/msg/CameraInfo": "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
    "sensor_msgs/msg/JointState": "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "sensor_msgs/msg/Imu": "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "sensor_msgs/msg/Range": "RIHS01_9430b1915b94d4268ff903679e8ecd09b6a67d331bd028738ec1eeb592891ebd",
}


def schema_text(type_name: str) -> str:
    """The concatenated ros2msg definition of ``type_name`` (``pkg/msg/Type``)."""

    def text(name: str) -> str:
        return "".join(line + "\n" for line in DEFINITIONS[name])

    own = text(type_name.replace("/msg/", "/"))
    return own + "".join(f"{SEPARATOR}MSG: {used}\n{text(used)}" for used in USES[type_name])


SCHEMAS: dict[str, str] = {name: schema_text(name) for name in USES}
