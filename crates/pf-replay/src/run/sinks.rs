//! Where a run's messages go: the output file and, with `--live`, the live view (then the file
//! is optional: `--live` without `-o` only serves). The pipeline writes to [`Sinks`] and does
//! not know how many there are.

use std::collections::BTreeMap;

use anyhow::Context as _;
use pf_msgs::ros2::{Durability, Ros2Bytes, Ros2Message};
use pf_msgs::{Encoded, McapWriter, Message, RawMessage, encode_json};

use super::file_thread::FileThread;
use super::live::LiveSink;

/// The output file and the live view, each optional, fed the same messages in the same order.
/// Each message is encoded once; both sinks get the same bytes ([`Encoded`]).
#[derive(Debug)]
pub struct Sinks {
    /// The output file, written on its own thread ([`FileThread`]).
    file: Option<FileThread>,
    live: Option<LiveSink>,
    /// The JSON encoding buffer, reused.
    buffer: Vec<u8>,
}

impl Sinks {
    /// The file (handed to its writing thread), and the live view if one was started.
    pub fn new(file: Option<McapWriter>, live: Option<LiveSink>) -> anyhow::Result<Self> {
        Ok(Self {
            file: file.map(FileThread::start).transpose()?,
            live,
            buffer: Vec::with_capacity(4096),
        })
    }

    /// Writes one message (log and publish time `time_ns`) to every sink.
    pub fn write<M: Message>(
        &mut self,
        topic: &str,
        time_ns: u64,
        message: &M,
    ) -> anyhow::Result<()> {
        let mut buffer = std::mem::take(&mut self.buffer);
        let result = encode_json(message, &mut buffer)
            .map_err(anyhow::Error::from)
            .and_then(|()| self.send(&Encoded::json::<M>(topic, time_ns, &buffer)));
        self.buffer = buffer;
        result
    }

    /// [`Sinks::write`] of the message `make` returns. With the file as the only sink it is
    /// made and encoded on the file's thread ([`FileThread::write_json_with`]: the same
    /// bytes, off the filter's thread); with the live view, here, as `write` does.
    pub fn write_with<M: Message + 'static>(
        &mut self,
        topic: &str,
        time_ns: u64,
        make: impl FnOnce() -> pf_msgs::Result<M> + Send + 'static,
    ) -> anyhow::Result<()> {
        match (&mut self.file, &self.live) {
            (Some(file), None) => file.write_json_with(topic, time_ns, make),
            _ => {
                let message = make()?;
                self.write(topic, time_ns, &message)
            }
        }
    }

    /// [`Sinks::write_with`] of two messages made together (log and publish time `time_ns`),
    /// `a` on `topic_a` then `b` on `topic_b`.
    pub fn write_pair_with<A: Message + 'static, B: Message + 'static>(
        &mut self,
        topic_a: &str,
        topic_b: &str,
        time_ns: u64,
        make: impl FnOnce() -> pf_msgs::Result<(A, B)> + Send + 'static,
    ) -> anyhow::Result<()> {
        match (&mut self.file, &self.live) {
            (Some(file), None) => file.write_json_pair_with(topic_a, topic_b, time_ns, make),
            _ => {
                let (a, b) = make()?;
                self.write(topic_a, time_ns, &a)?;
                self.write(topic_b, time_ns, &b)
            }
        }
    }

    /// Writes one ROS 2 message (CDR, `ros2msg` schema) to every sink, volatile.
    pub fn write_ros2<M: Ros2Message>(
        &mut self,
        topic: &str,
        time_ns: u64,
        message: &M,
    ) -> anyhow::Result<()> {
        self.write_ros2_with(topic, time_ns, message, Durability::Volatile)
    }

    /// [`Sinks::write_ros2`] with the topic's durability (transient-local for latched topics).
    pub fn write_ros2_with<M: Ros2Message>(
        &mut self,
        topic: &str,
        time_ns: u64,
        message: &M,
        durability: Durability,
    ) -> anyhow::Result<()> {
        let bytes = Ros2Bytes::encode(message, durability)
            .with_context(|| format!("encoding a {} for {topic}", M::TYPE_NAME))?;
        self.send(&bytes.at(topic, time_ns))
    }

    /// Copies a message of the input, unchanged, to every sink.
    pub fn write_raw(&mut self, message: &RawMessage) -> anyhow::Result<()> {
        self.send(&Encoded::raw(message))
    }

    /// The same bytes to every sink.
    fn send(&mut self, m: &Encoded<'_>) -> anyhow::Result<()> {
        if let Some(file) = &mut self.file {
            file.write_encoded(m)?;
        }
        if let Some(live) = &mut self.live {
            live.write_encoded(m)?;
        }
        Ok(())
    }

    /// A metadata record (the file only: the live protocol has none).
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> anyhow::Result<()> {
        if let Some(file) = &mut self.file {
            file.metadata(name, values)?;
        }
        Ok(())
    }

    /// Makes an input channel the run will copy on the live view now (see
    /// [`LiveSink::declare`]); the file makes its channels as they come.
    pub fn declare_raw(&mut self, channel: &pf_msgs::ChannelInfo) -> anyhow::Result<()> {
        match &mut self.live {
            Some(live) => live.declare(&Encoded::channel_only(channel)),
            None => Ok(()),
        }
    }

    /// Starts serving the live view, if there is one (see [`LiveSink::serve`]): call it once
    /// every channel has been written on.
    pub fn serve_live(&mut self) -> anyhow::Result<()> {
        match &mut self.live {
            Some(live) => live.serve(),
            None => Ok(()),
        }
    }

    /// Finishes the file (returns its size in bytes, 0 without a file), then lets the live
    /// view linger until its viewers leave.
    pub fn finish(self) -> anyhow::Result<u64> {
        let bytes = match self.file {
            Some(file) => file.finish()?,
            None => 0,
        };
        if let Some(live) = self.live {
            live.finish()?;
        }
        Ok(bytes)
    }
}
