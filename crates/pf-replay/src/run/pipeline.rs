//! The replay loop: stream the recording, filter, write.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use pf_core::sensor::SensorModelKind;
use pf_core::{ParticleFilter, Pose2, RangeTableConfig, ScanGeometry};
use pf_msgs::{Compression, McapWriter, MessageReader, WriterOptions, secs_from_ns, topics};

use super::frame::MapShift;
use super::input::{self, Event, MapSource, Probe};
use super::live::LiveSink;
use super::odometry::OdometryTracker;
use super::outputs::{OutputProfile, PendingScan, StepTimes, UpdateOutput};
use super::read_ahead::ReadAhead;
use super::sinks::Sinks;
use super::{RunConfig, RunSummary, provenance, snapshot};
use crate::table_cache::{self, CacheOutcome};
use pf_maps::{PlacedMap, is_ros_yaml};

/// The time window of a run, in nanoseconds after the recording's first message.
#[derive(Debug, Clone, Copy)]
struct Window {
    start_ns: u64,
    end_ns: Option<u64>,
}

impl Window {
    fn of(config: &RunConfig) -> Self {
        Self {
            start_ns: config.start_secs.map_or(0, pf_msgs::ns_from_secs),
            end_ns: config.end_secs.map(pf_msgs::ns_from_secs),
        }
    }
}

/// Replays `config.input` and writes `config.output` (and serves `config.live`); see the `run`
/// module docs.
pub fn replay(config: &RunConfig) -> anyhow::Result<RunSummary> {
    replay_with_bar(config, crate::progress::bar(0, "scans", config.quiet))
}

/// [`replay`] counting scans on `bar` (its length is set to the recording's scan count), so a
/// caller running several replays (`sweep`) can show one bar per run.
pub fn replay_with_bar(
    config: &RunConfig,
    bar: indicatif::ProgressBar,
) -> anyhow::Result<RunSummary> {
    let wall = Instant::now();
    let warn = |message: String| bar.suspend(|| eprintln!("warning: {message}"));

    let probe = input::probe(&config.input, config.map_file.as_deref(), &config.topics)?;
    probe.warnings.iter().cloned().for_each(warn);
    // Reading starts now, on its own thread, while the range table loads.
    let messages = ReadAhead::start(
        MessageReader::open(&config.input)?,
        Window::of(config).end_ns,
    )?;
    // Which laser mount the run uses (`--set`, else the recording's, else the parameters'),
    // everywhere: filter, range table, outputs, the recorded parameters.
    let mut mount_warnings = Vec::new();
    let recorded = super::mount::recorded(&config.input, &probe, &mut mount_warnings)?;
    mount_warnings.into_iter().for_each(warn);
    let mount = super::mount::MountChoice::decide(
        config.params.sensor.laser_offset_cm,
        config.laser_offset_set,
        recorded,
    );
    let mounted;
    let config = if mount.offset_cm == config.params.sensor.laser_offset_cm {
        config
    } else {
        let mut c = config.clone();
        c.params.sensor.laser_offset_cm = mount.offset_cm;
        c.params
            .validate()
            .with_context(|| format!("the laser mount of {}", config.input.display()))?;
        mounted = c;
        &mounted
    };
    let grid = Arc::new(probe.grid(&config.input)?);

    // Only the beam model reads the range table: the likelihood field neither
    // builds nor loads it.
    let (table, table_time, table_outcome) = match config.params.sensor.model {
        SensorModelKind::Beam => {
            let loaded = table_cache::load_or_build(
                &grid,
                &RangeTableConfig::from_params(&config.params),
                config.cache_dir.as_deref(),
                &mut |m| warn(m),
            )?;
            (Some(Arc::new(loaded.table)), loaded.elapsed, loaded.outcome)
        }
        SensorModelKind::LikelihoodField => (None, Duration::ZERO, CacheOutcome::NotNeeded),
    };
    let filter = ParticleFilter::with_table(&config.params, grid, table, config.seed)?;

    let mut inputs = vec![config.input.clone()];
    inputs.extend(config.map_file.iter().cloned());
    let options = WriterOptions {
        compression: Compression::Zstd,
        library: provenance::tool(),
        inputs,
        profile: config.profile.header_profile(),
    };
    let file = match &config.output {
        Some(path) => Some(McapWriter::create(path, &options)?),
        None => None,
    };
    let live = match config.live {
        Some(live) => {
            let bar = bar.clone();
            let say = move |message: String| bar.suspend(|| eprintln!("pf-replay run: {message}"));
            Some(LiveSink::new(live, Box::new(say))?)
        }
        None => None,
    };
    let mut out = Sinks::new(file, live)?;
    out.metadata(
        topics::META_PARAMS,
        provenance::params_record(config, &probe)?,
    )?;
    if config.passthrough {
        for (name, values) in pf_msgs::read_metadata(&config.input).unwrap_or_default() {
            out.metadata(&name, values)?;
        }
    }

    bar.set_length(probe.scan_count);
    // The bar has existed since the input was probed: measure its rate from the first scan, so
    // the time spent building the range table does not make the ETA read "30m" for a 1 s
    // replay (the elapsed time still counts from the start).
    bar.reset_eta();
    let mut state = Loop {
        config,
        probe: &probe,
        expected_scans: Arc::new(filter.expected_scans()),
        filter,
        out,
        outputs: super::outputs::for_profile(config.profile),
        odometry: OdometryTracker::default(),
        times: StepTimes::default(),
        filter_time: Duration::ZERO,
        read_time: Duration::ZERO,
        updates: 0,
        beam_evaluations: 0,
        particles: ParticleTally::default(),
        first_ns: None,
        last_ns: None,
        read_span_ns: 0,
        final_estimate: None,
        final_std_cm: 0.0,
        map_written: false,
        static_tf_written: false,
    };
    let truncated = state.stream(messages, &mut |m| warn(m), &mut || bar.inc(1))?;
    state.outputs.notes().into_iter().for_each(warn);
    bar.finish_and_clear();
    let Loop {
        out,
        updates,
        odometry,
        filter_time,
        read_time,
        beam_evaluations,
        particles,
        first_ns,
        last_ns,
        final_estimate,
        final_std_cm,
        read_span_ns,
        ..
    } = state;
    if updates == 0 {
        let window = match (config.start_secs, config.end_secs) {
            (None, None) => String::new(),
            (Some(start), _) if start * 1e9 > read_span_ns as f64 => format!(
                " in the --start/--end window: --start {start} s is past the recording's end \
                 ({:.1} s after its first message)",
                read_span_ns as f64 * 1e-9
            ),
            _ => " in the --start/--end window".to_owned(),
        };
        anyhow::bail!(
            "{}: no scan to filter{window}. The file has: {}",
            config.input.display(),
            input::describe_topics(&probe.topics)
        );
    }
    let output_bytes = out.finish()?;
    Ok(RunSummary {
        scans: updates,
        odometry_poses: odometry.poses(),
        motion_updates: odometry.moves(),
        log_span_secs: match (first_ns, last_ns) {
            (Some(a), Some(b)) => secs_from_ns(b.saturating_sub(a)),
            _ => 0.0,
        },
        wall: wall.elapsed(),
        table_time,
        table_outcome,
        filter_time,
        read_time,
        final_estimate,
        final_position_std_cm: final_std_cm,
        output_bytes,
        beam_evaluations,
        truncated,
        laser_mount: mount.describe(),
        particles: particles.counts(),
    })
}

/// Whether passthrough copies the input's `topic` (within the time window; `/map` whatever
/// its time): not the input's transforms, which the output's own chain replaces (see
/// `static_tf_message`), nor its `/map` when the output writes the map itself.
fn copied(topic: &str, override_map: bool) -> bool {
    if topic == topics::MAP {
        return !override_map;
    }
    ![topics::TF, topics::TF_STATIC].contains(&topic)
}

/// Running min, max and sum of the particle count after each update.
#[derive(Default)]
struct ParticleTally {
    min: usize,
    max: usize,
    sum: u64,
    updates: u64,
}

impl ParticleTally {
    fn add(&mut self, n: usize) {
        self.min = if self.updates == 0 {
            n
        } else {
            self.min.min(n)
        };
        self.max = self.max.max(n);
        self.sum += n as u64;
        self.updates += 1;
    }

    fn counts(&self) -> super::ParticleCounts {
        super::ParticleCounts {
            min: self.min,
            max: self.max,
            mean: self.sum as f64 / self.updates.max(1) as f64,
        }
    }
}

/// The state of the loop over the messages.
struct Loop<'a> {
    config: &'a RunConfig,
    probe: &'a Probe,
    filter: ParticleFilter,
    /// The filter's expected-scan casts, for the outputs ([`PendingScan`]).
    expected_scans: Arc<pf_core::agreement::ExpectedScans>,
    out: Sinks,
    /// The wire profile's writer of what the filter did.
    outputs: Box<dyn OutputProfile>,
    odometry: OdometryTracker,
    /// Time spent since the last update's timing was written.
    times: StepTimes,
    filter_time: Duration,
    /// Time fetching and decoding input messages (see [`RunSummary::read_time`]).
    read_time: Duration,
    updates: u64,
    beam_evaluations: u64,
    /// The particle count after each update, for the summary.
    particles: ParticleTally,
    /// Log time of the recording's first message, and of the last filtered event.
    first_ns: Option<u64>,
    last_ns: Option<u64>,
    /// How far past the first message reading went (the whole recording unless `--end`
    /// stopped it), ns: said when the window holds no scan.
    read_span_ns: u64,
    final_estimate: Option<Pose2>,
    final_std_cm: f64,
    /// Whether the `--map` file was written as `/map` yet.
    map_written: bool,
    /// Whether `/tf_static` was written yet.
    static_tf_written: bool,
}

impl Loop<'_> {
    /// Reads every message (from `reader`, started on the input); returns the damage that
    /// stopped reading early, if any.
    fn stream(
        &mut self,
        mut reader: ReadAhead,
        warn: &mut dyn FnMut(String),
        on_scan: &mut dyn FnMut(),
    ) -> anyhow::Result<Option<String>> {
        let input_path: PathBuf = self.config.input.clone();
        let indexed = reader.is_indexed();
        let window = Window::of(self.config);
        // The map the filter uses is written by the output profile rather than copied when
        // it came from `--map`, or when the profile writes maps its own way (ROS 2).
        let override_map =
            matches!(self.probe.map_source, MapSource::File(_)) || self.outputs.rewrites_map();
        if self.config.passthrough {
            for channel in reader.summary_channels() {
                if copied(&channel.topic, override_map) && self.outputs.carries(channel) {
                    self.out.declare_raw(channel)?;
                }
            }
        }
        let mut decoder = input::Events::new(self.probe);
        let mut events = Vec::new();
        loop {
            let fetch = Instant::now();
            let Some(message) = reader.next() else { break };
            self.read_time += fetch.elapsed();
            let message = match message {
                Ok(m) => m,
                Err(e @ pf_msgs::Error::Truncated { .. }) => {
                    let damage = e.to_string();
                    warn(format!("{damage}; localized up to the damage"));
                    decoder.finish(&mut events);
                    self.apply(&mut events, on_scan)?;
                    return Ok(Some(damage));
                }
                Err(e) => return Err(e.into()),
            };
            let time_ns = message.log_time_ns;
            let first_ns = *self.first_ns.get_or_insert(time_ns);
            if override_map && self.config.passthrough && !self.map_written {
                self.write_map_file(first_ns)?;
            }
            if !self.static_tf_written {
                let mount_cm = self.config.params.sensor.laser_offset_cm;
                let statics = match &self.probe.ros2 {
                    Some(plan) => plan.static_tf_message(first_ns),
                    None => super::outputs::static_tf_message(first_ns, mount_cm),
                };
                self.outputs.static_tf(&mut self.out, first_ns, &statics)?;
                self.static_tf_written = true;
            }
            let since_first = time_ns.saturating_sub(first_ns);
            self.read_span_ns = self.read_span_ns.max(since_first);
            if window.end_ns.is_some_and(|end| since_first > end) {
                if indexed {
                    break;
                }
                continue;
            }
            let in_window = since_first >= window.start_ns;
            if self.config.passthrough
                && copied(message.topic(), override_map)
                && (in_window || message.topic() == topics::MAP)
            {
                self.outputs.passthrough(&mut self.out, &message)?;
            }
            if !in_window {
                continue;
            }
            let decode = Instant::now();
            decoder.events_of(&message, &input_path, &mut events)?;
            self.read_time += decode.elapsed();
            self.apply(&mut events, on_scan)?;
        }
        decoder.finish(&mut events);
        self.apply(&mut events, on_scan)?;
        Ok(None)
    }

    /// Runs the filter on `events` (emptying it).
    fn apply(&mut self, events: &mut Vec<Event>, on_scan: &mut dyn FnMut()) -> anyhow::Result<()> {
        for event in events.drain(..) {
            match event {
                Event::Odometry { time_ns, pose } => {
                    self.odometry.advance(pose);
                    self.last_ns = Some(time_ns);
                }
                Event::Scan {
                    time_ns,
                    odom,
                    geometry,
                    ranges_cm,
                } => {
                    if let Some(pose) = odom {
                        self.odometry.advance(pose);
                    }
                    self.sensor_step(time_ns, &geometry, &ranges_cm)?;
                    self.last_ns = Some(time_ns);
                    on_scan();
                }
            }
        }
        Ok(())
    }

    /// The `--map` file as `/map`, at the recording's first time, before anything else.
    fn write_map_file(&mut self, time_ns: u64) -> anyhow::Result<()> {
        let placed = PlacedMap {
            grid: self.probe.map.clone(),
            origin_x_m: self.probe.map_origin_m.0,
            origin_y_m: self.probe.map_origin_m.1,
        };
        let percent_only =
            matches!(&self.probe.map_source, MapSource::File(path) if is_ros_yaml(path));
        self.outputs
            .map(&mut self.out, time_ns, &placed, percent_only)?;
        self.map_written = true;
        Ok(())
    }

    /// The motion update before a scan (the odometry since the last one, composed, see
    /// [`OdometryTracker`]) and the sensor update with the scan, in one call: the filter
    /// runs the two in one pass where it can ([`ParticleFilter::predict_and_update`]), and
    /// `/pf/timing`'s motion time is in its sensor time then.
    fn sensor_step(
        &mut self,
        time_ns: u64,
        geometry: &ScanGeometry,
        ranges_cm: &[f32],
    ) -> anyhow::Result<()> {
        let start = Instant::now();
        let report = match self.odometry.due() {
            Some((previous, now)) => self
                .filter
                .predict_and_update(previous, now, geometry, ranges_cm),
            None => self.filter.update(geometry, ranges_cm),
        };
        let spent = start.elapsed();
        let resampling = self.filter.last_resample_time().min(spent);
        let motion = self.filter.last_motion_time().min(spent - resampling);
        self.times.motion += motion;
        self.times.sensor += spent - resampling - motion;
        self.times.resample += resampling;
        self.filter_time += spent;
        let params = &self.config.params;
        let used_beams = ranges_cm
            .len()
            .div_ceil(params.sensor.beam_subsample.max(1));
        self.beam_evaluations += (self.filter.len() * used_beams) as u64;
        self.particles.add(self.filter.len());

        let estimate = self.filter.estimate();
        // Cast where the profile writes it (the JSON profile: on the output file's thread).
        let pending = PendingScan {
            scans: self.expected_scans.clone(),
            robot_pose: estimate.mean,
            ranges_cm: ranges_cm.to_vec(),
        };
        // The filter works in the grid's frame; what is written is in `map`.
        let shift = MapShift::from_origin_m(self.probe.map_origin_m);
        let estimate = shift.estimate(estimate);
        let output = UpdateOutput {
            time_ns,
            update_index: self.updates,
            particle_count: self.filter.len(),
            hypotheses: self.filter.hypothesis_count(),
            sensor_model: self.filter.sensor_model(),
            estimate,
            report,
            odom: self.odometry.latest(),
            geometry: *geometry,
            expected_ranges_cm: Vec::new(),
            beam_agreement: 0.0,
            pending: Some(pending),
            laser_offset_cm: params.sensor.laser_offset_cm,
        };
        self.outputs.update(&mut self.out, output)?;
        let every = self.config.snapshot_every;
        if every > 0 && self.updates.is_multiple_of(every) {
            let view = self.filter.particles();
            let (x_map, y_map): (Vec<f64>, Vec<f64>) = if shift.is_zero() {
                (Vec::new(), Vec::new())
            } else {
                (
                    view.x_cm.iter().map(|&x| shift.x(x)).collect(),
                    view.y_cm.iter().map(|&y| shift.y(y)).collect(),
                )
            };
            let particles = snapshot::Particles {
                x_cm: if shift.is_zero() { view.x_cm } else { &x_map },
                y_cm: if shift.is_zero() { view.y_cm } else { &y_map },
                theta_rad: view.theta_rad,
                weight: view.weight,
            };
            let max = self.config.snapshot_max;
            self.outputs
                .particles(&mut self.out, time_ns, particles, max)?;
        }
        let times = std::mem::take(&mut self.times);
        self.outputs.timing(&mut self.out, time_ns, &times)?;
        if self.updates == 0 {
            // Every output channel now has its first message: the live view may listen.
            self.out.serve_live()?;
        }
        self.updates += 1;
        self.final_estimate = Some(estimate.mean);
        self.final_std_cm = (estimate.cov[0][0] + estimate.cov[1][1]).max(0.0).sqrt();
        Ok(())
    }
}
