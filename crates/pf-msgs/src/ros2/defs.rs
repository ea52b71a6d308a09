//! The `.msg` definitions of the ROS 2 types we read and write, and how a type's full
//! `ros2msg` schema text is put together from them.
//!
//! Field lines are those of the ROS 2 (jazzy) interface files; their comments are left out
//! (tools parse the fields, not the comments). Types of the same package are written without
//! their package, as the `.msg` files do.

/// One `.msg` file: its type and the definitions of the types its fields use.
#[derive(Debug)]
pub struct MsgDef {
    /// The type as written in a `MSG:` line, e.g. `std_msgs/Header`.
    pub name: &'static str,
    /// The `.msg` text, ending in a newline.
    pub text: &'static str,
    /// The message types its fields use directly.
    pub deps: &'static [&'static MsgDef],
}

/// The line of 80 `=` rosbag2 puts before each dependency.
pub const SEPARATOR: &str =
    "================================================================================\n";

impl MsgDef {
    /// The full schema text as rosbag2 records it: this definition first, then every type
    /// it uses (depth first, each once), each after [`SEPARATOR`] and a `MSG: pkg/Type` line.
    pub fn full_text(&'static self) -> String {
        let mut seen: Vec<&'static str> = vec![self.name];
        let mut order = Vec::new();
        collect(self, &mut seen, &mut order);
        let mut text = String::from(self.text);
        for dep in order {
            text.push_str(SEPARATOR);
            text.push_str("MSG: ");
            text.push_str(dep.name);
            text.push('\n');
            text.push_str(dep.text);
        }
        text
    }
}

fn collect(def: &'static MsgDef, seen: &mut Vec<&'static str>, order: &mut Vec<&'static MsgDef>) {
    for dep in def.deps {
        if !seen.contains(&dep.name) {
            seen.push(dep.name);
            order.push(dep);
            collect(dep, seen, order);
        }
    }
}

/// `builtin_interfaces/msg/Time`.
pub static TIME: MsgDef = MsgDef {
    name: "builtin_interfaces/Time",
    text: "int32 sec\nuint32 nanosec\n",
    deps: &[],
};
/// `std_msgs/msg/Header`.
pub static HEADER: MsgDef = MsgDef {
    name: "std_msgs/Header",
    text: "builtin_interfaces/Time stamp\nstring frame_id\n",
    deps: &[&TIME],
};
/// `std_msgs/msg/String`.
pub static STRING: MsgDef = MsgDef {
    name: "std_msgs/String",
    text: "string data\n",
    deps: &[],
};
/// `geometry_msgs/msg/Vector3`.
pub static VECTOR3: MsgDef = MsgDef {
    name: "geometry_msgs/Vector3",
    text: "float64 x\nfloat64 y\nfloat64 z\n",
    deps: &[],
};
/// `geometry_msgs/msg/Point`.
pub static POINT: MsgDef = MsgDef {
    name: "geometry_msgs/Point",
    text: "float64 x\nfloat64 y\nfloat64 z\n",
    deps: &[],
};
/// `geometry_msgs/msg/Quaternion` (with the default values of its `.msg` file).
pub static QUATERNION: MsgDef = MsgDef {
    name: "geometry_msgs/Quaternion",
    text: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    deps: &[],
};
/// `geometry_msgs/msg/Pose`.
pub static POSE: MsgDef = MsgDef {
    name: "geometry_msgs/Pose",
    text: "Point position\nQuaternion orientation\n",
    deps: &[&POINT, &QUATERNION],
};
/// `geometry_msgs/msg/PoseStamped`.
pub static POSE_STAMPED: MsgDef = MsgDef {
    name: "geometry_msgs/PoseStamped",
    text: "std_msgs/Header header\nPose pose\n",
    deps: &[&HEADER, &POSE],
};
/// `geometry_msgs/msg/PoseWithCovariance`.
pub static POSE_WITH_COVARIANCE: MsgDef = MsgDef {
    name: "geometry_msgs/PoseWithCovariance",
    text: "Pose pose\nfloat64[36] covariance\n",
    deps: &[&POSE],
};
/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub static POSE_WITH_COVARIANCE_STAMPED: MsgDef = MsgDef {
    name: "geometry_msgs/PoseWithCovarianceStamped",
    text: "std_msgs/Header header\nPoseWithCovariance pose\n",
    deps: &[&HEADER, &POSE_WITH_COVARIANCE],
};
/// `geometry_msgs/msg/PoseArray`.
pub static POSE_ARRAY: MsgDef = MsgDef {
    name: "geometry_msgs/PoseArray",
    text: "std_msgs/Header header\nPose[] poses\n",
    deps: &[&HEADER, &POSE],
};
/// `geometry_msgs/msg/Transform`.
pub static TRANSFORM: MsgDef = MsgDef {
    name: "geometry_msgs/Transform",
    text: "Vector3 translation\nQuaternion rotation\n",
    deps: &[&VECTOR3, &QUATERNION],
};
/// `geometry_msgs/msg/TransformStamped`.
pub static TRANSFORM_STAMPED: MsgDef = MsgDef {
    name: "geometry_msgs/TransformStamped",
    text: "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    deps: &[&HEADER, &TRANSFORM],
};
/// `geometry_msgs/msg/Twist`.
pub static TWIST: MsgDef = MsgDef {
    name: "geometry_msgs/Twist",
    text: "Vector3 linear\nVector3 angular\n",
    deps: &[&VECTOR3],
};
/// `geometry_msgs/msg/TwistWithCovariance`.
pub static TWIST_WITH_COVARIANCE: MsgDef = MsgDef {
    name: "geometry_msgs/TwistWithCovariance",
    text: "Twist twist\nfloat64[36] covariance\n",
    deps: &[&TWIST],
};
/// `sensor_msgs/msg/LaserScan`.
pub static LASER_SCAN: MsgDef = MsgDef {
    name: "sensor_msgs/LaserScan",
    text: "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
           float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n\
           float32[] ranges\nfloat32[] intensities\n",
    deps: &[&HEADER],
};
/// `nav_msgs/msg/Odometry`.
pub static ODOMETRY: MsgDef = MsgDef {
    name: "nav_msgs/Odometry",
    text: "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
           geometry_msgs/TwistWithCovariance twist\n",
    deps: &[&HEADER, &POSE_WITH_COVARIANCE, &TWIST_WITH_COVARIANCE],
};
/// `nav_msgs/msg/MapMetaData`.
pub static MAP_META_DATA: MsgDef = MsgDef {
    name: "nav_msgs/MapMetaData",
    text: "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\n\
           geometry_msgs/Pose origin\n",
    deps: &[&TIME, &POSE],
};
/// `nav_msgs/msg/OccupancyGrid`.
pub static OCCUPANCY_GRID: MsgDef = MsgDef {
    name: "nav_msgs/OccupancyGrid",
    text: "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
    deps: &[&HEADER, &MAP_META_DATA],
};
/// `tf2_msgs/msg/TFMessage`.
pub static TF_MESSAGE: MsgDef = MsgDef {
    name: "tf2_msgs/TFMessage",
    text: "geometry_msgs/TransformStamped[] transforms\n",
    deps: &[&TRANSFORM_STAMPED],
};
/// `nav2_msgs/msg/Particle`.
pub static PARTICLE: MsgDef = MsgDef {
    name: "nav2_msgs/Particle",
    text: "geometry_msgs/Pose pose\nfloat64 weight\n",
    deps: &[&POSE],
};
/// `nav2_msgs/msg/ParticleCloud`.
pub static PARTICLE_CLOUD: MsgDef = MsgDef {
    name: "nav2_msgs/ParticleCloud",
    text: "std_msgs/Header header\nParticle[] particles\n",
    deps: &[&HEADER, &PARTICLE],
};
