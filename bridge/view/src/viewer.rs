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
//! | `scene/contacts/<name>/mode` | `Points2D` | the tip's contact point, coloured and labelled by its tangential mode: green `stick`, orange `slip`, grey `off` |
//! | `scene/contacts/<name>/normal_force` | `Arrows2D` | `f·n` at the contact point: force of the tip on the object, `n` from the tip into the object; dark green while sticking, dark orange while slipping; empty while not in contact |
//! | `scene/contacts/<name>/tangential_force` | `Arrows2D` | `λ·t`, `t = s·n⊥` (`s`: the finger's handedness, inferred from the link angles, see below); light green while sticking, light orange while slipping; empty while not in contact or while `s` is unknown |
//! | `scene/link_contacts/<name>/<j>` | `Points2D` | the contact point of link `j` (0 = proximal) of the finger with the object, labelled `<name> link <j>`: a larger marker, teal while sticking, crimson while slipping |
//! | `scene/link_contacts/<name>/<j>/normal_force` | `Arrows2D` | that contact's `f·n` (dark teal / dark crimson) |
//! | `scene/link_contacts/<name>/<j>/tangential_force` | `Arrows2D` | that contact's `λ·t` (light teal / orange-red) |
//! | `scene/theta_hat` | `LineStrips2D` | paper 000's estimated angle line: first finger's tip centre → second finger's tip centre (`θ̂ = atan((y1 − y2)/(x2 − x1))` is its clockwise angle) |
//!
//! A link contact's entities exist from the first logged step where the link touches the object;
//! they are cleared (`Clear`, recursive, on `scene/link_contacts/<name>/<j>`) at the first logged
//! step where it no longer does, so only contacts in contact are drawn.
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
//! | `series/friction_cone/<name>` | contact `friction_cone_ratio` (`|λ|/(μs·f)`) |
//! | `series/contact_mode/<name>` | the tip contact's mode: 0 off, 1 stick, 2 slip |
//! | `series/slip_velocity/<name>` | contact `slip_velocity_m_per_s` [m/s] |
//! | `series/contact_mode/<name>/link_<j>` | link `j`'s contact mode (0, 1, 2), from its first contact on |
//! | `series/slip_velocity/<name>/link_<j>` | link `j`'s `slip_velocity_m_per_s` [m/s], while in contact |
//! | `series/friction_cone/<name>/link_<j>` | link `j`'s `friction_cone_ratio`, while in contact |
//! | `series/object/theta_cw` | `−object.angle_rad` [rad]: the papers' clockwise `θ` |
//! | `series/object/theta_hat_cw` | signal `theta_hat_rad` [rad]: the estimate from the tips (clockwise by construction) |
//! | `series/orientation_error/delta_theta_bar_cw` | signal `delta_theta_bar_rad` [rad] (`θ̂ − θ_d`, clockwise): a panel of its own, since with `θ_d = 0` it equals `θ̂` |
//! | `series/energy/{kinetic,gravity,elastic,total}` | `energy.*_j` [J] |
//! | `series/energy/contact_friction` | `energy.contact_friction_j` [J]: work taken by sliding friction at the contacts |
//! | `series/residuals/position` | `log10(max(residuals.position_max_m, 1e−20))` [log10 m] |
//! | `series/residuals/velocity` | the same of `residuals.velocity_max_m_per_s` [log10 m/s] |
//! | `series/residuals/no_slip` | the same of `residuals.no_slip_max_m_per_s` [log10 m/s] |
//! | `series/lockstep/round_trip_us` | lockstep round trip [µs] (max over the decimation window) |
//!
//! Non-finite values (e.g. an infinite friction-cone ratio) are not logged. Residuals are
//! logged as `log10` ([`log10_residual`]): Rerun 0.36's plots have no logarithmic axis, and on a
//! linear one round-off (1e−16) is invisible beside the first spike; an exact zero is drawn at
//! [`RESIDUAL_FLOOR_LOG10`].
//!
//! Labels (series names, view titles, point labels, event texts) are plain text without
//! combining characters, which the viewer drops (`θ̂` would show as `θ`): the estimate is
//! "θ estimated", `θ̂ − θ_d` is "θ estimated − θ_d".
//!
//! Events: `events` (`TextLog`, one sentence per event with its time and units, see
//! [`events`]; level `WARN` for faults, `ERROR` for an abnormal end; rejected commands at most
//! one row per reason and view frame, with the count of those left out).
//! [`RunViewer::log_ground_truth`] does not log [`GroundTruth::events`]: plant events are also
//! published on the event topic, and are logged once, by [`RunViewer::log_event`].
//!
//! # Blueprint
//!
//! The scene beside a grid of time-series views, the events below them across the width, on
//! the `sim_time` timeline. A time-series view (one per `series/<group>`, or per finger where a
//! group's series would crowd one legend) is in the blueprint only while some series under its
//! origin has data: the blueprint sent with the recording holds the views every ground truth
//! fills; after each logged step (and at [`RunViewer::finish`]) it is sent again, activated, when
//! the views with data changed (typically once, when the law's signals and the round trips
//! arrive; a replay has no round trips, so no lockstep view). A series never loses its data, so
//! after the first logged step views are only added: a run sends at most two blueprints more
//! than it has views that come late; the last one sent is the one the viewer shows.
//!
//! A 3-D plant's run ([`Space::Spatial`]) has a 3-D scene and series of its own, logged from
//! [`SpatialGroundTruth`] by [`RunViewer::log_spatial_ground_truth`]: see [`spatial`]; events
//! and round trips are as above.

pub mod events;
mod planar;
pub mod spatial;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use handsim_schemas::{keys, Description, Event, FinishReason, GroundTruth, RejectReason, Space, SpatialGroundTruth};
use handsim_wire::codec::decode;
use handsim_wire::Stamp;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, ContainerLike, Grid, Horizontal, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_uri;
use rerun::log::{ChunkBatcherConfig, LogMsg};
use rerun::sink::{FileSink, FileSinkOptions, GrpcSink, GrpcSinkConnectionState, LogSink, SinkFlushError};
use rerun::{
    AsComponents, Color, EntityPath, RecordingStream, RecordingStreamBuilder, RecordingStreamError, Scalars,
    SeriesLines, TextLog, TextLogLevel,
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
/// The components of one vector (or the series of one group) in one panel: distinct hues.
const COMPONENT_COLORS: [[u8; 3]; 5] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
];
const OBJECT_COLOR: [u8; 3] = [90, 90, 90];
/// What an exact zero residual is drawn at, in log10 units (round-off is about −16).
pub const RESIDUAL_FLOOR_LOG10: f64 = -20.0;
/// Panels per row of the series grid: two while they fit, three for the larger sets.
const GRID_COLUMNS_FEW: u32 = 2;
const GRID_COLUMNS_MANY: u32 = 3;
const GRID_FEW_PANELS: usize = 6;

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
    #[error("an undecodable {suffix} message: {detail}")]
    Undecodable { suffix: &'static str, detail: String },
    #[error("the viewer thread panicked")]
    ThreadDied,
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
    events: EntityPath,
    round_trip: Series,
    /// Largest round trip since the last logged one.
    round_trip_window_ns: Option<u64>,
    /// The plant kind's scene, chosen from the description's space.
    scene: Box<dyn Scene>,
    /// The key suffix of the plant's ground truth.
    ground_truth_suffix: &'static str,
    /// Per rejection reason: the view frame (`k / stride_steps`) of its last row, and the
    /// rejections of that reason not logged since.
    rejections: HashMap<std::mem::Discriminant<RejectReason>, (u64, u64)>,
    /// The origins of the time-series views of the blueprint last sent.
    shown_panels: Vec<String>,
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
        let mut scene = scene_for(description);
        let expected: Vec<Panel> = scene.panels().into_iter().filter(|p| p.every_step).collect();
        let shown_panels = expected.iter().map(|p| p.origin.clone()).collect();
        let mut builder = RecordingStreamBuilder::new(application_id)
            .recording_name(options.recording_name.as_str())
            // The .rrd is a run output: the `RERUN=off` environment switch must not drop it.
            .enabled(true)
            .with_blueprint(blueprint(scene.as_ref(), &expected));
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
        scene.start(&rec)?;

        Ok(Self {
            rec,
            rrd: sinks.rrd.clone(),
            live,
            control_period_ns: description.control_period_ns,
            stride_steps: stride_steps(description.control_period_ns, options.scene_rate_hz),
            force_arrow_m_per_n: options.force_arrow_m_per_n,
            events: "events".into(),
            round_trip: Series::new(
                LOCKSTEP_ORIGIN.to_string() + "/round_trip_us",
                "plant to controller and back, largest in the window [µs]",
                FINGER_COLORS[0],
                1.5,
            ),
            round_trip_window_ns: None,
            scene,
            ground_truth_suffix: keys::ground_truth_suffix(description.space),
            rejections: HashMap::new(),
            shown_panels,
        })
    }

    /// The key suffix (after `handsim/<s>/`) of the ground truths this view draws.
    pub fn ground_truth_suffix(&self) -> &'static str {
        self.ground_truth_suffix
    }

    /// A ground truth as it crossed the bus ⇒ scene and series, decoded as the plant's kind
    /// (the scene chosen from the description); `Ok(false)`: not a wanted step.
    pub fn log_ground_truth_bytes(&mut self, payload: &[u8]) -> Result<bool, ViewerError> {
        let k = decode::<Stamp>(payload).ok().and_then(|s| s.k);
        if !k.is_some_and(|k| self.wants(k)) {
            return Ok(false);
        }
        let time_ns = decode::<Stamp>(payload)
            .ok()
            .and_then(|s| s.time_ns)
            .unwrap_or_default();
        self.set_time(k.unwrap_or_default(), time_ns);
        self.scene.log(&self.rec, payload, self.force_arrow_m_per_n)?;
        self.refresh_blueprint()?;
        Ok(true)
    }

    /// Whether step `k` is logged: `k` is a multiple of [`Self::stride_steps`] (so `k = 0` is).
    pub fn wants(&self, k: u64) -> bool {
        k.is_multiple_of(self.stride_steps)
    }

    /// Steps between two logged ones (≥ 1), from the control period and `scene_rate_hz`.
    pub fn stride_steps(&self) -> u64 {
        self.stride_steps
    }

    /// A planar ground truth ⇒ [`Self::log_ground_truth_bytes`] (steps that are not
    /// [wanted](Self::wants) are ignored, so a caller may pass every step).
    pub fn log_ground_truth(&mut self, gt: &GroundTruth) -> Result<(), ViewerError> {
        self.log_ground_truth_bytes(&encode_truth(gt)?).map(drop)
    }

    /// A 3-D ground truth ⇒ [`Self::log_ground_truth_bytes`].
    pub fn log_spatial_ground_truth(&mut self, gt: &SpatialGroundTruth) -> Result<(), ViewerError> {
        self.log_ground_truth_bytes(&encode_truth(gt)?).map(drop)
    }

    /// One event as a `TextLog` row at its own step/time. Rejected commands are logged at
    /// most once per reason and view frame, with the count of those left out since: a flood
    /// of bad commands must not grow the view (Rerun keeps an index of every row until the end).
    pub fn log_event(&mut self, event: &Event) -> Result<(), ViewerError> {
        let (at, level) = event_time_and_level(event);
        let (k, time_ns) = match at {
            EventTime::Ns(time_ns) => (time_ns / self.control_period_ns, time_ns),
            EventTime::Step(k) => (k, k.saturating_mul(self.control_period_ns)),
        };
        let mut text = events::sentence(event, time_ns as f64 / 1e9);
        if let Event::CommandRejected { reason, .. } = event {
            let frame = k / self.stride_steps;
            let reason = std::mem::discriminant(reason);
            match self.rejections.get_mut(&reason) {
                Some((last_frame, left_out)) if *last_frame == frame => {
                    *left_out += 1;
                    return Ok(());
                }
                Some((last_frame, left_out)) => {
                    if *left_out > 0 {
                        text += &format!(" (and {left_out} more for this reason before it)");
                    }
                    (*last_frame, *left_out) = (frame, 0);
                }
                None => {
                    self.rejections.insert(reason, (frame, 0));
                }
            }
        }
        self.set_time(k, time_ns);
        log(&self.rec, &self.events, &TextLog::new(text).with_level(level))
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
    pub fn finish(mut self, timeout: Duration) -> Result<FinishReport, ViewerError> {
        let deadline = Instant::now() + timeout;
        // The views with data are final now (e.g. a run shorter than one view frame).
        self.refresh_blueprint()?;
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

    /// Sends the blueprint again, activated, when the time-series views with data are no longer
    /// those of the blueprint last sent (see the module doc, Blueprint).
    fn refresh_blueprint(&mut self) -> Result<(), ViewerError> {
        let series: Vec<&Series> = self
            .scene
            .series()
            .into_iter()
            .chain([&self.round_trip])
            .filter(|s| s.has_data())
            .collect();
        let candidates = self.scene.panels().into_iter().chain([lockstep_panel()]);
        let with_data: Vec<Panel> = candidates
            .filter(|panel| {
                let origin = EntityPath::from(panel.origin.as_str());
                series.iter().any(|s| s.path.starts_with(&origin))
            })
            .collect();
        if with_data.iter().map(|p| &p.origin).eq(self.shown_panels.iter()) {
            return Ok(());
        }
        let activation = BlueprintActivation {
            make_active: true,
            make_default: true,
        };
        blueprint(self.scene.as_ref(), &with_data)
            .send(&self.rec, activation)
            .map_err(|source| log_error(&EntityPath::from("blueprint"), source))?;
        self.shown_panels = with_data.into_iter().map(|p| p.origin).collect();
        Ok(())
    }

    fn set_time(&self, k: u64, time_ns: u64) {
        self.rec
            .set_time_sequence(TIMELINE_STEP, i64::try_from(k).unwrap_or(i64::MAX));
        self.rec.set_time(TIMELINE_SIM_TIME, Duration::from_nanos(time_ns));
    }
}

/// A plant kind's scene: its entities and series, drawn from its ground-truth messages, and
/// its views.
trait Scene: Send {
    /// One ground truth as it crossed the bus ⇒ entities and series, at the time already set.
    fn log(&mut self, rec: &RecordingStream, payload: &[u8], force_arrow_m_per_n: f64) -> Result<(), ViewerError>;
    /// What is logged once, before the first ground truth (static).
    fn start(&mut self, rec: &RecordingStream) -> Result<(), ViewerError>;
    /// The view of the scene (2-D or 3-D), for a new blueprint.
    fn view(&self) -> ContainerLike;
    /// Every time-series view the scene's series can fill, in layout order.
    fn panels(&self) -> Vec<Panel>;
    /// Every series the scene has made so far.
    fn series(&self) -> Vec<&Series>;
}

/// One time-series view of the blueprint.
struct Panel {
    title: String,
    /// The entity subtree it shows.
    origin: String,
    /// Filled by every ground truth (not by the law's signals): in the first blueprint.
    every_step: bool,
}

impl Panel {
    fn new(title: impl Into<String>, origin: impl Into<String>, every_step: bool) -> Self {
        Self {
            title: title.into(),
            origin: origin.into(),
            every_step,
        }
    }
}

const LOCKSTEP_ORIGIN: &str = "series/lockstep";

fn lockstep_panel() -> Panel {
    Panel::new("Lockstep round trip [µs]", LOCKSTEP_ORIGIN, false)
}

/// The scene of the plant `description` describes: the one place the viewer picks a plant
/// kind.
fn scene_for(description: &Description) -> Box<dyn Scene> {
    match description.space {
        Space::Planar => Box::new(planar::PlanarScene::new(description)),
        Space::Spatial => Box::new(spatial::SpatialScene::new(description)),
    }
}

/// A ground truth's bytes ⇒ the scene's message.
fn decode_truth<T: serde::de::DeserializeOwned>(payload: &[u8]) -> Result<T, ViewerError> {
    decode(payload).map_err(|detail| ViewerError::Undecodable {
        suffix: "ground truth",
        detail,
    })
}

/// A ground truth ⇒ the bytes it crosses the bus as.
fn encode_truth<T: serde::Serialize>(gt: &T) -> Result<Vec<u8>, ViewerError> {
    handsim_wire::codec::encode(gt).map_err(|e| ViewerError::Undecodable {
        suffix: "ground truth",
        detail: e.to_string(),
    })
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

    /// Whether a value was logged (its entity exists).
    fn has_data(&self) -> bool {
        self.styled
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

/// The scene's view beside a grid of the time-series `panels`, the events below across the
/// width (their sentences need it), on the `sim_time` timeline.
fn blueprint(scene: &dyn Scene, panels: &[Panel]) -> Blueprint {
    let columns = if panels.len() <= GRID_FEW_PANELS {
        GRID_COLUMNS_FEW
    } else {
        GRID_COLUMNS_MANY
    };
    let plots = Grid::new(
        panels
            .iter()
            .map(|p| ContainerLike::from(TimeSeriesView::new(p.title.as_str()).with_origin(p.origin.as_str()))),
    )
    .with_grid_columns(columns);
    let top = Horizontal::new([scene.view(), plots.into()]).with_column_shares([2.0, 3.0]);
    let events = TextLogView::new("Events").with_origin("events");
    Blueprint::new(Vertical::new([top.into(), events.into()]).with_row_shares([4.0, 1.0]))
        .with_time_panel(TimePanel::new().with_timeline(TIMELINE_SIM_TIME))
}

/// A residual as the log10 series shows it: `log10(|r|)`, an exact zero at
/// [`RESIDUAL_FLOOR_LOG10`].
/// (A NaN stays NaN, so it is not logged rather than drawn as zero.)
pub fn log10_residual(residual: f64) -> f64 {
    if residual.is_nan() {
        return residual;
    }
    residual.abs().log10().max(RESIDUAL_FLOOR_LOG10)
}

/// Halfway to white: the colour of a desired or predicted value beside its measured one.
fn lighten(color: [u8; 3]) -> [u8; 3] {
    color.map(|c| c / 2 + 128)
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
        | Event::LinkInsideObject { time_ns, .. }
        | Event::SlipStarted { time_ns, .. }
        | Event::LinkContactStarted { time_ns, .. } => (Ns(*time_ns), TextLogLevel::WARN),
        Event::ContactRegained { time_ns, .. }
        | Event::ContactPushing { time_ns, .. }
        | Event::LinkClear { time_ns, .. }
        | Event::SlipStopped { time_ns, .. }
        | Event::LinkContactEnded { time_ns, .. } => (Ns(*time_ns), TextLogLevel::INFO),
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

fn rgb([r, g, b]: [u8; 3]) -> Color {
    Color::from_rgb(r, g, b)
}
