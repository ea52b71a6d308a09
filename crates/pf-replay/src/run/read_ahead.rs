//! The input, read on a thread of its own: the thread fetches the messages (decompressing
//! their chunks) ahead of the replay loop and hands them over in batches, in the order the
//! reader gives them, so the loop sees the same messages in the same order as iterating
//! [`MessageReader`] in place.
//!
//! Why: fetching the messages was 5 % of the filter thread's CPU in a default robotdata1
//! run (`perf`, AMD EPYC; the 4 MB `/map` chunk decompressed once more at the start, then
//! every chunk), and a converged KLD cloud leaves the second core mostly idle. The reader is
//! opened right after the probe, so its first chunk is read while the range table loads.
//! Measured on robotdata1 (defaults, AMD EPYC, 2 threads, 5 interleaved runs): the filter
//! thread's CPU 526 -> 506 ms median (this thread took 16-22 ms), and `--end 0.1` 178 -> 149
//! ms wall median.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use anyhow::anyhow;
use pf_msgs::{ChannelInfo, MessageReader, RawMessage};

/// Batches waiting for the loop at most (then the thread waits).
const QUEUE: usize = 8;
/// Messages handed over at once (one wake-up per batch, not per message).
const BATCH: usize = 32;

type Item = pf_msgs::Result<RawMessage>;

/// A [`MessageReader`] on its own thread, as an iterator of its messages.
#[derive(Debug)]
pub struct ReadAhead {
    indexed: bool,
    channels: Vec<Arc<ChannelInfo>>,
    receiver: Option<Receiver<Vec<Item>>>,
    batch: std::vec::IntoIter<Item>,
    thread: Option<JoinHandle<()>>,
}

impl ReadAhead {
    /// Starts reading `reader`. An indexed reader (log-time order) stops after the first
    /// message more than `stop_after_ns` after the recording's first one: the loop reads no
    /// further (`--end`).
    pub fn start(reader: MessageReader, stop_after_ns: Option<u64>) -> anyhow::Result<Self> {
        let indexed = reader.is_indexed();
        let channels = reader.summary_channels();
        let stop = stop_after_ns.filter(|_| indexed);
        let (sender, receiver) = sync_channel(QUEUE);
        let thread = std::thread::Builder::new()
            .name("pf-replay input".into())
            .spawn(move || read_all(reader, stop, &sender))
            .map_err(|e| anyhow!("starting the input's thread: {e}"))?;
        Ok(Self {
            indexed,
            channels,
            receiver: Some(receiver),
            batch: Vec::new().into_iter(),
            thread: Some(thread),
        })
    }

    /// [`MessageReader::is_indexed`] of the reader.
    pub fn is_indexed(&self) -> bool {
        self.indexed
    }

    /// [`MessageReader::summary_channels`] of the reader.
    pub fn summary_channels(&self) -> &[Arc<ChannelInfo>] {
        &self.channels
    }
}

impl Iterator for ReadAhead {
    type Item = Item;

    fn next(&mut self) -> Option<Item> {
        loop {
            if let Some(item) = self.batch.next() {
                return Some(item);
            }
            self.batch = self.receiver.as_ref()?.recv().ok()?.into_iter();
        }
    }
}

impl Drop for ReadAhead {
    fn drop(&mut self) {
        // The thread's next hand-over fails, and it stops.
        self.receiver = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The thread: every message (and the error that ends reading, if any) in batches, until the
/// reader ends, a message passes `stop` or the loop stops listening.
fn read_all(reader: MessageReader, stop: Option<u64>, sender: &SyncSender<Vec<Item>>) {
    let mut batch = Vec::with_capacity(BATCH);
    let mut first_ns = None;
    for item in reader {
        let last = match &item {
            Ok(m) => {
                let first = *first_ns.get_or_insert(m.log_time_ns);
                stop.is_some_and(|s| m.log_time_ns.saturating_sub(first) > s)
            }
            Err(_) => true,
        };
        batch.push(item);
        if last {
            break;
        }
        if batch.len() == BATCH {
            let full = std::mem::replace(&mut batch, Vec::with_capacity(BATCH));
            if sender.send(full).is_err() {
                return;
            }
        }
    }
    let _ = sender.send(batch);
}

#[cfg(test)]
mod tests {
    use super::*;
    use pf_msgs::foxglove::PoseInFrame;
    use pf_msgs::{McapWriter, WriterOptions};

    fn recording(path: &std::path::Path, n: u64) {
        let mut w = McapWriter::create(path, &WriterOptions::default()).unwrap();
        for i in 0..n {
            let topic = if i.is_multiple_of(3) { "/a" } else { "/b" };
            let m = PoseInFrame::planar(i * 1_000_000, "map", i as f64, 0.0, 0.0);
            w.write(topic, 1_000 + i * 1_000_000, &m).unwrap();
        }
        w.finish().unwrap();
    }

    fn key(m: &RawMessage) -> (String, u64, Vec<u8>) {
        (m.topic().to_owned(), m.log_time_ns, m.data.clone())
    }

    #[test]
    fn the_same_messages_in_the_same_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("in.mcap");
        recording(&path, 1000);
        let direct: Vec<_> = MessageReader::open(&path)
            .unwrap()
            .map(|m| key(&m.unwrap()))
            .collect();
        let reader = MessageReader::open(&path).unwrap();
        let (indexed, channels) = (reader.is_indexed(), reader.summary_channels());
        let ahead = ReadAhead::start(reader, None).unwrap();
        assert_eq!(ahead.is_indexed(), indexed);
        assert_eq!(ahead.summary_channels(), &channels[..]);
        let threaded: Vec<_> = ahead.map(|m| key(&m.unwrap())).collect();
        assert_eq!(direct.len(), 1000);
        assert_eq!(threaded, direct);
    }

    #[test]
    fn an_indexed_reader_stops_after_the_first_message_past_the_end() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("in.mcap");
        recording(&path, 100);
        let reader = MessageReader::open(&path).unwrap();
        assert!(reader.is_indexed());
        // Messages 1 ms apart: 0..=10 ms after the first, then the first one past it.
        let got: Vec<_> = ReadAhead::start(reader, Some(10_000_000))
            .unwrap()
            .map(|m| m.unwrap().log_time_ns)
            .collect();
        assert_eq!(got.len(), 12);
        assert_eq!(got[11] - got[0], 11_000_000);
    }

    #[test]
    fn dropped_early_it_stops_the_thread() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("in.mcap");
        recording(&path, 5000);
        let mut ahead = ReadAhead::start(MessageReader::open(&path).unwrap(), None).unwrap();
        assert!(ahead.next().is_some());
        drop(ahead); // joins the thread: must not hang
    }
}
