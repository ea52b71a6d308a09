//! The messages of a CARMEN log, in the log's own units (metres, radians, seconds).

/// A planar pose, metres and radians.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
}

/// The three fields that end most CARMEN lines: `ipc_timestamp ipc_hostname logger_timestamp`.
#[derive(Clone, Debug, PartialEq)]
pub struct Stamp {
    /// When the message was made (the sending process's clock), s.
    pub ipc_secs: f64,
    pub host: String,
    /// When the logger received it, s.
    pub logger_secs: f64,
    /// The precision `ipc_secs` is printed with, s: `0.01` for `2683.76`, `10000` for
    /// `1.13486e+09` (six significant digits, as the CSAIL log prints it).
    pub printed_resolution_secs: f64,
}

/// The configuration block of the newer laser messages (`RAWLASERn`, `ROBOTLASERn`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaserConfig {
    /// CARMEN's laser type code (0 SICK LMS, 1 SICK PLS, 2 Hokuyo URG, 3 simulated, 4 SICK S300).
    pub laser_type: f64,
    /// Bearing of the first beam, rad (counter-clockwise, 0 straight ahead).
    pub start_angle_rad: f64,
    pub fov_rad: f64,
    /// Angle between neighbouring beams, rad.
    pub angular_resolution_rad: f64,
    /// Readings at or beyond this are "no return", m.
    pub max_range_m: f64,
    pub accuracy_m: f64,
    /// 0 none, 1 direct, 2 normalized.
    pub remission_mode: f64,
}

/// A laser scan of any of the laser messages.
#[derive(Clone, Debug, PartialEq)]
pub struct Laser {
    /// Which message it came from.
    pub kind: LaserKind,
    /// Present for `RAWLASERn` and `ROBOTLASERn`; `FLASER`/`RLASER` state no geometry.
    pub config: Option<LaserConfig>,
    /// Ranges, m, in the order of the line (right to left for an upright laser).
    pub ranges_m: Vec<f64>,
    pub remissions: Vec<f64>,
    /// The laser's pose (absent for `RAWLASERn`).
    pub laser_pose: Option<Pose>,
    /// The robot's (odometry) pose at the scan (absent for `RAWLASERn`).
    pub robot_pose: Option<Pose>,
    /// `ROBOTLASERn` only: tv rv forward_safety_dist side_safety_dist turn_axis.
    pub robot_extra: Option<[f64; 5]>,
}

/// The laser message a [`Laser`] came from; the number tells the laser.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LaserKind {
    /// `FLASER`: front laser, old format (laser 1).
    Front,
    /// `RLASER`: rear laser, old format (laser 2).
    Rear,
    /// `RAWLASER1` .. `RAWLASER4`.
    Raw(u8),
    /// `ROBOTLASER1`, `ROBOTLASER2`.
    Robot(u8),
}

impl LaserKind {
    /// Laser number: 1 front, 2 rear, 3 and 4 for the extra lasers.
    pub fn laser_id(self) -> u8 {
        match self {
            Self::Front => 1,
            Self::Rear => 2,
            Self::Raw(n) | Self::Robot(n) => n,
        }
    }
}

/// One message of a CARMEN log.
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    /// `PARAM name value`.
    Param { name: String, value: String },
    /// `SYNC tagname`.
    Sync { tag: String },
    /// `ODOM x y theta tv rv accel`.
    Odom {
        pose: Pose,
        tv_m_s: f64,
        rv_rad_s: f64,
        accel_m_s2: f64,
    },
    /// `TRUEPOS true_x true_y true_theta odom_x odom_y odom_theta` (simulator truth).
    TruePos { truth: Pose, odom: Pose },
    /// `FLASER`, `RLASER`, `RAWLASERn`, `ROBOTLASERn`.
    Laser(Box<Laser>),
    /// `NEFF value`: the effective sample size a scan matcher wrote beside each scan of the
    /// Radish corrected logs.
    Neff { value: f64 },
    /// A `#` line.
    Comment,
    /// Any other upper-case message name: kept as text, not interpreted.
    Unknown { name: String },
}

/// A parsed line: the message and its stamp, when it has one.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub message: Message,
    pub stamp: Option<Stamp>,
}

impl Message {
    /// The message name as the line spells it (`#` for a comment).
    pub fn name(&self) -> String {
        match self {
            Self::Param { .. } => "PARAM".into(),
            Self::Sync { .. } => "SYNC".into(),
            Self::Odom { .. } => "ODOM".into(),
            Self::TruePos { .. } => "TRUEPOS".into(),
            Self::Laser(l) => match l.kind {
                LaserKind::Front => "FLASER".into(),
                LaserKind::Rear => "RLASER".into(),
                LaserKind::Raw(n) => format!("RAWLASER{n}"),
                LaserKind::Robot(n) => format!("ROBOTLASER{n}"),
            },
            Self::Neff { .. } => "NEFF".into(),
            Self::Comment => "#".into(),
            Self::Unknown { name } => name.clone(),
        }
    }
}
