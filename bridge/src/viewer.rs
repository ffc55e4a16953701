//! The Rerun view of a run: bus messages ([`Description`], [`GroundTruth`], [`Event`], lockstep
//! round trips) ⇒ a Rerun recording, written to an `.rrd` file and/or streamed to a live viewer.
//!
//! # Threading and cost
//!
//! [`RunViewer`] is meant to live on its own thread behind a bounded, lossy queue: no call blocks
//! on a viewer. Each `log_*` call only hands rows to Rerun's batcher thread; the `.rrd` is written
//! by Rerun's file-writer thread. The live viewer gets its messages through a bounded queue of its
//! own ([`LIVE_QUEUE_MESSAGES`]) drained by a forwarding thread: when the viewer is missing or
//! slow that queue overflows and messages are dropped (counted in [`FinishReport`]) instead of
//! stalling the recording. The `.rrd` never loses anything. [`RunViewer::finish`] is bounded by
//! its timeout; a viewer that is still being flushed then is left to a detached thread.
//!
//! # Timelines
//!
//! `step` (sequence, the step index `k`) and `sim_time` (duration, `k·control_period`). Events
//! that carry only a time get `step = ⌊time/control_period⌋`; events that carry only `k` get
//! `sim_time = k·control_period`.
//!
//! # Decimation
//!
//! Scene and series are logged at steps `k` with `k mod stride = 0`, where
//! `stride = ⌈(1/scene_rate_hz)/control_period⌉` (≥ 1): at most `scene_rate_hz` samples per
//! simulated second, always including `k = 0` ([`RunViewer::wants`]). The round-trip series logs,
//! at those steps, the largest round trip since the previous logged point, so spikes survive.
//!
//! # Entity paths
//!
//! `<name>` is a finger's [`FingerDescription::name`](handsim_schemas::FingerDescription::name).
//!
//! Scene (a 2-D view; coordinates in metres, **`y` negated**: Rerun's 2-D views draw `y`
//! downwards, so world `(x, y)` is logged as `(x, −y)` to keep world-up up on screen):
//!
//! | path | archetype | content |
//! |---|---|---|
//! | `scene/fingers/<name>/links` | `LineStrips2D` | base joint → … → last joint → tip centre |
//! | `scene/fingers/<name>/joints` | `Points2D` | the joints |
//! | `scene/fingers/<name>/tip` | `LineStrips2D` | the hemispherical tip (half circle of radius `tip_radius_m` around the tip centre, facing along the last link, closed by its diameter) |
//! | `scene/object` | `LineStrips2D` | disc outline and/or flat faces (segments [`FACE_LENGTH_TIP_RADII`] tip radii long, centred on the foot of the face normal) |
//! | `scene/object/mark` | `LineStrips2D` | orientation mark: object origin → rim (disc) or one face half-length, along the object angle |
//! | `scene/contacts/<name>/normal_force` | `Arrows2D` | `f·n` at the contact point: force of the tip on the object, `n` from the tip into the object; empty while not in contact |
//! | `scene/contacts/<name>/tangential_force` | `Arrows2D` | `λ·t`, `t = s·n⊥` (`s`: the finger's handedness, inferred from the link angles, see below); empty while not in contact or while `s` is unknown |
//! | `scene/theta_hat` | `LineStrips2D` | paper 000's `θ̂` line: first finger's tip centre → second finger's tip centre (`θ̂ = atan((y1 − y2)/(x2 − x1))` is its clockwise angle) |
//!
//! Force arrows are `force_arrow_m_per_n` metres per newton ([`ViewerOptions`], default
//! [`DEFAULT_FORCE_ARROW_M_PER_N`]). The handedness `s` is not in the [`Description`]; it is
//! inferred once per finger from a state where a distal joint angle `q_j` is not near zero: the
//! angle from link `j−1` to link `j` is `s·q_j`.
//!
//! Time series (`Scalars`, named and coloured by a static `SeriesLines` logged with the first
//! value; a series whose signal never appears, e.g. `f_d` under a law without it, does not exist):
//!
//! | path | value |
//! |---|---|
//! | `series/force/<name>/f` | contact `normal_force_n` [N] |
//! | `series/force/<name>/f_d` | signal `f_d_<name>_n` [N] |
//! | `series/tangential/<name>/lambda` | contact `tangential_force_n` [N] |
//! | `series/tangential/<name>/lambda_d` | signal `lambda_d_<name>_n` [N] |
//! | `series/alpha/<name>` | contact `alpha_rad` [rad] |
//! | `series/friction_cone/<name>` | contact `friction_cone_ratio` (`|λ|/(μ·f)`) |
//! | `series/object/theta_cw` | `−object.angle_rad` [rad]: the papers' clockwise `θ` |
//! | `series/object/theta_hat_cw` | signal `theta_hat_rad` [rad] (clockwise by construction) |
//! | `series/object/delta_theta_bar_cw` | signal `delta_theta_bar_rad` [rad] (`θ̂ − θ_d`, clockwise) |
//! | `series/energy/{kinetic,gravity,elastic,total}` | `energy.*_j` [J] |
//! | `series/residuals/position` | `residuals.position_max_m` [m] |
//! | `series/residuals/velocity` | `residuals.velocity_max_m_per_s` [m/s] |
//! | `series/residuals/no_slip` | `residuals.no_slip_max_m_per_s` [m/s] |
//! | `series/lockstep/round_trip_us` | lockstep round trip [µs] (max over the decimation window) |
//!
//! Non-finite values (e.g. an infinite friction-cone ratio) are not logged.
//!
//! Events: `events` (`TextLog`, one row per event, level `WARN` for faults, `ERROR` for an
//! abnormal end). [`RunViewer::log_ground_truth`] does not log [`GroundTruth::events`]: plant
//! events are also published on the event topic, and are logged once, by
//! [`RunViewer::log_event`].
//!
//! The blueprint (sent with the recording) shows the scene and the events beside a grid of
//! time-series views, one per `series/<group>`, on the `sim_time` timeline.
//!
//! A 3-D plant's run ([`Space::Spatial`]) has a 3-D scene and series of its own, logged from
//! [`SpatialGroundTruth`] by [`RunViewer::log_spatial_ground_truth`]: see [`spatial`]; events
//! and round trips are as above.

mod spatial;

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use handsim_schemas::{
    ContactTruth, Description, Event, FinishReason, GroundTruth, ObjectGeometry, Space, SpatialGroundTruth,
};
use rerun::blueprint::{
    Blueprint, ContainerLike, Grid, Horizontal, Spatial2DView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_uri;
use rerun::log::{ChunkBatcherConfig, LogMsg};
use rerun::sink::{FileSink, FileSinkOptions, GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};
use rerun::{
    Arrows2D, AsComponents, Color, EntityPath, LineStrips2D, Points2D, Radius, RecordingStream, RecordingStreamBuilder,
    RecordingStreamError, Scalars, SeriesLines, TextLog, TextLogLevel,
};

/// Default scene (and series) rate.
pub const DEFAULT_SCENE_RATE_HZ: f64 = 60.0;
/// Default force-arrow scale: 2.5 N (paper 000's `f_d`) draws 25 mm, half a 50 mm disc radius.
pub const DEFAULT_FORCE_ARROW_M_PER_N: f64 = 0.01;
/// Length of a drawn flat face, in tip radii (the largest tip radius of the hand).
pub const FACE_LENGTH_TIP_RADII: f64 = 3.0;
/// Capacity of the queue to the live viewer's forwarding thread; overflow is dropped.
pub const LIVE_QUEUE_MESSAGES: usize = 1024;
/// Where a spawned viewer listens when no `connect_url` gives the port.
pub const DEFAULT_VIEWER_URL: &str = rerun::DEFAULT_CONNECT_URL;

/// re_grpc_client 0.36.3 queues 100 messages until it connects, and its shutdown flush blocks
/// forever on a full queue: while unconnected the forwarder hands it at most this many (the
/// store info, the blueprint and the static scene come first) and drops the rest.
const UNCONNECTED_MESSAGES: usize = 64;
/// How long `new` waits for a spawned viewer to accept connections (data logged before it does
/// is mostly dropped from the live view).
const SPAWN_BIND_WAIT: Duration = Duration::from_secs(3);
/// Batching period with a live viewer (Rerun's file default, 200 ms, makes the live view jerky;
/// its live default, 8 ms, makes many tiny chunks in the `.rrd`).
const LIVE_FLUSH_TICK: Duration = Duration::from_millis(50);
const CIRCLE_SEGMENTS: usize = 64;
const HEMISPHERE_SEGMENTS: usize = 24;
/// Below this `|q_j|` the link angles say nothing reliable about the handedness.
const HANDEDNESS_MIN_JOINT_RAD: f64 = 1e-3;
/// Largest mismatch between `|angle from link j−1 to link j|` and `|q_j|` accepted as consistent.
const HANDEDNESS_TOLERANCE_RAD: f64 = 1e-6;

const TIMELINE_STEP: &str = "step";
const TIMELINE_SIM_TIME: &str = "sim_time";
const LINE_RADIUS_UI: f32 = 1.5;
const JOINT_RADIUS_UI: f32 = 3.0;

const FINGER_COLORS: [[u8; 3]; 6] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
    [188, 189, 34],
];
const OBJECT_COLOR: [u8; 3] = [90, 90, 90];
const NORMAL_FORCE_COLOR: [u8; 3] = [214, 39, 40];
const TANGENTIAL_FORCE_COLOR: [u8; 3] = [23, 190, 207];
const THETA_HAT_COLOR: [u8; 3] = [30, 30, 30];

/// Where the recording goes. At least one sink is required.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ViewerSinks {
    /// The `.rrd` file (complete, footer included, once [`RunViewer::finish`] returns `Ok`).
    pub rrd: Option<PathBuf>,
    /// A live viewer, e.g. `rerun+http://127.0.0.1:9876/proxy` (best effort, lossy).
    pub connect_url: Option<String>,
    /// Start a local viewer (`rerun` from `PATH`) on `connect_url`'s port (default 9876) unless
    /// something already listens there, and stream to it.
    pub spawn_viewer: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ViewerOptions {
    /// Largest rate of logged steps per simulated second (see the module doc, Decimation).
    pub scene_rate_hz: f64,
    /// Force-arrow length per newton.
    pub force_arrow_m_per_n: f64,
    pub application_id: String,
    pub recording_name: String,
    /// End the .rrd with its footer manifest (fast random access). Rerun keeps a manifest
    /// entry per chunk in memory until the end (≈ 70 bytes per step at 60 Hz), so very long
    /// runs go without; `rerun rrd optimize` adds it afterwards.
    pub rrd_footer: bool,
}

impl Default for ViewerOptions {
    fn default() -> Self {
        Self {
            scene_rate_hz: DEFAULT_SCENE_RATE_HZ,
            force_arrow_m_per_n: DEFAULT_FORCE_ARROW_M_PER_N,
            application_id: "handsim".into(),
            recording_name: "run".into(),
            rrd_footer: true,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error("no viewer sink: set an .rrd path, a viewer URL or spawn_viewer")]
    NoSink,
    #[error("scene_rate_hz = {scene_rate_hz}: must be finite and positive")]
    InvalidSceneRate { scene_rate_hz: f64 },
    #[error("force_arrow_m_per_n = {force_arrow_m_per_n}: must be finite and positive")]
    InvalidForceScale { force_arrow_m_per_n: f64 },
    #[error("control_period_ns = 0 in the description: steps cannot be decimated")]
    InvalidControlPeriod { control_period_ns: u64 },
    #[error("application id {application_id:?}: {reason}")]
    InvalidApplicationId { application_id: String, reason: String },
    #[error("viewer URL {url:?}: {reason} (expected e.g. rerun+http://127.0.0.1:9876/proxy)")]
    InvalidUrl { url: String, reason: String },
    #[error("cannot spawn a Rerun viewer on port {port}: {source}")]
    Spawn {
        port: u16,
        #[source]
        source: rerun::SpawnError,
    },
    #[error("cannot create {path}: {source}")]
    CreateRrd {
        path: PathBuf,
        #[source]
        source: rerun::sink::FileSinkError,
    },
    #[error("cannot start the {name} thread: {source}")]
    Thread {
        name: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot start the recording: {0}")]
    Recording(#[source] RecordingStreamError),
    #[error("cannot log {entity_path}: {source}")]
    Log {
        entity_path: String,
        #[source]
        source: RecordingStreamError,
    },
    #[error("a {got:?} ground truth given to the view of a {space:?} plant")]
    WrongSpace { space: Space, got: Space },
    #[error("{path} not closed within {timeout:?}: it may lack its footer")]
    RrdTimeout { path: PathBuf, timeout: Duration },
}

/// What [`RunViewer::finish`] can tell about the live viewer (the `.rrd` is complete on `Ok`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FinishReport {
    /// Messages the live viewer never got: its queue was full (slow or missing viewer) or it was
    /// not connected yet.
    pub live_messages_dropped: u64,
    /// Whether the live stream was flushed to the viewer within the timeout; `None` without one.
    pub live_flushed: Option<bool>,
}

/// A run's Rerun recording. See the module doc.
pub struct RunViewer {
    rec: RecordingStream,
    rrd: Option<PathBuf>,
    live: Option<LiveLink>,
    control_period_ns: u64,
    stride_steps: u64,
    force_arrow_m_per_n: f64,
    fingers: Vec<FingerView>,
    object: ObjectOutline,
    theta_hat_line: EntityPath,
    events: EntityPath,
    theta: Series,
    theta_hat: Series,
    delta_theta_bar: Series,
    energy: [Series; 4],
    residuals: [Series; 3],
    round_trip: Series,
    /// Largest round trip since the last logged one.
    round_trip_window_ns: Option<u64>,
    /// The scene of a 3-D plant (`None`: planar, the fields above draw it).
    spatial: Option<spatial::SpatialScene>,
}

impl RunViewer {
    /// Description ⇒ a recording stream with the sinks and the blueprint. May take up to a few
    /// seconds when it spawns a viewer (waiting for it to listen); never blocks on a viewer later.
    pub fn new(description: &Description, sinks: &ViewerSinks, options: &ViewerOptions) -> Result<Self, ViewerError> {
        if !(options.scene_rate_hz.is_finite() && options.scene_rate_hz > 0.0) {
            return Err(ViewerError::InvalidSceneRate {
                scene_rate_hz: options.scene_rate_hz,
            });
        }
        if !(options.force_arrow_m_per_n.is_finite() && options.force_arrow_m_per_n > 0.0) {
            return Err(ViewerError::InvalidForceScale {
                force_arrow_m_per_n: options.force_arrow_m_per_n,
            });
        }
        if description.control_period_ns == 0 {
            return Err(ViewerError::InvalidControlPeriod { control_period_ns: 0 });
        }
        let live_uri = live_viewer_uri(sinks)?;
        if sinks.rrd.is_none() && live_uri.is_none() {
            return Err(ViewerError::NoSink);
        }

        let mut sink_list: Vec<Box<dyn LogSink>> = Vec::new();
        // The file first: MultiSink flushes its sinks in order.
        if let Some(path) = &sinks.rrd {
            let file_options = FileSinkOptions {
                write_footer: options.rrd_footer,
            };
            let file = FileSink::with_options(path, file_options).map_err(|source| ViewerError::CreateRrd {
                path: path.clone(),
                source,
            })?;
            sink_list.push(Box::new(file));
        }
        let application_id = rerun::ApplicationId::try_new(options.application_id.as_str()).map_err(|err| {
            ViewerError::InvalidApplicationId {
                application_id: options.application_id.clone(),
                reason: err.to_string(),
            }
        })?;
        let mut builder = RecordingStreamBuilder::new(application_id)
            .recording_name(options.recording_name.as_str())
            // The .rrd is a run output: the `RERUN=off` environment switch must not drop it.
            .enabled(true)
            .with_blueprint(match description.space {
                Space::Planar => blueprint(),
                Space::Spatial => spatial::blueprint(),
            });
        let live = match live_uri {
            Some(uri) => {
                let (sink, link) = LiveSink::start(uri)?;
                sink_list.push(Box::new(sink));
                builder = builder.batcher_config(ChunkBatcherConfig {
                    flush_tick: LIVE_FLUSH_TICK,
                    ..ChunkBatcherConfig::DEFAULT
                });
                Some(link)
            }
            None => None,
        };
        let rec = builder.set_sinks(sink_list).map_err(ViewerError::Recording)?;

        let largest_tip_radius_m = description.fingers.iter().map(|f| f.tip_radius_m).fold(0.0, f64::max);
        let mut joint_offset = 0;
        let fingers = description
            .fingers
            .iter()
            .enumerate()
            .map(|(i, finger)| {
                let view = FingerView::new(finger, joint_offset, FINGER_COLORS[i % FINGER_COLORS.len()]);
                joint_offset += view.dof;
                view
            })
            .collect();
        let [c0, c1, c2, c3, ..] = FINGER_COLORS;
        Ok(Self {
            rec,
            rrd: sinks.rrd.clone(),
            live,
            control_period_ns: description.control_period_ns,
            stride_steps: stride_steps(description.control_period_ns, options.scene_rate_hz),
            force_arrow_m_per_n: options.force_arrow_m_per_n,
            fingers,
            object: ObjectOutline::new(
                &description.object_geometry,
                FACE_LENGTH_TIP_RADII / 2.0 * largest_tip_radius_m,
            ),
            theta_hat_line: "scene/theta_hat".into(),
            events: "events".into(),
            theta: Series::new("series/object/theta_cw", "θ (clockwise) [rad]", c0, 2.0),
            theta_hat: Series::new("series/object/theta_hat_cw", "θ̂ (clockwise) [rad]", c1, 2.0),
            delta_theta_bar: Series::new("series/object/delta_theta_bar_cw", "Δθ̄ = θ̂ − θ_d [rad]", c2, 1.0),
            energy: [
                Series::new("series/energy/kinetic", "kinetic [J]", c0, 1.5),
                Series::new("series/energy/gravity", "gravity [J]", c1, 1.5),
                Series::new("series/energy/elastic", "elastic [J]", c2, 1.5),
                Series::new("series/energy/total", "total [J]", c3, 2.5),
            ],
            residuals: [
                Series::new("series/residuals/position", "max |position constraint| [m]", c0, 1.5),
                Series::new("series/residuals/velocity", "max |constraint velocity| [m/s]", c1, 1.5),
                Series::new("series/residuals/no_slip", "max |slip velocity| [m/s]", c2, 1.5),
            ],
            round_trip: Series::new("series/lockstep/round_trip_us", "round trip (window max) [µs]", c0, 1.5),
            round_trip_window_ns: None,
            spatial: (description.space == Space::Spatial).then(|| spatial::SpatialScene::new(description)),
        })
    }

    /// Whether step `k` is logged: `k` is a multiple of [`Self::stride_steps`] (so `k = 0` is).
    pub fn wants(&self, k: u64) -> bool {
        k.is_multiple_of(self.stride_steps)
    }

    /// Steps between two logged ones (≥ 1), from the control period and `scene_rate_hz`.
    pub fn stride_steps(&self) -> u64 {
        self.stride_steps
    }

    /// Ground truth of step `k` ⇒ scene and series at `step = k`, `sim_time = time_ns`. Steps
    /// that are not [`wanted`](Self::wants) are ignored, so a caller may pass every step.
    /// [`GroundTruth::events`] are not logged (see the module doc).
    pub fn log_ground_truth(&mut self, gt: &GroundTruth) -> Result<(), ViewerError> {
        if !self.wants(gt.k) {
            return Ok(());
        }
        if self.spatial.is_some() {
            return Err(ViewerError::WrongSpace {
                space: Space::Spatial,
                got: Space::Planar,
            });
        }
        self.set_time(gt.k, gt.time_ns);
        self.log_fingers(gt)?;
        self.log_object(gt)?;
        for contact in &gt.contacts {
            self.log_contact(contact, gt)?;
        }
        if let [first, second, ..] = gt.tips.as_slice() {
            let line = [view(first.tip_center_in_world), view(second.tip_center_in_world)];
            log(&self.rec, &self.theta_hat_line, &strips([line], THETA_HAT_COLOR))?;
        }
        let rec = &self.rec;
        if let Some(object) = &gt.object {
            self.theta.log(rec, -object.angle_rad)?;
        }
        if let Some(v) = signal(gt, "theta_hat_rad") {
            self.theta_hat.log(rec, v)?;
        }
        if let Some(v) = signal(gt, "delta_theta_bar_rad") {
            self.delta_theta_bar.log(rec, v)?;
        }
        let e = &gt.energy;
        for (series, value) in self
            .energy
            .iter_mut()
            .zip([e.kinetic_j, e.gravity_j, e.elastic_j, e.total_j])
        {
            series.log(rec, value)?;
        }
        let r = &gt.residuals;
        let residuals = [r.position_max_m, r.velocity_max_m_per_s, r.no_slip_max_m_per_s];
        for (series, value) in self.residuals.iter_mut().zip(residuals) {
            series.log(rec, value)?;
        }
        Ok(())
    }

    /// A 3-D plant's ground truth of step `k` ⇒ its scene and series (see [`spatial`]), like
    /// [`Self::log_ground_truth`] for planar plants.
    pub fn log_spatial_ground_truth(&mut self, gt: &SpatialGroundTruth) -> Result<(), ViewerError> {
        if !self.wants(gt.k) {
            return Ok(());
        }
        self.set_time(gt.k, gt.time_ns);
        let Some(scene) = self.spatial.as_mut() else {
            return Err(ViewerError::WrongSpace {
                space: Space::Planar,
                got: Space::Spatial,
            });
        };
        scene.log(&self.rec, gt, self.force_arrow_m_per_n)
    }

    /// One event as a `TextLog` row at its own step/time.
    pub fn log_event(&mut self, event: &Event) -> Result<(), ViewerError> {
        let (at, level) = event_time_and_level(event);
        let (k, time_ns) = match at {
            EventTime::Ns(time_ns) => (time_ns / self.control_period_ns, time_ns),
            EventTime::Step(k) => (k, k.saturating_mul(self.control_period_ns)),
        };
        self.set_time(k, time_ns);
        log(
            &self.rec,
            &self.events,
            &TextLog::new(format!("{event:?}")).with_level(level),
        )
    }

    /// The lockstep round trip of step `k`. Logged at [wanted](Self::wants) steps as the largest
    /// round trip passed since the previous logged one; call it for every step.
    pub fn log_round_trip(&mut self, k: u64, time_ns: u64, round_trip_ns: u64) -> Result<(), ViewerError> {
        let worst_ns = self
            .round_trip_window_ns
            .map_or(round_trip_ns, |w| w.max(round_trip_ns));
        if !self.wants(k) {
            self.round_trip_window_ns = Some(worst_ns);
            return Ok(());
        }
        self.round_trip_window_ns = None;
        self.set_time(k, time_ns);
        self.round_trip.log(&self.rec, worst_ns as f64 / 1e3)
    }

    /// Flushes and closes the recording within `timeout`. `Ok`: the `.rrd` is complete (footer
    /// written). The live viewer gets whatever is left of `timeout`; if it is not flushed by
    /// then, a detached thread keeps trying (bounded by Rerun's 5 s connect timeout when it never
    /// connected) and [`FinishReport::live_flushed`] is `Some(false)`.
    pub fn finish(self, timeout: Duration) -> Result<FinishReport, ViewerError> {
        let deadline = Instant::now() + timeout;
        let Self { rec, rrd, live, .. } = self;
        // Dropping the last handle flushes the batcher and drops the sinks: the file writer
        // writes the footer, the live queue closes. Done on a thread so that a stuck disk cannot
        // hold the caller beyond `timeout`.
        let (closed_tx, closed_rx) = mpsc::sync_channel(1);
        spawn_named("rerun-close", move || {
            drop(rec);
            closed_tx.send(()).ok();
        })?;
        let closed = closed_rx.recv_timeout(timeout).is_ok();
        let live_flushed = live.as_ref().map(|l| {
            let left = deadline.saturating_duration_since(Instant::now());
            closed && l.done.recv_timeout(left).is_ok()
        });
        let report = FinishReport {
            // Read after the forwarder's last chance to drop more.
            live_messages_dropped: live.map_or(0, |l| l.dropped.load(Ordering::Relaxed)),
            live_flushed,
        };
        match rrd {
            Some(path) if !closed => Err(ViewerError::RrdTimeout { path, timeout }),
            _ => Ok(report),
        }
    }

    fn set_time(&self, k: u64, time_ns: u64) {
        self.rec
            .set_time_sequence(TIMELINE_STEP, i64::try_from(k).unwrap_or(i64::MAX));
        self.rec.set_time(TIMELINE_SIM_TIME, Duration::from_nanos(time_ns));
    }

    fn log_fingers(&mut self, gt: &GroundTruth) -> Result<(), ViewerError> {
        for (finger, tip) in self.fingers.iter_mut().zip(&gt.tips) {
            let mut chain = tip.joints_in_world_m.clone();
            chain.push(tip.tip_center_in_world);
            if finger.handedness.is_none() {
                let q = gt.q_rad.get(finger.joint_offset..finger.joint_offset + finger.dof);
                finger.handedness = q.and_then(|q| infer_handedness(&chain, q));
            }
            let color = finger.color;
            log(
                &self.rec,
                &finger.links,
                &strips([chain.iter().map(|&p| view(p))], color),
            )?;
            let joints = Points2D::new(tip.joints_in_world_m.iter().map(|&p| view(p)))
                .with_radii([Radius::new_ui_points(JOINT_RADIUS_UI)])
                .with_colors([rgb(color)]);
            log(&self.rec, &finger.joints, &joints)?;
            let hemisphere = (0..=HEMISPHERE_SEGMENTS)
                .map(|i| tip.tip_angle_rad - FRAC_PI_2 + PI * i as f64 / HEMISPHERE_SEGMENTS as f64)
                .map(|a| add(tip.tip_center_in_world, scale(finger.tip_radius_m, angle_dir(a))))
                .chain(std::iter::once(add(
                    tip.tip_center_in_world,
                    scale(finger.tip_radius_m, angle_dir(tip.tip_angle_rad - FRAC_PI_2)),
                )))
                .map(view);
            log(&self.rec, &finger.tip, &strips([hemisphere], color))?;
        }
        Ok(())
    }

    fn log_object(&mut self, gt: &GroundTruth) -> Result<(), ViewerError> {
        let (Some(object), false) = (&gt.object, self.object.strips_in_object_m.is_empty()) else {
            return Ok(());
        };
        let to_world = |p: [f64; 2]| add(object.position_m, rotate(object.angle_rad, p));
        let outline = self
            .object
            .strips_in_object_m
            .iter()
            .map(|s| s.iter().map(|&p| view(to_world(p))));
        log(&self.rec, &self.object.outline, &strips(outline, OBJECT_COLOR))?;
        let mark = [
            view(object.position_m),
            view(to_world([self.object.mark_length_m, 0.0])),
        ];
        log(&self.rec, &self.object.mark, &strips([mark], OBJECT_COLOR))
    }

    fn log_contact(&mut self, contact: &ContactTruth, gt: &GroundTruth) -> Result<(), ViewerError> {
        let Some(finger) = self.fingers.iter_mut().find(|f| f.name == contact.finger) else {
            return Ok(());
        };
        let n = contact.normal_in_world;
        let tangent = finger.handedness.map(|s| scale(s, [-n[1], n[0]]));
        let origin = view(contact.contact_point_in_world);
        let arrow = |vector: Option<[f64; 2]>, color| {
            let vector = vector.filter(|_| contact.in_contact);
            Arrows2D::from_vectors(vector.map(|v| view(scale(self.force_arrow_m_per_n, v))))
                .with_origins(vector.map(|_| origin))
                .with_radii([Radius::new_ui_points(LINE_RADIUS_UI)])
                .with_colors([rgb(color)])
        };
        let normal = arrow(Some(scale(contact.normal_force_n, n)), NORMAL_FORCE_COLOR);
        let tangential = arrow(
            tangent.map(|t| scale(contact.tangential_force_n, t)),
            TANGENTIAL_FORCE_COLOR,
        );
        log(&self.rec, &finger.normal_force, &normal)?;
        log(&self.rec, &finger.tangential_force, &tangential)?;
        let rec = &self.rec;
        finger.f.log(rec, contact.normal_force_n)?;
        finger.lambda.log(rec, contact.tangential_force_n)?;
        finger.alpha.log(rec, contact.alpha_rad)?;
        finger.friction_cone.log(rec, contact.friction_cone_ratio)?;
        if let Some(v) = signal(gt, &finger.f_d_signal) {
            finger.f_d.log(rec, v)?;
        }
        if let Some(v) = signal(gt, &finger.lambda_d_signal) {
            finger.lambda_d.log(rec, v)?;
        }
        Ok(())
    }
}

/// One finger's entity paths, series and learnt handedness.
struct FingerView {
    name: String,
    joint_offset: usize,
    dof: usize,
    tip_radius_m: f64,
    /// `s = ±1`, once inferred ([`infer_handedness`]).
    handedness: Option<f64>,
    color: [u8; 3],
    links: EntityPath,
    joints: EntityPath,
    tip: EntityPath,
    normal_force: EntityPath,
    tangential_force: EntityPath,
    f: Series,
    f_d: Series,
    lambda: Series,
    lambda_d: Series,
    alpha: Series,
    friction_cone: Series,
    f_d_signal: String,
    lambda_d_signal: String,
}

impl FingerView {
    fn new(finger: &handsim_schemas::FingerDescription, joint_offset: usize, color: [u8; 3]) -> Self {
        let name = &finger.name;
        let desired = lighten(color);
        Self {
            name: name.clone(),
            joint_offset,
            dof: finger.dof as usize,
            tip_radius_m: finger.tip_radius_m,
            handedness: None,
            color,
            links: format!("scene/fingers/{name}/links").into(),
            joints: format!("scene/fingers/{name}/joints").into(),
            tip: format!("scene/fingers/{name}/tip").into(),
            normal_force: format!("scene/contacts/{name}/normal_force").into(),
            tangential_force: format!("scene/contacts/{name}/tangential_force").into(),
            f: Series::new(format!("series/force/{name}/f"), format!("f {name} [N]"), color, 2.0),
            f_d: Series::new(
                format!("series/force/{name}/f_d"),
                format!("f_d {name} [N]"),
                desired,
                1.0,
            ),
            lambda: Series::new(
                format!("series/tangential/{name}/lambda"),
                format!("λ {name} [N]"),
                color,
                2.0,
            ),
            lambda_d: Series::new(
                format!("series/tangential/{name}/lambda_d"),
                format!("λ_d {name} [N]"),
                desired,
                1.0,
            ),
            alpha: Series::new(format!("series/alpha/{name}"), format!("α {name} [rad]"), color, 2.0),
            friction_cone: Series::new(
                format!("series/friction_cone/{name}"),
                format!("|λ|/(μf) {name}"),
                color,
                2.0,
            ),
            f_d_signal: format!("f_d_{name}_n"),
            lambda_d_signal: format!("lambda_d_{name}_n"),
        }
    }
}

/// One time series; its `SeriesLines` style is logged (static) with its first value, so that a
/// series that never gets a value does not appear at all.
struct Series {
    path: EntityPath,
    label: String,
    color: [u8; 3],
    width_ui: f32,
    styled: bool,
}

impl Series {
    fn new(path: impl Into<String>, label: impl Into<String>, color: [u8; 3], width_ui: f32) -> Self {
        Self {
            path: path.into().into(),
            label: label.into(),
            color,
            width_ui,
            styled: false,
        }
    }

    fn log(&mut self, rec: &RecordingStream, value: f64) -> Result<(), ViewerError> {
        if !value.is_finite() {
            return Ok(());
        }
        if !self.styled {
            let style = SeriesLines::new()
                .with_names([self.label.as_str()])
                .with_colors([rgb(self.color)])
                .with_widths([self.width_ui]);
            rec.log_static(self.path.clone(), &style)
                .map_err(|source| log_error(&self.path, source))?;
            self.styled = true;
        }
        log(rec, &self.path, &Scalars::single(value))
    }
}

/// The object's outline in its own frame, and its entity paths.
struct ObjectOutline {
    strips_in_object_m: Vec<Vec<[f64; 2]>>,
    mark_length_m: f64,
    outline: EntityPath,
    mark: EntityPath,
}

impl ObjectOutline {
    fn new(geometry: &ObjectGeometry, face_half_length_m: f64) -> Self {
        let mut strips_in_object_m: Vec<Vec<[f64; 2]>> = geometry
            .radius_m
            .map(|r| {
                (0..=CIRCLE_SEGMENTS)
                    .map(|i| scale(r, angle_dir(2.0 * PI * i as f64 / CIRCLE_SEGMENTS as f64)))
                    .collect()
            })
            .into_iter()
            .collect();
        for face in &geometry.faces {
            let [nx, ny] = face.normal_in_object;
            let norm = nx.hypot(ny);
            if norm == 0.0 {
                continue;
            }
            let n = [nx / norm, ny / norm];
            let foot = scale(face.offset_m, n);
            let along = scale(face_half_length_m, [-n[1], n[0]]);
            strips_in_object_m.push(vec![add(foot, scale(-1.0, along)), add(foot, along)]);
        }
        Self {
            strips_in_object_m,
            mark_length_m: geometry.radius_m.unwrap_or(face_half_length_m),
            outline: "scene/object".into(),
            mark: "scene/object/mark".into(),
        }
    }
}

/// Handedness `s` of a finger (link `j` points along `β0 + s·(q_1 + … + q_j)`) from one state:
/// the angle from link `j−1` to link `j` is `s·q_j`. `chain` is the joints then the tip centre;
/// `q` the finger's joint angles. Uses the distal joint farthest from zero; `None` when all are
/// near zero (or beyond ±π), or when the geometry does not match `q`.
fn infer_handedness(chain: &[[f64; 2]], q: &[f64]) -> Option<f64> {
    if chain.len() != q.len() + 1 {
        return None;
    }
    let link_angle = |j: usize| (chain[j + 1][1] - chain[j][1]).atan2(chain[j + 1][0] - chain[j][0]);
    let j = (1..q.len()).max_by(|&a, &b| q[a].abs().total_cmp(&q[b].abs()))?;
    if !(HANDEDNESS_MIN_JOINT_RAD..PI - HANDEDNESS_MIN_JOINT_RAD).contains(&q[j].abs()) {
        return None;
    }
    let relative = wrap_angle(link_angle(j) - link_angle(j - 1));
    ((relative.abs() - q[j].abs()).abs() < HANDEDNESS_TOLERANCE_RAD).then_some((relative * q[j]).signum())
}

fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Steps per logged step: the smallest stride that keeps the rate at or below `scene_rate_hz`.
fn stride_steps(control_period_ns: u64, scene_rate_hz: f64) -> u64 {
    let steps_per_frame = 1e9 / (scene_rate_hz * control_period_ns as f64);
    // The relative slack keeps an exact ratio that rounding pushed above an integer
    // (10.000000000000002) from being rounded up.
    (steps_per_frame * (1.0 - 1e-12)).ceil().max(1.0) as u64
}

/// The live viewer's URL (and port, for spawning), with the viewer spawned if asked.
fn live_viewer_uri(sinks: &ViewerSinks) -> Result<Option<re_uri::ProxyUri>, ViewerError> {
    let url = match (&sinks.connect_url, sinks.spawn_viewer) {
        (Some(url), _) => url.as_str(),
        (None, true) => DEFAULT_VIEWER_URL,
        (None, false) => return Ok(None),
    };
    let invalid = |reason: String| ViewerError::InvalidUrl {
        url: url.to_owned(),
        reason,
    };
    let uri = match url.parse::<re_uri::RedapUri>() {
        Ok(re_uri::RedapUri::Proxy(uri)) => uri,
        Ok(other) => return Err(invalid(format!("{other} is not a viewer's /proxy endpoint"))),
        Err(err) => return Err(invalid(err.to_string())),
    };
    if sinks.spawn_viewer {
        let port = uri.origin.port;
        let options = rerun::SpawnOptions {
            port,
            ..Default::default()
        };
        // Not `wait_for_bind`: in debug builds Rerun panics when the viewer is late.
        let spawned = rerun::spawn(&options).map_err(|source| ViewerError::Spawn { port, source })?;
        let address = std::net::SocketAddr::from(([127, 0, 0, 1], spawned.port));
        let deadline = Instant::now() + SPAWN_BIND_WAIT;
        while std::net::TcpStream::connect_timeout(&address, Duration::from_millis(200)).is_err()
            && Instant::now() < deadline
        {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    Ok(Some(uri))
}

/// The sink half of the live link: hands messages to the forwarding thread, never waits.
struct LiveSink {
    queue: mpsc::SyncSender<LogMsg>,
    dropped: Arc<AtomicU64>,
}

/// The [`RunViewer`] half of the live link.
struct LiveLink {
    dropped: Arc<AtomicU64>,
    /// Signalled by the forwarder once the viewer is flushed (or gave up) after the queue closed.
    done: mpsc::Receiver<()>,
}

impl LiveSink {
    fn start(uri: re_uri::ProxyUri) -> Result<(Self, LiveLink), ViewerError> {
        let (queue, messages) = mpsc::sync_channel(LIVE_QUEUE_MESSAGES);
        let (done_tx, done) = mpsc::sync_channel(1);
        let dropped = Arc::new(AtomicU64::new(0));
        let forwarder_dropped = dropped.clone();
        spawn_named("rerun-live", move || {
            forward_to_viewer(messages, GrpcSink::new(uri), &forwarder_dropped);
            done_tx.send(()).ok();
        })?;
        Ok((
            Self {
                queue,
                dropped: dropped.clone(),
            },
            LiveLink { dropped, done },
        ))
    }
}

impl LogSink for LiveSink {
    fn send(&self, msg: LogMsg) {
        if self.queue.try_send(msg).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Lossy by design: there is nothing to wait for here ([`RunViewer::finish`] gives the
    /// forwarder what is left of its timeout).
    fn flush_blocking(&self, _timeout: Duration) -> Result<(), SinkFlushError> {
        Ok(())
    }
}

/// Feeds the viewer until the queue closes, then drops the gRPC sink, which flushes it (blocks
/// until sent, or ≈ 5 s after its start if it never connected).
fn forward_to_viewer(messages: mpsc::Receiver<LogMsg>, viewer: GrpcSink, dropped: &AtomicU64) {
    let mut sent_unconnected = 0;
    for msg in messages {
        if matches!(viewer.status(), GrpcSinkConnectionState::Connecting { .. }) {
            if sent_unconnected == UNCONNECTED_MESSAGES {
                dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            sent_unconnected += 1;
        }
        viewer.send(msg);
    }
}

fn spawn_named(name: &'static str, f: impl FnOnce() + Send + 'static) -> Result<(), ViewerError> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .map(drop)
        .map_err(|source| ViewerError::Thread { name, source })
}

fn blueprint() -> Blueprint {
    layout(
        Spatial2DView::new("Scene (y up)").with_origin("scene").into(),
        &[
            ("Normal force f vs f_d [N]", "series/force"),
            ("Tangential force λ vs λ_d [N]", "series/tangential"),
            ("α [rad]", "series/alpha"),
            ("Object angle θ, θ̂, Δθ̄ (clockwise) [rad]", "series/object"),
            ("Energy [J]", "series/energy"),
            ("Constraint residuals", "series/residuals"),
            ("Friction-cone ratio |λ|/(μf)", "series/friction_cone"),
            ("Lockstep round trip [µs]", "series/lockstep"),
        ],
    )
}

/// The scene view and the events on the left, a two-column grid of time series (title,
/// entity origin) on the right, on the `sim_time` timeline.
fn layout(scene: ContainerLike, series: &[(&str, &str)]) -> Blueprint {
    let plots = Grid::new(
        series
            .iter()
            .map(|&(name, origin)| ContainerLike::from(TimeSeriesView::new(name).with_origin(origin))),
    )
    .with_grid_columns(2);
    let left =
        Vertical::new([scene, TextLogView::new("Events").with_origin("events").into()]).with_row_shares([3.0, 1.0]);
    Blueprint::new(Horizontal::new([left.into(), plots.into()]).with_column_shares([2.0, 3.0]))
        .with_time_panel(TimePanel::new().with_timeline(TIMELINE_SIM_TIME))
}

enum EventTime {
    Ns(u64),
    Step(u64),
}

fn event_time_and_level(event: &Event) -> (EventTime, &'static str) {
    use EventTime::{Ns, Step};
    match event {
        Event::ContactLost { time_ns, .. }
        | Event::ContactPulling { time_ns, .. }
        | Event::LinkInsideObject { time_ns, .. } => (Ns(*time_ns), TextLogLevel::WARN),
        Event::ContactRegained { time_ns, .. }
        | Event::ContactPushing { time_ns, .. }
        | Event::LinkClear { time_ns, .. } => (Ns(*time_ns), TextLogLevel::INFO),
        Event::SwapRefused { k, .. }
        | Event::DeadlineMissed { k, .. }
        | Event::CommandRejected { k, .. }
        | Event::RunPaused { k, .. } => (Step(*k), TextLogLevel::WARN),
        Event::ControllerJoined { k, .. }
        | Event::ControllerLeft { k, .. }
        | Event::ControllerActivated { k, .. }
        | Event::RunResumed { k, .. } => (Step(*k), TextLogLevel::INFO),
        Event::RunFinished { k, reason } => {
            let level = match reason {
                FinishReason::Completed => TextLogLevel::INFO,
                FinishReason::Aborted { .. } | FinishReason::PlantError { .. } => TextLogLevel::ERROR,
            };
            (Step(*k), level)
        }
    }
}

fn signal(gt: &GroundTruth, name: &str) -> Option<f64> {
    gt.signals.iter().find(|(n, _)| n == name).map(|&(_, v)| v)
}

fn log(rec: &RecordingStream, path: &EntityPath, archetype: &impl AsComponents) -> Result<(), ViewerError> {
    rec.log(path.clone(), archetype)
        .map_err(|source| log_error(path, source))
}

fn log_error(path: &EntityPath, source: RecordingStreamError) -> ViewerError {
    ViewerError::Log {
        entity_path: path.to_string(),
        source,
    }
}

fn strips<S: IntoIterator<Item = [f32; 2]>>(strips: impl IntoIterator<Item = S>, color: [u8; 3]) -> LineStrips2D {
    LineStrips2D::new(strips.into_iter().map(|s| s.into_iter().collect::<Vec<_>>()))
        .with_radii([Radius::new_ui_points(LINE_RADIUS_UI)])
        .with_colors([rgb(color)])
}

/// World metres ⇒ the 2-D view's coordinates (`y` down on screen, so negated).
fn view(p: [f64; 2]) -> [f32; 2] {
    [p[0] as f32, -p[1] as f32]
}

fn rgb([r, g, b]: [u8; 3]) -> Color {
    Color::from_rgb(r, g, b)
}

/// Halfway to white: the colour of a desired value beside its measured one.
fn lighten(color: [u8; 3]) -> [u8; 3] {
    color.map(|c| c / 2 + 128)
}

fn add(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] + b[0], a[1] + b[1]]
}

fn scale(s: f64, v: [f64; 2]) -> [f64; 2] {
    [s * v[0], s * v[1]]
}

fn angle_dir(a: f64) -> [f64; 2] {
    [a.cos(), a.sin()]
}

fn rotate(angle_rad: f64, [x, y]: [f64; 2]) -> [f64; 2] {
    let (s, c) = angle_rad.sin_cos();
    [c * x - s * y, s * x + c * y]
}
