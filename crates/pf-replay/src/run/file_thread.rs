//! The output file, written on a thread of its own: the pipeline hands each encoded message
//! over and goes on filtering while the thread writes it (the mcap crate's chunking and zstd
//! compression). The thread makes the same calls on the same [`McapWriter`] in the same order
//! as writing in place would, so the file is the same, byte for byte.
//!
//! Why: writing was 5 % of a default robotdata1 run (`perf`), all on the filter's thread; a
//! converged KLD cloud (2,000 particles) leaves the second core idle, so the write now costs
//! the run's wall time nothing where a core is free.

use std::collections::{BTreeMap, HashMap};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use anyhow::anyhow;
use pf_msgs::{Encoded, McapWriter, Message, encode_json};

/// Batches waiting for the thread at most (then the pipeline waits for it).
const QUEUE: usize = 16;
/// Operations handed over at once: one wake-up of the thread per batch, not per message
/// (sending each message alone was half as costly again as writing it).
const BATCH: usize = 64;

/// What a channel needs, owned: sent once, before its first message.
#[derive(Debug)]
struct Channel {
    topic: String,
    schema_name: String,
    schema_encoding: String,
    schema: Vec<u8>,
    message_encoding: String,
    metadata: BTreeMap<String, String>,
}

#[derive(Debug)]
enum Op {
    Channel(Channel),
    Message {
        channel: usize,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: Vec<u8>,
    },
    /// JSON messages made and encoded on the thread ([`FileThread::write_json_with`]).
    Json {
        time_ns: u64,
        encode: Encode,
    },
    Metadata {
        name: String,
        values: BTreeMap<String, String>,
    },
    /// Write the summary and rename the file into place.
    Finish,
}

/// Makes messages and hands each one's JSON (encoded in the buffer) with its channel to the
/// writing callback.
struct Encode(Box<EncodeFn>);

type EncodeFn = dyn FnOnce(&mut Vec<u8>, &mut Put<'_>) -> pf_msgs::Result<()> + Send;
type Put<'a> = dyn FnMut(usize, &[u8]) -> pf_msgs::Result<()> + 'a;

impl std::fmt::Debug for Encode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Encode")
    }
}

/// An [`McapWriter`] on its own thread. Dropped without [`FileThread::finish`], the thread
/// drops the writer, which removes the temporary file (as dropping the writer does).
#[derive(Debug)]
pub struct FileThread {
    sender: Option<SyncSender<Vec<Op>>>,
    /// Operations not handed over yet.
    batch: Vec<Op>,
    thread: Option<JoinHandle<pf_msgs::Result<u64>>>,
    /// `(topic, schema name)` -> channel number, as the writer keys its channels.
    channels: HashMap<(String, String), usize>,
}

impl FileThread {
    /// Starts the thread that writes `file`.
    pub fn start(file: McapWriter) -> anyhow::Result<Self> {
        let (sender, receiver) = sync_channel(QUEUE);
        let thread = std::thread::Builder::new()
            .name("pf-replay output".into())
            .spawn(move || write_all(file, receiver))
            .map_err(|e| anyhow!("starting the output file's thread: {e}"))?;
        Ok(Self {
            sender: Some(sender),
            batch: Vec::with_capacity(BATCH),
            thread: Some(thread),
            channels: HashMap::new(),
        })
    }

    /// Queues one message (its bytes copied).
    pub fn write_encoded(&mut self, m: &Encoded<'_>) -> anyhow::Result<()> {
        let channel = self.channel(m)?;
        self.send(Op::Message {
            channel,
            log_time_ns: m.log_time_ns,
            publish_time_ns: m.publish_time_ns,
            data: m.data.to_vec(),
        })
    }

    /// Queues the message `make` returns, to be made and JSON-encoded on the thread (log
    /// and publish time `time_ns`): the same bytes in the same place of the file as
    /// encoding it here and [`write_encoded`](Self::write_encoded), off the caller's thread.
    ///
    /// Why: making and encoding each update's messages (the particle snapshot's choice and
    /// base64 above all) was 7 % of the filter thread's CPU in a default robotdata1 run, and
    /// this thread and the second core mostly wait. Made here instead, the filter thread's
    /// CPU went 544 -> 508 ms (default parameters) and 862 -> 818 ms (report parameters),
    /// medians of 5 and 3 interleaved runs (`perf` samples per thread, AMD EPYC, 2 threads).
    pub fn write_json_with<M: Message + 'static>(
        &mut self,
        topic: &str,
        time_ns: u64,
        make: impl FnOnce() -> pf_msgs::Result<M> + Send + 'static,
    ) -> anyhow::Result<()> {
        let channel = self.channel(&Encoded::json::<M>(topic, time_ns, &[]))?;
        let encode = move |buffer: &mut Vec<u8>, put: &mut Put<'_>| {
            encode_json(&make()?, buffer)?;
            put(channel, buffer)
        };
        self.send(Op::Json {
            time_ns,
            encode: Encode(Box::new(encode)),
        })
    }

    /// [`write_json_with`](Self::write_json_with) of two messages made together, `a` on
    /// `topic_a` then `b` on `topic_b`.
    pub fn write_json_pair_with<A: Message + 'static, B: Message + 'static>(
        &mut self,
        topic_a: &str,
        topic_b: &str,
        time_ns: u64,
        make: impl FnOnce() -> pf_msgs::Result<(A, B)> + Send + 'static,
    ) -> anyhow::Result<()> {
        let ca = self.channel(&Encoded::json::<A>(topic_a, time_ns, &[]))?;
        let cb = self.channel(&Encoded::json::<B>(topic_b, time_ns, &[]))?;
        let encode = move |buffer: &mut Vec<u8>, put: &mut Put<'_>| {
            let (a, b) = make()?;
            encode_json(&a, buffer)?;
            put(ca, buffer)?;
            encode_json(&b, buffer)?;
            put(cb, buffer)
        };
        self.send(Op::Json {
            time_ns,
            encode: Encode(Box::new(encode)),
        })
    }

    /// The channel number of `m`'s topic and schema, declared to the thread the first time.
    fn channel(&mut self, m: &Encoded<'_>) -> anyhow::Result<usize> {
        let key = (m.topic.to_owned(), m.schema_name.to_owned());
        if let Some(&c) = self.channels.get(&key) {
            return Ok(c);
        }
        let c = self.channels.len();
        self.send(Op::Channel(Channel {
            topic: m.topic.to_owned(),
            schema_name: m.schema_name.to_owned(),
            schema_encoding: m.schema_encoding.to_owned(),
            schema: m.schema.to_vec(),
            message_encoding: m.message_encoding.to_owned(),
            metadata: m.metadata.clone(),
        }))?;
        self.channels.insert(key, c);
        Ok(c)
    }

    /// Queues a metadata record.
    pub fn metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> anyhow::Result<()> {
        self.send(Op::Metadata {
            name: name.to_owned(),
            values,
        })
    }

    /// Waits for everything queued to be written, then finishes the file (summary, rename);
    /// returns its size in bytes.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        self.send(Op::Finish)?;
        self.join()
    }

    fn send(&mut self, op: Op) -> anyhow::Result<()> {
        let last = matches!(op, Op::Finish);
        self.batch.push(op);
        if self.batch.len() < BATCH && !last {
            return Ok(());
        }
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(BATCH));
        let sent = match &self.sender {
            Some(sender) => sender.send(batch).is_ok(),
            None => false,
        };
        if sent {
            return Ok(());
        }
        // The thread stopped: it failed. Its error says why.
        Err(match self.join() {
            Err(e) => e,
            Ok(_) => anyhow!("the output file's thread stopped early"),
        })
    }

    /// Closes the queue and waits for the thread's result.
    fn join(&mut self) -> anyhow::Result<u64> {
        self.sender = None;
        let thread = self
            .thread
            .take()
            .ok_or_else(|| anyhow!("the output file was already finished"))?;
        match thread.join() {
            Ok(result) => Ok(result?),
            Err(_) => Err(anyhow!("the output file's thread panicked")),
        }
    }
}

impl Drop for FileThread {
    fn drop(&mut self) {
        // Unfinished: the thread drops the writer (removing the temporary file) before we go.
        if self.thread.is_some() {
            let _ = self.join();
        }
    }
}

/// The thread: every queued operation in order, until `Finish` (or until the queue closes
/// without it: then the writer is dropped unfinished).
fn write_all(mut file: McapWriter, queue: Receiver<Vec<Op>>) -> pf_msgs::Result<u64> {
    let mut channels: Vec<Channel> = Vec::new();
    let mut buffer = Vec::new();
    let put = |file: &mut McapWriter, c: &Channel, log_time_ns, publish_time_ns, data: &[u8]| {
        file.write_encoded(&Encoded {
            topic: &c.topic,
            schema_name: &c.schema_name,
            schema_encoding: &c.schema_encoding,
            schema: &c.schema,
            message_encoding: &c.message_encoding,
            metadata: &c.metadata,
            log_time_ns,
            publish_time_ns,
            data,
        })
    };
    for op in queue.into_iter().flatten() {
        match op {
            Op::Channel(c) => channels.push(c),
            Op::Message {
                channel,
                log_time_ns,
                publish_time_ns,
                data,
            } => put(
                &mut file,
                &channels[channel],
                log_time_ns,
                publish_time_ns,
                &data,
            )?,
            Op::Json { time_ns, encode } => (encode.0)(&mut buffer, &mut |c, data| {
                put(&mut file, &channels[c], time_ns, time_ns, data)
            })?,
            Op::Metadata { name, values } => file.metadata(&name, values)?,
            Op::Finish => return file.finish(),
        }
    }
    Err(pf_msgs::Error::Invalid {
        what: "the output was abandoned before it was finished".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use pf_msgs::WriterOptions;
    use pf_msgs::foxglove::PoseInFrame;

    /// How the test writes its messages.
    #[derive(Clone, Copy, PartialEq)]
    enum Mode {
        InPlace,
        Threaded,
        /// Every other message made and encoded on the thread.
        MadeOnTheThread,
    }

    fn write(path: &std::path::Path, mode: Mode) -> u64 {
        let mut file = McapWriter::create(path, &WriterOptions::default()).unwrap();
        let mut values = BTreeMap::new();
        values.insert("k".to_owned(), "v".to_owned());
        let pose = |i: u64| PoseInFrame::planar(i * 1000, "map", i as f64, 2.0, 0.5);
        let mut buffer = Vec::new();
        let messages: Vec<Vec<u8>> = (0..500u64)
            .map(|i| {
                pf_msgs::encode_json(&pose(i), &mut buffer).unwrap();
                buffer.clone()
            })
            .collect();
        let topic = |i: usize| if i.is_multiple_of(3) { "/a" } else { "/b" };
        // Message 4k + 1 at the time of 4k (the two are made together on the thread).
        let time = |i: usize| (if i % 4 == 1 { i - 1 } else { i }) as u64;
        let each = |put: &mut dyn FnMut(&Encoded<'_>)| {
            for (i, data) in messages.iter().enumerate() {
                put(&Encoded::json::<PoseInFrame>(topic(i), time(i), data));
            }
        };
        match mode {
            Mode::InPlace => {
                file.metadata("meta", values).unwrap();
                each(&mut |m| file.write_encoded(m).unwrap());
                file.finish().unwrap()
            }
            Mode::Threaded => {
                let mut t = FileThread::start(file).unwrap();
                t.metadata("meta", values).unwrap();
                each(&mut |m| t.write_encoded(m).unwrap());
                t.finish().unwrap()
            }
            Mode::MadeOnTheThread => {
                let mut t = FileThread::start(file).unwrap();
                t.metadata("meta", values).unwrap();
                for (i, data) in messages.iter().enumerate() {
                    if i % 4 == 0 && i + 1 < messages.len() {
                        // Two made together: this one and the next.
                        let n = i as u64;
                        t.write_json_pair_with(topic(i), topic(i + 1), n, move || {
                            Ok((pose(n), pose(n + 1)))
                        })
                        .unwrap();
                    } else if i % 4 == 1 {
                        // Written with the previous one, at its time: not here.
                    } else if i.is_multiple_of(2) {
                        let n = i as u64;
                        t.write_json_with(topic(i), n, move || Ok(pose(n))).unwrap();
                    } else {
                        let m = Encoded::json::<PoseInFrame>(topic(i), time(i), data);
                        t.write_encoded(&m).unwrap();
                    }
                }
                t.finish().unwrap()
            }
        }
    }

    #[test]
    fn the_thread_writes_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let path = |name: &str| dir.path().join(name);
        let reference = write(&path("a.mcap"), Mode::InPlace);
        for (name, mode) in [
            ("b.mcap", Mode::Threaded),
            ("c.mcap", Mode::MadeOnTheThread),
        ] {
            assert_eq!(write(&path(name), mode), reference);
            assert_eq!(
                std::fs::read(path("a.mcap")).unwrap(),
                std::fs::read(path(name)).unwrap()
            );
        }
    }

    #[test]
    fn a_message_that_fails_to_encode_on_the_thread_fails_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.mcap");
        let file = McapWriter::create(&path, &WriterOptions::default()).unwrap();
        let mut t = FileThread::start(file).unwrap();
        t.write_json_with::<PoseInFrame>("/a", 0, || {
            Err(pf_msgs::Error::Invalid {
                what: "no pose".into(),
            })
        })
        .unwrap();
        let e = t.finish().unwrap_err();
        assert!(format!("{e:#}").contains("no pose"), "{e:#}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn an_unfinished_file_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.mcap");
        let file = McapWriter::create(&path, &WriterOptions::default()).unwrap();
        let mut t = FileThread::start(file).unwrap();
        t.metadata("meta", BTreeMap::new()).unwrap();
        drop(t);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
