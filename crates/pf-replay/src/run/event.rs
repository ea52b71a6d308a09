//! The events a recording turns into, whatever its format: what the JSON reader
//! ([`super::input`]) and the ROS 2 reader ([`super::ros2`]) both produce, and the channel list
//! their error messages print. Its own module so that the ROS 2 reader need not import
//! `input`, which dispatches to it.

use pf_core::{Pose2, ScanGeometry};

/// One channel of the input: topic, schema name, message count.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicCount {
    pub topic: String,
    pub schema: String,
    pub count: u64,
}

/// `topic (schema, N)` for each channel, for error messages.
pub fn describe_topics(topics: &[TopicCount]) -> String {
    if topics.is_empty() {
        return "no messages at all".to_owned();
    }
    topics
        .iter()
        .map(|t| format!("{} ({}, {} messages)", t.topic, t.schema, t.count))
        .collect::<Vec<_>>()
        .join(", ")
}

/// An input message the filter acts on.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A robot pose in the odometry frame (cm, rad).
    Odometry { time_ns: u64, pose: Pose2 },
    /// A scan; `odom` is the odometry pose at the scan's time where the record carries one.
    Scan {
        time_ns: u64,
        odom: Option<Pose2>,
        /// Where its beams point (`ranges_cm.len() == geometry.beams`).
        geometry: ScanGeometry,
        ranges_cm: Vec<f32>,
    },
}
