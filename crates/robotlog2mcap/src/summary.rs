//! Counting messages per topic and the one-line summary printed at the end of a run.

use pf_msgs::topics;
use std::fmt::Write as _;

/// Topics in the order the summary lists them.
const ORDER: [&str; 10] = [
    topics::MAP,
    topics::ODOM,
    topics::SCAN,
    topics::TF,
    topics::TF_STATIC,
    topics::RAW_ODOMETRY,
    topics::RAW_LASER,
    crate::carmen_msgs::REFERENCE_POSE,
    topics::GROUND_TRUTH,
    crate::carmen_msgs::RAW_LINES,
];

/// Messages written per topic.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TopicCounts {
    counts: [u64; ORDER.len()],
}

impl TopicCounts {
    pub fn add(&mut self, topic: &str) {
        if let Some(i) = ORDER.iter().position(|t| *t == topic) {
            self.counts[i] += 1;
        }
    }

    pub fn add_all(&mut self, topics: &[&str]) {
        for t in topics {
            self.add(t);
        }
    }

    /// Messages on `topic`.
    pub fn get(&self, topic: &str) -> u64 {
        ORDER
            .iter()
            .position(|t| *t == topic)
            .map_or(0, |i| self.counts[i])
    }

    /// Records converted (one raw message each: robotlog records or CARMEN lines).
    pub fn records(&self) -> u64 {
        self.get(topics::RAW_ODOMETRY)
            + self.get(topics::RAW_LASER)
            + self.get(crate::carmen_msgs::RAW_LINES)
    }

    /// `/map 1, /odom 1505, ...` for the topics that have messages.
    pub fn describe(&self) -> String {
        let mut s = String::new();
        for (topic, n) in ORDER.iter().zip(self.counts).filter(|(_, n)| *n > 0) {
            let sep = if s.is_empty() { "" } else { ", " };
            let _ = write!(s, "{sep}{topic} {n}");
        }
        s
    }
}

/// `1.93 MB`, `628.5 kB`, `12 B` (SI units, as file managers show sizes).
pub fn human_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.2} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.2} MB", b / 1e6)
    } else if b >= 1e3 {
        format!("{:.1} kB", b / 1e3)
    } else {
        format!("{bytes} B")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_listed_in_contract_order() {
        let mut c = TopicCounts::default();
        c.add_all(&[topics::RAW_LASER, topics::SCAN, topics::SCAN, "/other"]);
        assert_eq!(c.describe(), "/scan 2, /robotlog/laser 1");
        assert_eq!(c.records(), 1);
    }

    #[test]
    fn sizes_are_human() {
        assert_eq!(human_bytes(12), "12 B");
        assert_eq!(human_bytes(628_463), "628.5 kB");
        assert_eq!(human_bytes(1_926_489), "1.93 MB");
    }
}
