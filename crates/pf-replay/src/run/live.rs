//! `pf-replay run --live`: the replay served to Foxglove or Lichtblick over the Foxglove
//! WebSocket protocol (the official `foxglove` crate's server), on the same channels, with
//! the same schemas and log times as the file it writes.
//!
//! The server is one sink beside the file writer ([`super::sinks::Sinks`]): every message the
//! run writes is also published here, paced to the recording's clock at `--rate`. Without `-o`
//! it is the only sink: the replay is watched, not kept. The server
//! listens on loopback only unless `--live-allow-remote` is given (the protocol has no
//! authentication). After the last message the server keeps serving until every viewer has
//! disconnected, so the last state stays on screen. `/map` and `/tf_static` are sent once in
//! a recording; they are latched: a viewer that subscribes later gets the latest one at once.
//!
//! **Every channel exists before a viewer connects.** The run filters its first scan before
//! the server listens, holding what it writes until then ([`LiveSink::serve`]); by then it has
//! written on every channel it writes (the outputs of an update, the first particle snapshot,
//! and, declared from the input's summary, every input channel the run copies). Why: the `foxglove` server (0.25 and 0.30) sends a
//! connected viewer the advertisement of a new channel *before* it records the channel as
//! advertised to that viewer, so a viewer that subscribes at once (Foxglove, Lichtblick and the
//! test client all do) can be told "unknown channel" and never gets that topic. Under load this
//! lost `/pf/pose` in 2 of 16 watch-only runs of `tests/live_check.sh` (load 8 on 2 cores). Channels that exist
//! when a viewer connects are advertised while it is registered, before the server reads
//! anything from it, so that race cannot happen. Only an input read without an index (no
//! summary to declare its channels from) can still bring a channel that appears later.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{ChannelId, Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use pf_msgs::{Encoded, topics};

/// Default address of `--live`.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// How often the waits poll the client count.
const POLL: Duration = Duration::from_millis(50);

/// Topics written once per recording, re-sent to every viewer that subscribes later.
const LATCHED: [&str; 2] = [topics::MAP, topics::TF_STATIC];

/// How fast the replay is published.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rate {
    /// This many seconds of recording per second of wall time (1 = real time).
    Times(f64),
    /// As fast as the filter runs.
    Max,
}

impl std::str::FromStr for Rate {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s == "max" {
            return Ok(Self::Max);
        }
        match s.parse::<f64>() {
            Ok(r) if r.is_finite() && r > 0.0 => Ok(Self::Times(r)),
            _ => Err(format!(
                "{s:?}: expected a speed-up factor > 0 (1 = real time, 10 = ten times) or `max`"
            )),
        }
    }
}

/// The command-line options of the live view (flattened into `pf-replay run`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LiveArgs {
    /// Also serve the replay live over the Foxglove WebSocket protocol at this address
    /// (default 127.0.0.1:8765; give another as `--live=HOST:PORT`, port 0 picks a free one).
    /// Open it in Foxglove or Lichtblick with "Open connection" > "Foxglove WebSocket". The
    /// replay waits for the first viewer. With `-o` the file is written as without `--live`;
    /// without `-o` the replay is only served and nothing is written.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, require_equals = true,
          default_missing_value = DEFAULT_ADDR)]
    pub live: Option<SocketAddr>,
    /// Speed of the live view: 1 = real time (the default), 10 = ten times faster, `max` = as
    /// fast as the filter runs (a viewer may then drop messages). Needs `--live`.
    #[arg(long, value_name = "R|max", requires = "live")]
    pub rate: Option<Rate>,
    /// Let `--live` listen on an address other than loopback. The protocol has no
    /// authentication: anyone who can reach the address sees the replay.
    #[arg(long, requires = "live")]
    pub live_allow_remote: bool,
}

/// A checked live-view configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveConfig {
    pub addr: SocketAddr,
    pub rate: Rate,
}

impl LiveArgs {
    /// The live configuration, if `--live` was given; refuses a non-loopback address without
    /// `--live-allow-remote`.
    pub fn config(&self) -> anyhow::Result<Option<LiveConfig>> {
        let Some(addr) = self.live else {
            return Ok(None);
        };
        if !addr.ip().is_loopback() && !self.live_allow_remote {
            bail!(
                "--live={addr}: not a loopback address. The live view has no authentication, \
                 so it listens on 127.0.0.1 (or ::1) only; pass --live-allow-remote to serve \
                 {addr} anyway"
            );
        }
        Ok(Some(LiveConfig {
            addr,
            rate: self.rate.unwrap_or(Rate::Times(1.0)),
        }))
    }
}

/// The latest message of each latched channel, by channel.
type Latched = Arc<Mutex<HashMap<ChannelId, (Arc<RawChannel>, Vec<u8>, u64)>>>;

/// Re-sends the latched messages to a viewer when it subscribes to their channel.
struct Latch(Latched);

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let latched = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((raw, data, time_ns)) = latched.get(&channel.id()) {
            let meta = PartialMetadata::with_log_time(*time_ns);
            raw.log_with_meta_to_sink(data, meta, client.sink_id());
        }
    }
}

/// A message written before the server listened: published once a viewer connected.
struct Held {
    channel: Arc<RawChannel>,
    time_ns: u64,
    data: Vec<u8>,
}

/// The live view: the channels made so far, and the server once [`LiveSink::serve`] started it.
pub struct LiveSink {
    config: LiveConfig,
    /// Prints a line for the user (where to connect, what the view is doing).
    say: Box<dyn FnMut(String)>,
    /// `None` until [`LiveSink::serve`] (messages are held until then, published after).
    server: Option<WebSocketServerHandle>,
    /// What the run wrote before the server listened, in order.
    held: Vec<Held>,
    context: Arc<Context>,
    channels: HashMap<(String, String), Arc<RawChannel>>,
    latched: Latched,
    /// The first published log time and the wall time it went out (the pacing's origin).
    origin: Option<(u64, Instant)>,
}

impl std::fmt::Debug for LiveSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSink")
            .field("channels", &self.channels.len())
            .field("serving", &self.server.is_some())
            .field("held", &self.held.len())
            .field("rate", &self.config.rate)
            .finish_non_exhaustive()
    }
}

impl LiveSink {
    /// The live view of `config`, not yet listening: it holds what the run writes until
    /// [`LiveSink::serve`]. Fails at once if the address cannot be listened on. `say` prints a
    /// line for the user.
    pub fn new(config: LiveConfig, say: Box<dyn FnMut(String)>) -> anyhow::Result<Self> {
        // The server listens only once the first scan is filtered (module docs); a busy port
        // is reported now rather than after the range table and the first scan.
        drop(
            std::net::TcpListener::bind(config.addr)
                .with_context(|| format!("starting the live view's server on {}", config.addr))?,
        );
        Ok(Self {
            config,
            say,
            server: None,
            held: Vec::new(),
            context: Context::new(),
            channels: HashMap::new(),
            latched: Latched::default(),
            origin: None,
        })
    }

    /// Starts the server, prints where it is, waits until a viewer connects, then publishes
    /// what was held (paced from the first held message on). Call it once every channel the
    /// run writes has been written on (after the first update); later calls do nothing.
    pub fn serve(&mut self) -> anyhow::Result<()> {
        if self.server.is_some() {
            return Ok(());
        }
        let addr = self.config.addr;
        let server = self
            .context
            .websocket_server()
            .name(format!("pf-replay {}", env!("CARGO_PKG_VERSION")))
            .bind(addr.ip().to_string(), addr.port())
            .capabilities([Capability::Time])
            .listener(Arc::new(Latch(self.latched.clone())))
            .start_blocking()
            .with_context(|| format!("starting the live view's server on {addr}"))?;
        let url = match addr {
            SocketAddr::V4(a) => format!("ws://{}:{}", a.ip(), server.port()),
            SocketAddr::V6(a) => format!("ws://[{}]:{}", a.ip(), server.port()),
        };
        (self.say)(format!(
            "live view at {url} (Foxglove or Lichtblick: Open connection > Foxglove WebSocket); \
             waiting for a viewer to connect"
        ));
        while server.client_count() == 0 {
            std::thread::sleep(POLL);
        }
        (self.say)("a viewer connected; replaying".to_owned());
        self.server = Some(server);
        for held in std::mem::take(&mut self.held) {
            self.publish(&held.channel, held.time_ns, &held.data);
        }
        Ok(())
    }

    /// Makes the channel of `m` (its `data` is not sent) now, before the server listens, so
    /// that a viewer connecting later is told of it safely (module docs). For the input's
    /// channels the run will copy: their first message may come after the first update.
    pub fn declare(&mut self, m: &Encoded<'_>) -> anyhow::Result<()> {
        self.channel(m).map(drop)
    }

    /// Publishes a message the run writes, encoded once for the file and this view (held
    /// until [`LiveSink::serve`]).
    pub fn write_encoded(&mut self, m: &Encoded<'_>) -> anyhow::Result<()> {
        let channel = self.channel(m)?;
        if self.server.is_some() {
            self.publish(&channel, m.log_time_ns, m.data);
        } else {
            self.held.push(Held {
                channel,
                time_ns: m.log_time_ns,
                data: m.data.to_vec(),
            });
        }
        Ok(())
    }

    /// After the last message: serves what is held if nothing was served yet, then keeps
    /// serving until every viewer has disconnected, and stops.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.serve()?;
        let Some(server) = self.server.take() else {
            return Ok(());
        };
        if server.client_count() > 0 {
            (self.say)(
                "replay done; still serving its last state until the viewer disconnects \
                 (Ctrl-C to stop)"
                    .to_owned(),
            );
        }
        while server.client_count() > 0 {
            std::thread::sleep(POLL);
        }
        server.stop().wait_blocking();
        Ok(())
    }

    fn channel(&mut self, m: &Encoded<'_>) -> anyhow::Result<Arc<RawChannel>> {
        let key = (m.topic.to_owned(), m.schema_name.to_owned());
        if let Some(c) = self.channels.get(&key) {
            return Ok(c.clone());
        }
        let schema = Schema::new(m.schema_name, m.schema_encoding, m.schema.to_vec());
        let channel = self
            .context
            .channel_builder(m.topic)
            .message_encoding(m.message_encoding)
            .schema(schema)
            .metadata(m.metadata.clone())
            .build_raw()
            .with_context(|| format!("advertising {} on the live view", m.topic))?;
        self.channels.insert(key, channel.clone());
        Ok(channel)
    }

    /// Waits until `time_ns` is due at the rate, tells the viewers the time, and sends.
    fn publish(&mut self, channel: &Arc<RawChannel>, time_ns: u64, data: &[u8]) {
        let (first_ns, started) = *self.origin.get_or_insert((time_ns, Instant::now()));
        if let Rate::Times(rate) = self.config.rate {
            let due = Duration::from_secs_f64(
                pf_msgs::secs_from_ns(time_ns.saturating_sub(first_ns)) / rate,
            );
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        if let Some(server) = &self.server {
            server.broadcast_time(time_ns);
        }
        if LATCHED.contains(&channel.topic()) {
            let mut latched = self.latched.lock().unwrap_or_else(PoisonError::into_inner);
            latched.insert(channel.id(), (channel.clone(), data.to_vec(), time_ns));
        }
        channel.log_with_meta(data, PartialMetadata::with_log_time(time_ns));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(live: &str, allow: bool) -> LiveArgs {
        LiveArgs {
            live: Some(live.parse().expect("an address")),
            rate: None,
            live_allow_remote: allow,
        }
    }

    #[test]
    fn only_loopback_is_served_without_the_flag() {
        for ok in ["127.0.0.1:8765", "[::1]:9000", "127.0.0.2:0"] {
            let config = args(ok, false).config().expect("loopback is fine");
            assert_eq!(config.map(|c| c.rate), Some(Rate::Times(1.0)));
        }
        let refused = args("0.0.0.0:8765", false)
            .config()
            .expect_err("not loopback");
        assert!(
            refused.to_string().contains("--live-allow-remote"),
            "{refused}"
        );
        assert!(args("0.0.0.0:8765", true).config().is_ok());
        assert!(LiveArgs::default().config().expect("no --live").is_none());
    }

    /// `--live` alone watches a replay without keeping it; a plain run needs `-o`.
    #[test]
    fn live_needs_no_output_file_but_a_plain_run_does() {
        use clap::Parser as _;
        let parse = |extra: &[&str]| {
            let argv = ["pf-replay", "run", "in.mcap"]
                .into_iter()
                .chain(extra.iter().copied());
            crate::cli::Cli::try_parse_from(argv)
        };
        let refused = parse(&[]).expect_err("a plain run needs -o");
        assert!(refused.to_string().contains("--output"), "{refused}");
        let crate::cli::Command::Run(run) = parse(&["--live"]).expect("--live alone").command
        else {
            panic!("not a run");
        };
        assert_eq!(run.output, None);
        assert_eq!(
            run.live.live,
            Some(DEFAULT_ADDR.parse().expect("an address"))
        );
        let crate::cli::Command::Run(run) = parse(&["--live=127.0.0.1:0", "-o", "x.mcap"])
            .expect("--live with -o")
            .command
        else {
            panic!("not a run");
        };
        assert_eq!(run.output.as_deref(), Some(std::path::Path::new("x.mcap")));
    }

    #[test]
    fn rates_parse() {
        assert_eq!("max".parse(), Ok(Rate::Max));
        assert_eq!("10".parse(), Ok(Rate::Times(10.0)));
        assert_eq!("0.5".parse(), Ok(Rate::Times(0.5)));
        for bad in ["0", "-1", "inf", "NaN", "fast"] {
            assert!(bad.parse::<Rate>().is_err(), "{bad}");
        }
    }
}
