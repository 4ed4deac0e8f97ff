//! The ROS 2 messages the bridge publishes, declared as their CDR layout (fields in the order of
//! the `.msg` files; serde over CDR gives the bytes a ROS 2 node expects), with each type's
//! DDS type name and its `ros2msg` schema text (the form `ros2 bag` stores in an MCAP file).

use serde::Serialize;

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the Unix epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds past `sec`, `0..1_000_000_000`.
    pub nanosec: u32,
}

impl Time {
    /// The time `nanos` nanoseconds after the Unix epoch (clamped to the message's range).
    pub fn from_unix_nanos(nanos: i128) -> Self {
        let nanos = nanos.clamp(0, i128::from(i32::MAX) * 1_000_000_000 + 999_999_999);
        Time { sec: (nanos / 1_000_000_000) as i32, nanosec: (nanos % 1_000_000_000) as u32 }
    }

    /// Nanoseconds since the Unix epoch.
    pub fn unix_nanos(&self) -> u64 {
        self.sec.max(0) as u64 * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Header {
    /// When the data was taken (host clock).
    pub stamp: Time,
    /// The coordinate frame of the data.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`, metres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Point {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// z, m.
    pub z: f64,
}

/// `geometry_msgs/msg/PointStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PointStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The point.
    pub point: Point,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Quaternion = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PoseArray {
    /// Stamp and frame.
    pub header: Header,
    /// The poses.
    pub poses: Vec<Pose>,
}

/// `std_msgs/msg/MultiArrayDimension`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct MultiArrayDimension {
    /// What the dimension is (here: its name and the unit).
    pub label: String,
    /// Entries along it.
    pub size: u32,
    /// Entries from one step along it to the next, including the inner dimensions.
    pub stride: u32,
}

/// `std_msgs/msg/MultiArrayLayout`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct MultiArrayLayout {
    /// Outermost first.
    pub dim: Vec<MultiArrayDimension>,
    /// Entries before the data starts.
    pub data_offset: u32,
}

/// `std_msgs/msg/Float32MultiArray`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Float32MultiArray {
    /// The shape.
    pub layout: MultiArrayLayout,
    /// The values, row-major.
    pub data: Vec<f32>,
}

/// `std_msgs/msg/Bool`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Bool {
    /// The value.
    pub data: bool,
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct KeyValue {
    /// Name of the value.
    pub key: String,
    /// The value as text.
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct DiagnosticStatus {
    /// [`DiagnosticStatus::OK`], [`DiagnosticStatus::WARN`], [`DiagnosticStatus::ERROR`] or
    /// [`DiagnosticStatus::STALE`].
    pub level: u8,
    /// What is diagnosed.
    pub name: String,
    /// A one-line summary.
    pub message: String,
    /// The hardware (here: the port).
    pub hardware_id: String,
    /// The figures.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// All is well.
    pub const OK: u8 = 0;
    /// Something is off.
    pub const WARN: u8 = 1;
    /// Something is wrong.
    pub const ERROR: u8 = 2;
    /// No recent data.
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DiagnosticArray {
    /// Stamp (the frame is empty).
    pub header: Header,
    /// One status per diagnosed part.
    pub status: Vec<DiagnosticStatus>,
}

/// A message type's names: ROS package and type, and its `ros2msg` schema (the type's `.msg`
/// text followed by every type it uses, as `ros2 bag` writes it into MCAP).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MessageType {
    /// ROS package, e.g. `geometry_msgs`.
    pub package: &'static str,
    /// Type name, e.g. `PointStamped`.
    pub name: &'static str,
    /// The `ros2msg` schema text.
    pub schema: &'static str,
}

impl MessageType {
    /// `package/msg/Name`, the schema name MCAP files and `ros2 topic` use.
    pub fn ros_name(&self) -> String {
        format!("{}/msg/{}", self.package, self.name)
    }

    /// `package::msg::dds_::Name_`, the name on the DDS wire.
    pub fn dds_name(&self) -> String {
        format!("{}::msg::dds_::{}_", self.package, self.name)
    }
}

/// Joins a top-level definition and its dependencies with the separator `ros2 bag` uses.
macro_rules! schema {
    ($top:expr $(, $dep:expr)*) => {
        concat!($top $(, "\n================================================================================\n", $dep)*)
    };
}

/// `geometry_msgs/msg/PointStamped`.
pub const POINT_STAMPED: MessageType = MessageType {
    package: "geometry_msgs",
    name: "PointStamped",
    schema: schema!(
        "std_msgs/Header header\nPoint point",
        "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id",
        "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec",
        "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"
    ),
};

/// `geometry_msgs/msg/PoseArray`.
pub const POSE_ARRAY: MessageType = MessageType {
    package: "geometry_msgs",
    name: "PoseArray",
    schema: schema!(
        "std_msgs/Header header\nPose[] poses",
        "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id",
        "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec",
        "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation",
        "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z",
        "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"
    ),
};

/// `std_msgs/msg/Float32MultiArray`.
pub const FLOAT32_MULTI_ARRAY: MessageType = MessageType {
    package: "std_msgs",
    name: "Float32MultiArray",
    schema: schema!(
        "MultiArrayLayout layout\nfloat32[] data",
        "MSG: std_msgs/MultiArrayLayout\nMultiArrayDimension[] dim\nuint32 data_offset",
        "MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride"
    ),
};

/// `std_msgs/msg/Bool`.
pub const BOOL: MessageType = MessageType { package: "std_msgs", name: "Bool", schema: "bool data" };

/// `diagnostic_msgs/msg/DiagnosticArray`.
pub const DIAGNOSTIC_ARRAY: MessageType = MessageType {
    package: "diagnostic_msgs",
    name: "DiagnosticArray",
    schema: schema!(
        "std_msgs/Header header\nDiagnosticStatus[] status",
        "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id",
        "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec",
        "MSG: diagnostic_msgs/DiagnosticStatus\nbyte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values",
        "MSG: diagnostic_msgs/KeyValue\nstring key\nstring value"
    ),
};

/// The CDR bytes of `message` as a ROS 2 node sends them and `ros2 bag` stores them: the
/// 4-byte encapsulation header (CDR, little endian) and the little-endian body.
#[cfg(feature = "dds")]
pub fn cdr_bytes<T: Serialize>(message: &T) -> Vec<u8> {
    let mut bytes = vec![0x00, 0x01, 0x00, 0x00];
    // The messages are plain structs of numbers, strings and sequences: serialising them cannot
    // fail.
    let body = rustdds::cdr_encoding::to_vec::<T, byteorder::LittleEndian>(message).expect("plain message serialises");
    bytes.extend_from_slice(&body);
    bytes
}
