//! What the bus recorder of a plant or an attached recorder writes: the MCAP log
//! (`handsim-log`) and the Rerun view (`handsim-view`, left out of a headless build), as the
//! [`Sinks`] the bus crate feeds.

use std::path::{Path, PathBuf};

use handsim_bus::services::Sinks;
use handsim_log::{LogHeader, LogWriter};
use handsim_run::output::{MCAP_FILE, RRD_FILE};
use handsim_schemas::Description;
use handsim_wire::{MessageSink, SinkError};

/// Runs longer than this write their .rrd without the footer manifest, which Rerun keeps in
/// memory until the end (≈ 14 MB at this length, 70 MB per million steps).
pub const RRD_FOOTER_MAX_STEPS: u64 = 200_000;

/// Where a recorder writes, and what the view shows.
#[derive(Debug, Clone, Default)]
pub struct Plan {
    /// The MCAP log, with this header (its control period is the description's).
    pub mcap: Option<(PathBuf, LogHeader)>,
    /// The .rrd file.
    pub rrd: Option<PathBuf>,
    /// Stream to the Rerun viewer at this URL.
    pub connect_url: Option<String>,
    /// Spawn a Rerun viewer and stream to it.
    pub spawn_viewer: bool,
    /// Simulated-time rate of the view.
    pub view_rate_hz: f64,
    /// The recording's name (empty: the scenario's, as the plant describes it).
    #[cfg_attr(not(feature = "view"), allow(dead_code))] // read by the view only
    pub recording_name: String,
    /// Close the .rrd with its footer manifest.
    #[cfg_attr(not(feature = "view"), allow(dead_code))]
    pub rrd_footer: bool,
}

impl Plan {
    /// A plant run's files in `out_dir` (`record`: run.mcap and run.rrd).
    pub fn in_dir(out_dir: &Path, record: bool, header: LogHeader, steps: u64) -> Self {
        Self {
            mcap: record.then(|| (out_dir.join(MCAP_FILE), header.clone())),
            // A headless build writes the log only.
            rrd: (record && cfg!(feature = "view")).then(|| out_dir.join(RRD_FILE)),
            recording_name: header.scenario_name,
            rrd_footer: steps <= RRD_FOOTER_MAX_STEPS,
            ..Self::default()
        }
    }

    fn wants_view(&self) -> bool {
        self.rrd.is_some() || self.connect_url.is_some() || self.spawn_viewer
    }

    /// The plan's sinks, once the plant's `description` is known.
    pub fn sinks(&self, description: &Description) -> Result<Sinks, SinkError> {
        let mut sinks: Vec<Box<dyn MessageSink>> = Vec::new();
        if let Some((path, header)) = &self.mcap {
            let header = LogHeader {
                control_period_ns: description.control_period_ns,
                ..header.clone()
            };
            sinks.push(Box::new(LogWriter::create(path, &header)?));
        }
        if self.wants_view() {
            sinks.push(self.view(description)?);
        }
        Ok(Sinks {
            sinks,
            mcap: self.mcap.as_ref().map(|(path, _)| path.clone()),
            rrd: self.rrd.clone(),
        })
    }

    #[cfg(feature = "view")]
    fn view(&self, description: &Description) -> Result<Box<dyn MessageSink>, SinkError> {
        let sinks = handsim_view::ViewerSinks {
            rrd: self.rrd.clone(),
            connect_url: self.connect_url.clone(),
            spawn_viewer: self.spawn_viewer,
        };
        let mut options = crate::args::view_options(self.view_rate_hz);
        options.recording_name = if self.recording_name.is_empty() {
            description.scenario.clone()
        } else {
            self.recording_name.clone()
        };
        options.rrd_footer = self.rrd_footer;
        Ok(Box::new(handsim_view::ViewerFeed::start(
            description,
            &sinks,
            &options,
        )?))
    }

    /// A headless build records the log only: a view asked for explicitly is an error, the
    /// default .rrd is left out.
    #[cfg(not(feature = "view"))]
    fn view(&self, _: &Description) -> Result<Box<dyn MessageSink>, SinkError> {
        Err(NO_VIEW.into())
    }
}

/// What a headless build says when asked for a view.
#[cfg(not(feature = "view"))]
pub const NO_VIEW: &str =
    "this handsim is a headless build (without the feature `view`): no Rerun view, no plots; build it with default features";
