//! `pf-replay run --live`: the replay served to Foxglove or Lichtblick over the Foxglove
//! WebSocket protocol (the official `foxglove` crate's server), on the same channels, with
//! the same schemas and log times as the file it writes.
//!
//! The server is one sink beside the file writer ([`super::sinks::Sinks`]): every message the
//! run writes is also published here, paced to the recording's clock at `--rate`. Without `-o`
//! it is the only sink: the replay is watched, not kept. The server
//! listens on loopback only unless `--live-allow-remote` is given (the protocol has no
//! authentication). The replay starts when the first viewer connects, and after the last
//! message the server keeps serving until every viewer has disconnected, so the last state
//! stays on screen. `/map` and `/tf_static` are sent once in a recording; they are latched:
//! a viewer that subscribes later gets the latest one at once.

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

/// How long the replay waits after the first viewer connected, before it writes anything.
const HANDSHAKE: Duration = Duration::from_millis(500);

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

/// The running server and the channels made on it so far.
pub struct LiveSink {
    server: Option<WebSocketServerHandle>,
    context: Arc<Context>,
    channels: HashMap<(String, String), Arc<RawChannel>>,
    latched: Latched,
    rate: Rate,
    /// The first published log time and the wall time it went out (the pacing's origin).
    origin: Option<(u64, Instant)>,
}

impl std::fmt::Debug for LiveSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSink")
            .field("channels", &self.channels.len())
            .field("rate", &self.rate)
            .finish_non_exhaustive()
    }
}

impl LiveSink {
    /// Starts the server, prints where it is, and waits until a viewer connects.
    pub fn start(config: LiveConfig, say: &mut dyn FnMut(String)) -> anyhow::Result<Self> {
        let context = Context::new();
        let latched = Latched::default();
        let server = context
            .websocket_server()
            .name(format!("pf-replay {}", env!("CARGO_PKG_VERSION")))
            .bind(config.addr.ip().to_string(), config.addr.port())
            .capabilities([Capability::Time])
            .listener(Arc::new(Latch(latched.clone())))
            .start_blocking()
            .with_context(|| format!("starting the live view's server on {}", config.addr))?;
        let url = match config.addr {
            SocketAddr::V4(a) => format!("ws://{}:{}", a.ip(), server.port()),
            SocketAddr::V6(a) => format!("ws://[{}]:{}", a.ip(), server.port()),
        };
        say(format!(
            "live view at {url} (Foxglove or Lichtblick: Open connection > Foxglove WebSocket); \
             waiting for a viewer to connect"
        ));
        while server.client_count() == 0 {
            std::thread::sleep(POLL);
        }
        // Channels are made as the run first writes on them. Once, under heavy load, the
        // test client got /scan but never /pf/pose; the likely cause is a channel made while
        // the server was still registering the new client (counted, but not yet sent later
        // advertisements). A moment for the handshake before the first channel avoids that
        // gap; it was not seen again in the runs since.
        std::thread::sleep(HANDSHAKE);
        say("a viewer connected; replaying".to_owned());
        Ok(Self {
            server: Some(server),
            context,
            channels: HashMap::new(),
            latched,
            rate: config.rate,
            origin: None,
        })
    }

    /// Publishes a message the run writes, encoded once for the file and this view.
    pub fn write_encoded(&mut self, m: &Encoded<'_>) -> anyhow::Result<()> {
        let channel = self.channel(m)?;
        self.publish(&channel, m.topic, m.log_time_ns, m.data);
        Ok(())
    }

    /// After the last message: keeps serving until every viewer has disconnected, then stops.
    pub fn finish(mut self, say: &mut dyn FnMut(String)) {
        let Some(server) = self.server.take() else {
            return;
        };
        if server.client_count() > 0 {
            say(
                "replay done; still serving its last state until the viewer disconnects \
                 (Ctrl-C to stop)"
                    .to_owned(),
            );
        }
        while server.client_count() > 0 {
            std::thread::sleep(POLL);
        }
        server.stop().wait_blocking();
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
    fn publish(&mut self, channel: &Arc<RawChannel>, topic: &str, time_ns: u64, data: &[u8]) {
        let (first_ns, started) = *self.origin.get_or_insert((time_ns, Instant::now()));
        if let Rate::Times(rate) = self.rate {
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
        if LATCHED.contains(&topic) {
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
