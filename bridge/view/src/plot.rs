//! `handsim plot`: figures of a run (PNG or SVG), laid out like the papers' figures (paper 000
//! §4, Figs. 6–14: force errors `f_i − f_d,i` and `λ_i − λ_d,i`, internal angles `α_i`, object
//! coordinates, `θ` against `θ̂`, `Δθ̄`; paper 001 Fig. 4 for raw `f` and `λ`), from the run's
//! recorded ground truths; and the tip contacts' Coulomb friction, `slip.png`: the slip velocity
//! and the friction-cone ratio `|λ|/(μs·f)` of each tip contact over time, the cone's limit 1
//! dashed, the intervals where a contact slips shaded in its colour, gaps where it is off.
//! Labels write `θ̂` as `θ_hat` and `Δθ̄` as `Δθ_bar`: plotters' `ab_glyph` text drops glyph
//! bearings, so combining accents land beside their letter.
//!
//! A figure is a table of panels stacked over one shared time axis; a panel is a list of series,
//! each one value per ground truth, absent where a step lacks it (no object, no such signal).
//! A figure whose series are all absent is not written (no object: no `object.png`; no
//! contacts: no `slip.png`).
//!
//! Contacts are the fingertips' (`ContactTruth::link` = `nil`); link contacts are not plotted.
//!
//! - **Angles**: one convention per figure, stated on the axis: the papers' clockwise `θ`
//!   (`θ (clockwise, paper)`), the laws' `θ̂` and `Δθ̄` as they are, the plant's
//!   counter-clockwise `angle_rad` negated.
//! - **Non-finite samples** (an infinite friction-cone ratio, a NaN signal) are skipped: the line
//!   joins the finite samples around them, and they never reach the axis ranges. A series with
//!   no finite sample at all is an error ([`PlotError::NoFiniteSample`]), raised before any file
//!   is written.
//! - **Long runs**: a series of up to `ENVELOPE_COLUMNS` samples is a line through every sample;
//!   a longer one is its envelope over as many columns of the time axis (about a pixel each):
//!   per column the band from its smallest to its largest sample, filled, with both edges drawn.
//!   Every sample lies in its column's band, so spikes (impacts, contact loss) stay, and there
//!   are no zigzags between thinned points to band the curve. A series with gaps (`slip.png`,
//!   where a contact is off) is enveloped run by run on the same columns.
//! - **Overlaps**: a panel's first series is drawn first and widest, the others narrower on top,
//!   every second one dashed, so a curve under another (left force under right, elastic energy
//!   under total) shows beside it or between its dashes.
//! - **Round-off**: the slip-velocity axis spans at least ±1 mm/s, so that a sticking contact's
//!   ~1e-13 m/s stays a flat line at 0; ticks finer than 1e-6 are written `1.5e-9`.
//! - **Text** uses DejaVu Sans embedded from `assets/` (licence beside it) through plotters'
//!   `ab_glyph` renderer: no system font discovery, so figures render alike on every machine.
//!   SVG figures keep text as `<text>` (family `sans-serif`): the viewer's fonts draw it.

use std::ops::Range;
use std::path::{Path, PathBuf};

use handsim_schemas::{ContactMode, ContactTruth, Description, GroundTruth, ObjectTruth, Space};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use thiserror::Error;

/// The series colours, in legend order within a panel (matplotlib's "tab10", well apart
/// from each other and from the grey grid); a panel with more series cycles through them.
pub const SERIES_COLOURS_RGB: [(u8, u8, u8); 6] = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (23, 190, 207),
];

const FONT_TTF: &[u8] = include_bytes!("assets/DejaVuSans.ttf");
/// plotters' default family: its own defaults (tick labels, legends) find the embedded font too.
const FONT_FAMILY: &str = "sans-serif";
const WIDTH_PX: u32 = 1000;
const PANEL_HEIGHT_PX: u32 = 280;
const TITLE_HEIGHT_PX: u32 = 40;
/// Series with more samples than this are drawn as envelopes over as many columns of the time
/// axis: a little more than the plot area's pixel columns, so a column is at most a pixel.
const ENVELOPE_COLUMNS: usize = WIDTH_PX as usize;
/// Opacity of an envelope's band between its min and max edges.
const ENVELOPE_ALPHA: f64 = 0.45;
/// Shaded intervals closer than this fraction of the run's span are merged (about a pixel).
const MERGE_GAP_FRACTION: f64 = 1.0 / WIDTH_PX as f64;
/// Opacity of a shaded interval.
const SHADE_ALPHA: f64 = 0.18;
/// The slip-velocity axis spans at least ±1 mm/s: a sticking contact's round-off stays flat.
const SLIP_VELOCITY_MIN_SPAN_M_PER_S: f64 = 2e-3;
/// Tick steps below `10^-MAX_FIXED_DECIMALS` are labelled in scientific notation.
const MAX_FIXED_DECIMALS: usize = 6;

/// One written figure.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Figure {
    /// File stem: `forces`, `alpha`, `object`, `theta`, `energy` or `slip`.
    pub name: &'static str,
    pub path: PathBuf,
}

#[derive(Debug, Error)]
pub enum PlotError {
    #[error("the run recorded no ground truth: nothing to plot")]
    EmptyRun,
    #[error("the log is of a 3-D plant: `handsim plot` draws the planar papers' figures (view its .rrd, or `handsim export` it)")]
    Spatial,
    #[error("{figure}.png, panel `{panel}`: series `{series}` has no finite sample")]
    NoFiniteSample {
        figure: &'static str,
        panel: String,
        series: String,
    },
    #[error("cannot create the output directory {path}: {source}")]
    OutputDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
    #[error("cannot draw {path}: {reason}")]
    Draw { path: PathBuf, reason: String },
    #[error("the embedded font (DejaVu Sans) cannot be parsed")]
    Font,
}

/// The figures' file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    #[default]
    Png,
    /// Vector: text stays text (searchable, scalable), curves are paths.
    Svg,
}

impl Format {
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
}

/// One series as a figure plots it: its figure, panel axis label, legend label and every
/// finite `(time_s, value)` sample, in the convention its axis states.
#[derive(Debug, Clone, PartialEq)]
pub struct PlottedSeries {
    pub figure: &'static str,
    pub y_label: String,
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// What [`write_figures`] plots, series by series (gaps closed), without drawing anything.
pub fn plotted_series(description: &Description, truths: &[GroundTruth]) -> Result<Vec<PlottedSeries>, PlotError> {
    Ok(checked_specs(description, truths)?
        .into_iter()
        .flat_map(|spec| {
            spec.panels.into_iter().flat_map(move |panel| {
                panel.series.into_iter().map(move |series| PlottedSeries {
                    figure: spec.name,
                    y_label: panel.y_label.clone(),
                    points: series.points().copied().collect(),
                    label: series.label,
                })
            })
        })
        .collect())
}

/// Writes one file per figure whose data exist in `truths` (in step order) into `out_dir`
/// (created if missing): `forces`, `alpha`, `object`, `theta`, `energy`, `slip`, `.png` or
/// `.svg`. Time is `time_ns` in seconds. Every series is checked before the first file is
/// written.
pub fn write_figures(
    description: &Description,
    truths: &[GroundTruth],
    out_dir: &Path,
    format: Format,
) -> Result<Vec<Figure>, PlotError> {
    let specs = checked_specs(description, truths)?;
    register_font(FONT_FAMILY, FontStyle::Normal, FONT_TTF).map_err(|_| PlotError::Font)?;
    std::fs::create_dir_all(out_dir).map_err(|source| PlotError::OutputDir {
        path: out_dir.to_owned(),
        source,
    })?;
    let time_range_s = time_range_s(description, truths);
    specs
        .iter()
        .map(|spec| {
            let path = out_dir.join(format!("{}.{}", spec.name, format.extension()));
            let title = format!("{} — {} ({})", spec.title, description.scenario, description.session);
            render(spec, &title, time_range_s.clone(), &path, format)?;
            Ok(Figure { name: spec.name, path })
        })
        .collect()
}

/// The figures of a planar run, every series checked to have a finite sample.
fn checked_specs(description: &Description, truths: &[GroundTruth]) -> Result<Vec<FigureSpec>, PlotError> {
    if description.space == Space::Spatial {
        return Err(PlotError::Spatial);
    }
    if truths.is_empty() {
        return Err(PlotError::EmptyRun);
    }
    let specs = figure_specs(description, truths);
    for spec in &specs {
        for panel in &spec.panels {
            if let Some(series) = panel.series.iter().find(|s| s.runs.iter().all(Vec::is_empty)) {
                return Err(PlotError::NoFiniteSample {
                    figure: spec.name,
                    panel: panel.y_label.clone(),
                    series: series.label.clone(),
                });
            }
        }
    }
    Ok(specs)
}

/// A curve: its legend label and its finite `(time_s, value)` samples, every one, in runs drawn
/// apart (one run unless the curve has gaps); optionally time intervals shaded in its colour.
struct Series {
    label: String,
    runs: Vec<Vec<(f64, f64)>>,
    /// `(label, [start_s, end_s) intervals)`: shaded behind the curves, in its colour.
    shaded: Option<(String, Vec<Range<f64>>)>,
}

impl Series {
    fn points(&self) -> impl Iterator<Item = &(f64, f64)> {
        self.runs.iter().flatten()
    }

    fn with_shading(mut self, label: String, intervals: Vec<Range<f64>>) -> Self {
        self.shaded = Some((label, intervals));
        self
    }
}

struct Panel {
    caption: String,
    y_label: String,
    series: Vec<Series>,
    /// A horizontal line (dashed, black) at this value, with its legend label; always in range.
    reference: Option<(f64, String)>,
    /// The value axis spans at least this much (0: no floor), so that round-off noise around a
    /// value (a sticking contact's slip velocity, ~1e-13 m/s) is not blown up to the panel.
    min_span: f64,
}

impl Panel {
    /// Keeps the series that exist in the run.
    fn new(caption: &str, y_label: &str, series: impl IntoIterator<Item = Option<Series>>) -> Self {
        Panel {
            caption: caption.to_owned(),
            y_label: y_label.to_owned(),
            series: series.into_iter().flatten().collect(),
            reference: None,
            min_span: 0.0,
        }
    }

    fn with_min_span(mut self, min_span: f64) -> Self {
        self.min_span = min_span;
        self
    }

    fn with_reference(mut self, value: f64, label: &str) -> Self {
        self.reference = Some((value, label.to_owned()));
        self
    }
}

struct FigureSpec {
    name: &'static str,
    title: &'static str,
    panels: Vec<Panel>,
}

/// The object-angle axis: the papers' clockwise `θ`, in which the laws' `θ̂` and `Δθ̄` are.
const THETA_AXIS: &str = "θ (clockwise, paper) [rad]";

/// The papers' clockwise `θ` of the plant's counter-clockwise `angle_rad`.
fn clockwise_angle_rad(object: &ObjectTruth) -> f64 {
    -object.angle_rad
}

/// The figures as tables of panels; figures (and panels) without data are dropped.
fn figure_specs(description: &Description, truths: &[GroundTruth]) -> Vec<FigureSpec> {
    let fingers: Vec<&str> = description.fingers.iter().map(|f| f.name.as_str()).collect();
    let object = |coordinate: fn(&ObjectTruth) -> f64| move |t: &GroundTruth| t.object.as_ref().map(coordinate);
    let named = |name: &'static str| move |t: &GroundTruth| signal(t, name);
    let energy = |label: &str, value: fn(&GroundTruth) -> f64| series(label, truths, |t| Some(value(t)));
    let specs = [
        FigureSpec {
            name: "forces",
            title: "Contact forces",
            panels: FORCE_COMPONENTS
                .iter()
                .map(|component| force_panel(component, &fingers, truths))
                .collect(),
        },
        FigureSpec {
            name: "alpha",
            title: "Internal angles",
            panels: vec![Panel::new(
                "internal angles",
                "α_i [rad]",
                fingers
                    .iter()
                    .map(|&finger| series(finger, truths, |t| contact(t, finger).map(|c| c.alpha_rad))),
            )],
        },
        FigureSpec {
            name: "object",
            title: "Object coordinates",
            panels: vec![
                Panel::new("centre x", "x [m]", [series("x", truths, object(|o| o.position_m[0]))]),
                Panel::new("centre y", "y [m]", [series("y", truths, object(|o| o.position_m[1]))]),
                Panel::new(
                    "angle θ",
                    THETA_AXIS,
                    [series("θ", truths, object(clockwise_angle_rad))],
                ),
            ],
        },
        FigureSpec {
            name: "theta",
            title: "Object angle",
            panels: vec![
                Panel::new(
                    "object angle θ and its estimate θ_hat",
                    "θ, θ_hat (clockwise, paper) [rad]",
                    [
                        series("θ", truths, object(clockwise_angle_rad)),
                        series("θ_hat (estimate)", truths, named("theta_hat_rad")),
                    ],
                ),
                Panel::new(
                    "orientation error",
                    "Δθ_bar (clockwise, paper) [rad]",
                    [series("Δθ_bar", truths, named("delta_theta_bar_rad"))],
                ),
            ],
        },
        FigureSpec {
            name: "energy",
            title: "Energy",
            panels: vec![Panel::new(
                "energy",
                "E [J]",
                [
                    energy("kinetic", |t| t.energy.kinetic_j),
                    energy("gravity", |t| t.energy.gravity_j),
                    energy("elastic", |t| t.energy.elastic_j),
                    energy("total", |t| t.energy.total_j),
                ],
            )],
        },
        FigureSpec {
            name: "slip",
            title: "Contact slip",
            panels: vec![
                slip_panel(
                    "slip velocity at the tip contacts (shaded: slipping)",
                    "v_slip [m/s]",
                    &fingers,
                    description,
                    truths,
                    |c| c.slip_velocity_m_per_s,
                )
                .with_min_span(SLIP_VELOCITY_MIN_SPAN_M_PER_S),
                slip_panel(
                    "friction-cone ratio (shaded: slipping)",
                    "|λ|/(μs·f)",
                    &fingers,
                    description,
                    truths,
                    |c| c.friction_cone_ratio,
                )
                .with_reference(1.0, "cone limit |λ| = μs·f"),
            ],
        },
    ];
    specs
        .into_iter()
        .map(|mut spec| {
            spec.panels.retain(|p| !p.series.is_empty());
            spec
        })
        .filter(|spec| !spec.panels.is_empty())
        .collect()
}

/// A contact force component and the law's signal prefix for its desired value
/// (`<prefix>_<finger>_n`, see the controllers' `signals`).
struct ForceComponent {
    symbol: &'static str,
    name: &'static str,
    desired_prefix: &'static str,
    force_n: fn(&ContactTruth) -> f64,
}

const FORCE_COMPONENTS: [ForceComponent; 2] = [
    ForceComponent {
        symbol: "f",
        name: "normal force",
        desired_prefix: "f_d",
        force_n: |c| c.normal_force_n,
    },
    ForceComponent {
        symbol: "λ",
        name: "tangential force",
        desired_prefix: "lambda_d",
        force_n: |c| c.tangential_force_n,
    },
];

/// The error against the desired value when the law reports one for every finger (paper 000
/// Figs. 6, 8, 11), the force itself otherwise (paper 001 Fig. 4).
fn force_panel(component: &ForceComponent, fingers: &[&str], truths: &[GroundTruth]) -> Panel {
    let desired = |finger: &str| format!("{}_{finger}_n", component.desired_prefix);
    let with_desired = !fingers.is_empty()
        && fingers.iter().all(|&finger| {
            let name = desired(finger);
            truths.iter().any(|t| signal(t, &name).is_some())
        });
    let s = component.symbol;
    let (caption, y_label) = if with_desired {
        (format!("{} error", component.name), format!("{s}_i − {s}_d,i [N]"))
    } else {
        (component.name.to_owned(), format!("{s}_i [N]"))
    };
    let series = fingers.iter().map(|&finger| {
        let name = desired(finger);
        series(finger, truths, |t| {
            let force_n = (component.force_n)(contact(t, finger)?);
            // Step 0 carries no signal: the error starts with the first command.
            Some(if with_desired {
                force_n - signal(t, &name)?
            } else {
                force_n
            })
        })
    });
    Panel::new(&caption, &y_label, series)
}

/// One series per finger of a tip-contact quantity, sampled while the contact is on (a gap
/// where it is off), the intervals where it slips shaded.
fn slip_panel(
    caption: &str,
    y_label: &str,
    fingers: &[&str],
    description: &Description,
    truths: &[GroundTruth],
    value: fn(&ContactTruth) -> f64,
) -> Panel {
    let series = fingers.iter().map(|&finger| {
        let on = |t: &GroundTruth| {
            let c = contact(t, finger)?;
            (mode(c) != ContactMode::Off).then(|| value(c))
        };
        series_with_gaps(finger, truths, on).map(|s| {
            let slipping = slip_intervals_s(description, truths, finger);
            s.with_shading(format!("{finger} slipping"), slipping)
        })
    });
    Panel::new(caption, y_label, series)
}

/// The mode, `Off` whenever the contact is not in contact.
fn mode(contact: &ContactTruth) -> ContactMode {
    if contact.in_contact {
        contact.mode
    } else {
        ContactMode::Off
    }
}

/// The time intervals (s) where `finger`'s tip contact slips: from a slipping step to the next
/// step (one control period after the last step); intervals closer than `MERGE_GAP_FRACTION` of
/// the run merged (they would touch on the figure anyway).
fn slip_intervals_s(description: &Description, truths: &[GroundTruth], finger: &str) -> Vec<Range<f64>> {
    let span = time_range_s(description, truths);
    let merge_gap_s = MERGE_GAP_FRACTION * (span.end - span.start);
    let period_s = seconds(description.control_period_ns.max(1));
    let mut intervals: Vec<Range<f64>> = Vec::new();
    for (i, truth) in truths.iter().enumerate() {
        if contact(truth, finger).map(mode) != Some(ContactMode::Slip) {
            continue;
        }
        let start_s = seconds(truth.time_ns);
        let end_s = truths
            .get(i + 1)
            .map_or(start_s + period_s, |next| seconds(next.time_ns));
        match intervals.last_mut() {
            Some(last) if start_s - last.end <= merge_gap_s => last.end = last.end.max(end_s),
            _ => intervals.push(start_s..end_s),
        }
    }
    intervals
}

fn signal(truth: &GroundTruth, name: &str) -> Option<f64> {
    truth.signals.iter().find(|(n, _)| n == name).map(|&(_, v)| v)
}

/// `finger`'s tip contact (link contacts, `link` ≠ `nil`, are not plotted).
fn contact<'t>(truth: &'t GroundTruth, finger: &str) -> Option<&'t ContactTruth> {
    truth.contacts.iter().find(|c| c.finger == finger && c.link.is_none())
}

/// `None` when no step has a value; otherwise the finite samples (possibly none), in one run
/// (the line joins across steps without a value).
fn series(label: &str, truths: &[GroundTruth], value: impl Fn(&GroundTruth) -> Option<f64>) -> Option<Series> {
    let mut present = false;
    let points: Vec<(f64, f64)> = truths
        .iter()
        .filter_map(|t| {
            let v = value(t)?;
            present = true;
            Some((seconds(t.time_ns), v))
        })
        .filter(|(_, v)| v.is_finite())
        .collect();
    present.then(|| Series {
        label: label.to_owned(),
        runs: vec![points],
        shaded: None,
    })
}

/// As [`series`], but a step without a value ends a run: the line has a gap there (non-finite
/// samples are still skipped and joined across).
fn series_with_gaps(
    label: &str,
    truths: &[GroundTruth],
    value: impl Fn(&GroundTruth) -> Option<f64>,
) -> Option<Series> {
    let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    let mut present = false;
    for t in truths {
        match value(t) {
            Some(v) => {
                present = true;
                if v.is_finite() {
                    runs.last_mut().expect("never empty").push((seconds(t.time_ns), v));
                }
            }
            None if runs.last().is_some_and(|r| !r.is_empty()) => runs.push(Vec::new()),
            None => {}
        }
    }
    runs.retain(|r| !r.is_empty());
    present.then(|| Series {
        label: label.to_owned(),
        runs,
        shaded: None,
    })
}

fn seconds(time_ns: u64) -> f64 {
    time_ns as f64 * 1e-9
}

/// A run as drawn: every sample while there are few enough for the figure's width, else its
/// envelope per column of the time axis.
#[derive(Debug, Clone, PartialEq)]
enum Trace {
    Samples(Vec<(f64, f64)>),
    Envelope(Vec<Column>),
}

/// The samples of a run that fall in one of [`ENVELOPE_COLUMNS`] equal slices of the time
/// axis (about a pixel column): their time span and their smallest and largest values.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Column {
    start_s: f64,
    end_s: f64,
    min: f64,
    max: f64,
}

/// `run` as drawn over `time_range_s`: its samples when the series (`series_samples` of them,
/// all runs) has no more than [`ENVELOPE_COLUMNS`], else per column its min and max, so that
/// every sample's value is inside its column's band and a one-step spike stays.
fn trace(run: &[(f64, f64)], series_samples: usize, time_range_s: &Range<f64>) -> Trace {
    if series_samples <= ENVELOPE_COLUMNS {
        return Trace::Samples(run.to_vec());
    }
    let span_s = time_range_s.end - time_range_s.start;
    let column_of = |t: f64| ((t - time_range_s.start) / span_s * ENVELOPE_COLUMNS as f64).floor() as i64;
    let mut columns: Vec<(i64, Column)> = Vec::new();
    for &(t, v) in run {
        let index = column_of(t);
        match columns.last_mut() {
            Some((i, c)) if *i == index => {
                c.end_s = t;
                c.min = c.min.min(v);
                c.max = c.max.max(v);
            }
            _ => columns.push((
                index,
                Column {
                    start_s: t,
                    end_s: t,
                    min: v,
                    max: v,
                },
            )),
        }
    }
    Trace::Envelope(columns.into_iter().map(|(_, c)| c).collect())
}

/// The run's span; a one-step run gets one control period so the axis is not degenerate.
fn time_range_s(description: &Description, truths: &[GroundTruth]) -> Range<f64> {
    let (start_s, end_s) = extent(truths.iter().map(|t| seconds(t.time_ns)));
    let min_span_s = seconds(description.control_period_ns.max(1));
    start_s..end_s.max(start_s + min_span_s)
}

/// The values' span with 5 % margins; a flat series gets a ±10 % (or ±1 at zero) band so its
/// line sits mid-panel. `values` are finite and not empty (checked by `write_figures`).
fn value_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (min, max) = extent(values);
    let margin = if max > min {
        0.05 * (max - min)
    } else if min != 0.0 {
        0.1 * min.abs()
    } else {
        1.0
    };
    (min - margin)..(max + margin)
}

/// `range`, widened about its middle to span at least `min_span`.
fn at_least(range: Range<f64>, min_span: f64) -> Range<f64> {
    let missing = min_span - (range.end - range.start);
    if missing > 0.0 {
        (range.start - missing / 2.0)..(range.end + missing / 2.0)
    } else {
        range
    }
}

fn extent(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// Tick labels with the decimals the tick step needs (plotters' steps are 1, 2 or 5·10^m and at
/// least a tenth of the range), rounding noise at zero printed as "0", not "-0.0"; steps finer
/// than `MAX_FIXED_DECIMALS` decimals in scientific notation (`1.5e-9`).
fn tick_label(range: &Range<f64>) -> impl Fn(&f64) -> String {
    let step = (range.end - range.start) / 10.0;
    // Capped: a degenerate step (log10(0) = −∞) must not ask for endless decimals.
    let decimals = (-step.log10().floor()).clamp(0.0, 17.0) as usize;
    move |&v| {
        let v = if v.abs() < 1e-6 * step { 0.0 } else { v };
        if decimals <= MAX_FIXED_DECIMALS {
            format!("{v:.decimals$}")
        } else if v == 0.0 {
            "0".to_owned()
        } else {
            format!("{v:.1e}")
        }
    }
}

fn render(
    spec: &FigureSpec,
    title: &str,
    time_range_s: Range<f64>,
    path: &Path,
    format: Format,
) -> Result<(), PlotError> {
    let size_px = (WIDTH_PX, TITLE_HEIGHT_PX + PANEL_HEIGHT_PX * spec.panels.len() as u32);
    match format {
        Format::Png => draw_figure(
            BitMapBackend::new(path, size_px).into_drawing_area(),
            spec,
            title,
            time_range_s,
            path,
        ),
        Format::Svg => draw_figure(
            SVGBackend::new(path, size_px).into_drawing_area(),
            spec,
            title,
            time_range_s,
            path,
        ),
    }
}

fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    spec: &FigureSpec,
    title: &str,
    time_range_s: Range<f64>,
    path: &Path,
) -> Result<(), PlotError> {
    let draw_error = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw {
        path: path.to_owned(),
        reason: e.to_string(),
    };
    root.fill(&WHITE).map_err(draw_error)?;
    let body = root.titled(title, (FONT_FAMILY, 24)).map_err(draw_error)?;
    let areas = body.split_evenly((spec.panels.len(), 1));
    for ((area, panel), letter) in areas.iter().zip(&spec.panels).zip('a'..) {
        draw_panel(area, letter, panel, time_range_s.clone()).map_err(draw_error)?;
    }
    // Only here is the file written: a failure is an I/O one.
    root.present().map_err(|e| PlotError::Write {
        path: path.to_owned(),
        reason: e.to_string(),
    })
}

/// How the `index`-th series of a panel is drawn, so that overlapping curves stay apart: the
/// first one widest, underneath (drawn first); the others narrower on top, every second one
/// dashed, so that the curve under a dashed one shows between its dashes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LineStyle {
    width_px: u32,
    dashed: bool,
}

fn line_style(index: usize) -> LineStyle {
    LineStyle {
        width_px: if index == 0 { 3 } else { 2 },
        dashed: index % 2 == 1,
    }
}

/// Dash and gap lengths of a dashed series.
const DASH_PX: u32 = 9;
const DASH_GAP_PX: u32 = 5;

/// Draws `points` as one line in `style` (`dashed` or solid).
fn draw_line<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: &[(f64, f64)],
    style: ShapeStyle,
    dashed: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    if dashed {
        chart.draw_series([DashedPathElement::new(
            points.iter().copied(),
            DASH_PX,
            DASH_GAP_PX,
            style,
        )])?;
    } else {
        // Segment by segment: plotters polygonises a wide polyline as a whole, and that polygon
        // collapses at a one-sample spike.
        chart.draw_series(points.windows(2).map(|pair| PathElement::new(pair, style)))?;
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    letter: char,
    panel: &Panel,
    time_range_s: Range<f64>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let values = panel.series.iter().flat_map(|s| s.points().map(|&(_, v)| v));
    let value_range = at_least(
        value_range(values.chain(panel.reference.as_ref().map(|&(v, _)| v))),
        panel.min_span,
    );
    let (time_label, value_label) = (tick_label(&time_range_s), tick_label(&value_range));
    let mut chart = ChartBuilder::on(area)
        .caption(format!("({letter}) {}", panel.caption), (FONT_FAMILY, 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(time_range_s.clone(), value_range.clone())?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .x_label_formatter(&time_label)
        .y_desc(panel.y_label.as_str())
        .y_label_formatter(&value_label)
        .label_style((FONT_FAMILY, 14))
        .draw()?;
    let colours = || panel.series.iter().zip(SERIES_COLOURS_RGB.iter().cycle());
    let mut legend_entries = 0;
    // Behind everything else: the shaded intervals, then the reference line.
    for (series, &(r, g, b)) in colours() {
        let Some((label, intervals)) = series.shaded.as_ref().filter(|(_, i)| !i.is_empty()) else {
            continue;
        };
        let shade = RGBColor(r, g, b).mix(SHADE_ALPHA).filled();
        let (low, high) = (value_range.start, value_range.end);
        chart
            .draw_series(
                intervals
                    .iter()
                    .map(|i| Rectangle::new([(i.start, low), (i.end, high)], shade)),
            )?
            .label(label.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 24, y + 6)], shade));
        legend_entries += 1;
    }
    if let Some((value, label)) = &panel.reference {
        let style = BLACK.stroke_width(1);
        let line = [(time_range_s.start, *value), (time_range_s.end, *value)];
        chart
            .draw_series([DashedPathElement::new(line, 8, 5, style)])?
            .label(label.as_str())
            .legend(move |(x, y)| DashedPathElement::new([(x, y), (x + 24, y)], 5, 3, style));
        legend_entries += 1;
    }
    for (index, (series, &(r, g, b))) in colours().enumerate() {
        let LineStyle { width_px, dashed } = line_style(index);
        let colour = RGBColor(r, g, b);
        let style = colour.stroke_width(width_px);
        let samples = series.runs.iter().map(Vec::len).sum();
        for run in &series.runs {
            match trace(run, samples, &time_range_s) {
                // A run of one sample is a dot.
                Trace::Samples(points) if points.len() == 1 => {
                    chart.draw_series([Circle::new(points[0], 3, style.filled())])?;
                }
                Trace::Samples(points) => draw_line(&mut chart, &points, style, dashed)?,
                Trace::Envelope(columns) => {
                    // The band between the edges, then both edges as lines: where the curve
                    // is smooth (min ≈ max) they coincide into one line.
                    let upper: Vec<(f64, f64)> = columns
                        .iter()
                        .flat_map(|c| [(c.start_s, c.max), (c.end_s, c.max)])
                        .collect();
                    let lower: Vec<(f64, f64)> = columns
                        .iter()
                        .flat_map(|c| [(c.start_s, c.min), (c.end_s, c.min)])
                        .collect();
                    let band = upper.iter().chain(lower.iter().rev()).copied().collect::<Vec<_>>();
                    chart.draw_series([Polygon::new(band, colour.mix(ENVELOPE_ALPHA).filled())])?;
                    let edge = colour.stroke_width(width_px.min(2));
                    draw_line(&mut chart, &upper, edge, dashed)?;
                    draw_line(&mut chart, &lower, edge, dashed)?;
                }
            }
        }
        // The legend entry alone: an empty series carries it.
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
            .label(series.label.as_str())
            .legend(move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                if dashed {
                    DashedPathElement::new(vec![(x, y), (x + 24, y)], 7, 4, style).into_dyn()
                } else {
                    PathElement::new(vec![(x, y), (x + 24, y)], style).into_dyn()
                }
            });
        legend_entries += 1;
    }
    // A lone series is named by the axis label already.
    if legend_entries > 1 {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT_FAMILY, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_envelope_keeps_every_samples_min_and_max() {
        let spike_at = 54_321;
        let points: Vec<(f64, f64)> = (0..80_000)
            .map(|i| {
                let v = if i == spike_at {
                    50.0
                } else if i == 7 {
                    -50.0
                } else {
                    (i as f64).sin()
                };
                (i as f64, v)
            })
            .collect();
        // A stride as wide as a column skips the one-sample spikes.
        let stride = points.len() / ENVELOPE_COLUMNS;
        let thinned_max = points.iter().step_by(stride).map(|p| p.1).fold(f64::MIN, f64::max);
        assert!(
            thinned_max < 50.0,
            "naive thinning kept the spike: the test shows nothing"
        );
        let range = 0.0..80_000.0;
        let Trace::Envelope(columns) = trace(&points, points.len(), &range) else {
            panic!("80 000 samples are enveloped")
        };
        assert!(columns.len() <= ENVELOPE_COLUMNS, "{} columns", columns.len());
        assert!(
            columns.windows(2).all(|w| w[0].end_s < w[1].start_s),
            "columns out of time order or overlapping"
        );
        // Each sample is inside the band of the column that spans its time, and each column's
        // edges are samples of it.
        for &(t, v) in &points {
            let c = columns.iter().find(|c| (c.start_s..=c.end_s).contains(&t)).unwrap();
            assert!(c.min <= v && v <= c.max, "sample ({t}, {v}) outside {c:?}");
        }
        for c in &columns {
            let inside = points.iter().filter(|p| (c.start_s..=c.end_s).contains(&p.0));
            let (lo, hi) = extent(inside.map(|p| p.1));
            assert_eq!((c.min, c.max), (lo, hi));
        }
        assert!(columns.iter().any(|c| c.max == 50.0) && columns.iter().any(|c| c.min == -50.0));
        // Few samples: every one drawn.
        assert_eq!(
            trace(&points[..500], 500, &range),
            Trace::Samples(points[..500].to_vec())
        );
    }

    #[test]
    fn overlapping_series_differ_in_width_or_dashes() {
        let styles: Vec<LineStyle> = (0..6).map(line_style).collect();
        for (i, a) in styles.iter().enumerate() {
            // Neighbours in a panel (left/right, elastic/total) never share a style.
            if let Some(b) = styles.get(i + 1) {
                assert_ne!(a, b, "series {i} and {}", i + 1);
            }
        }
        assert!(
            styles[0].width_px > styles[1].width_px,
            "the first series is widest, underneath"
        );
    }

    #[test]
    fn round_off_noise_gets_a_floor_on_the_axis_and_readable_ticks() {
        // A sticking contact's slip velocity: noise around 0.
        let noise = value_range([-2e-13, 3e-13].into_iter());
        let floored = at_least(noise.clone(), SLIP_VELOCITY_MIN_SPAN_M_PER_S);
        assert!((floored.end - floored.start - 2e-3).abs() < 1e-12, "{floored:?}");
        assert!(floored.start < -9e-4 && floored.end > 9e-4, "{floored:?}");
        assert_eq!(at_least(0.0..1.0, 2e-3), 0.0..1.0, "wide enough already");
        // Without the floor, ticks 1e-14 apart: scientific, not a row of zeros.
        let label = tick_label(&noise);
        assert_eq!(label(&1.5e-13), "1.5e-13");
        assert_eq!(label(&0.0), "0");
        let label = tick_label(&(0.0..0.04));
        assert_eq!(label(&0.015), "0.015");
        assert_eq!(label(&0.0), "0.000");
    }
}
