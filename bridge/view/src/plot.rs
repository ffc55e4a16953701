//! `handsim plot`: PNG figures of a run, laid out like the papers' figures (paper 000 §4,
//! Figs. 6–14: force errors `f_i − f_d,i` and `λ_i − λ_d,i`, internal angles `α_i`, object
//! coordinates, `θ` against `θ̂`, `Δθ̄`; paper 001 Fig. 4 for raw `f` and `λ`), from the run's
//! recorded ground truths. Labels write `θ̂` as `θ_hat` and `Δθ̄` as `Δθ_bar`: plotters' `ab_glyph`
//! text drops glyph bearings, so combining accents land beside their letter.
//!
//! A figure is a table of panels stacked over one shared time axis; a panel is a list of series,
//! each one value per ground truth, absent where a step lacks it (no object, no such signal).
//!
//! - **Non-finite samples** (an infinite friction-cone ratio, a NaN signal) are skipped: the line
//!   joins the finite samples around them, and they never reach the axis ranges. A series with
//!   no finite sample at all is an error ([`PlotError::NoFiniteSample`]), raised before any file
//!   is written.
//! - **Long runs** are decimated to at most `2·MAX_BUCKETS` points per series: consecutive
//!   samples are grouped into `MAX_BUCKETS` buckets and each keeps its minimum and maximum (in
//!   time order), so spikes (impacts, contact loss) survive where a plain stride could drop them.
//! - **Text** uses DejaVu Sans embedded from `assets/` (licence beside it) through plotters'
//!   `ab_glyph` renderer: no system font discovery, so figures render alike on every machine.

use std::ops::Range;
use std::path::{Path, PathBuf};

use handsim_schemas::{ContactTruth, Description, GroundTruth, ObjectTruth, Space};
use plotters::coord::Shift;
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
const MAX_BUCKETS: usize = 2000;

/// One written figure.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Figure {
    /// File stem: `forces`, `alpha`, `object`, `theta` or `energy`.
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

/// Writes one PNG per figure whose data exist in `truths` (in step order) into `out_dir`
/// (created if missing): `forces`, `alpha`, `object`, `theta`, `energy`. Time is `time_ns` in
/// seconds. Every series is checked before the first file is written.
pub fn write_figures(
    description: &Description,
    truths: &[GroundTruth],
    out_dir: &Path,
) -> Result<Vec<Figure>, PlotError> {
    if description.space == Space::Spatial {
        return Err(PlotError::Spatial);
    }
    if truths.is_empty() {
        return Err(PlotError::EmptyRun);
    }
    let specs = figure_specs(description, truths);
    for spec in &specs {
        for panel in &spec.panels {
            if let Some(series) = panel.series.iter().find(|s| s.points.is_empty()) {
                return Err(PlotError::NoFiniteSample {
                    figure: spec.name,
                    panel: panel.y_label.clone(),
                    series: series.label.clone(),
                });
            }
        }
    }
    register_font(FONT_FAMILY, FontStyle::Normal, FONT_TTF).map_err(|_| PlotError::Font)?;
    std::fs::create_dir_all(out_dir).map_err(|source| PlotError::OutputDir {
        path: out_dir.to_owned(),
        source,
    })?;
    let time_range_s = time_range_s(description, truths);
    specs
        .iter()
        .map(|spec| {
            let path = out_dir.join(format!("{}.png", spec.name));
            let title = format!("{} — {} ({})", spec.title, description.scenario, description.session);
            render(spec, &title, time_range_s.clone(), &path)?;
            Ok(Figure { name: spec.name, path })
        })
        .collect()
}

/// A curve: its legend label and its finite `(time_s, value)` points, decimated.
struct Series {
    label: String,
    points: Vec<(f64, f64)>,
}

struct Panel {
    caption: String,
    y_label: String,
    series: Vec<Series>,
}

impl Panel {
    /// Keeps the series that exist in the run.
    fn new(caption: &str, y_label: &str, series: impl IntoIterator<Item = Option<Series>>) -> Self {
        Panel {
            caption: caption.to_owned(),
            y_label: y_label.to_owned(),
            series: series.into_iter().flatten().collect(),
        }
    }
}

struct FigureSpec {
    name: &'static str,
    title: &'static str,
    panels: Vec<Panel>,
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
                Panel::new("angle θ", "θ [rad]", [series("θ", truths, object(|o| o.angle_rad))]),
            ],
        },
        FigureSpec {
            name: "theta",
            title: "Object angle",
            panels: vec![
                Panel::new(
                    "object angle θ and its estimate θ_hat",
                    "θ, θ_hat [rad]",
                    [
                        series("θ", truths, object(|o| o.angle_rad)),
                        series("θ_hat (estimate)", truths, named("theta_hat_rad")),
                    ],
                ),
                Panel::new(
                    "orientation error",
                    "Δθ_bar [rad]",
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

fn signal(truth: &GroundTruth, name: &str) -> Option<f64> {
    truth.signals.iter().find(|(n, _)| n == name).map(|&(_, v)| v)
}

fn contact<'t>(truth: &'t GroundTruth, finger: &str) -> Option<&'t ContactTruth> {
    truth.contacts.iter().find(|c| c.finger == finger)
}

/// `None` when no step has a value; otherwise the finite samples (possibly none), decimated.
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
        points: decimate(points),
    })
}

fn seconds(time_ns: u64) -> f64 {
    time_ns as f64 * 1e-9
}

/// Min/max per bucket (see the module docs): at most `2·MAX_BUCKETS` points, extremes kept.
fn decimate(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= 2 * MAX_BUCKETS {
        return points;
    }
    let bucket_len = points.len().div_ceil(MAX_BUCKETS);
    points
        .chunks(bucket_len)
        .flat_map(|bucket| {
            let (mut low, mut high) = (0, 0);
            for (i, p) in bucket.iter().enumerate() {
                if p.1 < bucket[low].1 {
                    low = i;
                }
                if p.1 > bucket[high].1 {
                    high = i;
                }
            }
            let (first, last) = (low.min(high), low.max(high));
            std::iter::once(bucket[first]).chain((last != first).then_some(bucket[last]))
        })
        .collect()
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

fn extent(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// Tick labels with the decimals the tick step needs (plotters' steps are 1, 2 or 5·10^m and at
/// least a tenth of the range), rounding noise at zero printed as "0", not "-0.0".
fn tick_label(range: &Range<f64>) -> impl Fn(&f64) -> String {
    let step = (range.end - range.start) / 10.0;
    let decimals = (-step.log10().floor()).clamp(0.0, 12.0) as usize;
    move |&v| {
        let v = if v.abs() < 1e-6 * step { 0.0 } else { v };
        format!("{v:.decimals$}")
    }
}

fn render(spec: &FigureSpec, title: &str, time_range_s: Range<f64>, path: &Path) -> Result<(), PlotError> {
    let height_px = TITLE_HEIGHT_PX + PANEL_HEIGHT_PX * spec.panels.len() as u32;
    let root = BitMapBackend::new(path, (WIDTH_PX, height_px)).into_drawing_area();
    let draw_error = |e: DrawingAreaErrorKind<_>| PlotError::Draw {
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

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    letter: char,
    panel: &Panel,
    time_range_s: Range<f64>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let values = panel.series.iter().flat_map(|s| s.points.iter().map(|&(_, v)| v));
    let value_range = value_range(values);
    let (time_label, value_label) = (tick_label(&time_range_s), tick_label(&value_range));
    let mut chart = ChartBuilder::on(area)
        .caption(format!("({letter}) {}", panel.caption), (FONT_FAMILY, 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(time_range_s, value_range)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .x_label_formatter(&time_label)
        .y_desc(panel.y_label.as_str())
        .y_label_formatter(&value_label)
        .label_style((FONT_FAMILY, 14))
        .draw()?;
    for (series, &(r, g, b)) in panel.series.iter().zip(SERIES_COLOURS_RGB.iter().cycle()) {
        let style = RGBColor(r, g, b).stroke_width(2);
        // Segment by segment: plotters polygonises a wide polyline as a whole, and that polygon
        // collapses at a one-sample spike (which decimation keeps on purpose).
        let drawn = match series.points[..] {
            [point] => chart.draw_series([Circle::new(point, 3, style.filled())])?,
            _ => chart.draw_series(series.points.windows(2).map(|pair| PathElement::new(pair, style)))?,
        };
        drawn
            .label(series.label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], style));
    }
    // A lone series is named by the axis label already.
    if panel.series.len() > 1 {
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
    fn decimation_bounds_the_points_and_keeps_the_extremes() {
        let spike_at = 54_321;
        let points: Vec<(f64, f64)> = (0..80_000)
            .map(|i| {
                (
                    i as f64,
                    if i == spike_at {
                        50.0
                    } else if i == 7 {
                        -50.0
                    } else {
                        (i as f64).sin()
                    },
                )
            })
            .collect();
        let kept = decimate(points);
        assert!(kept.len() <= 2 * MAX_BUCKETS, "{} points", kept.len());
        assert!(kept.contains(&(spike_at as f64, 50.0)));
        assert!(kept.contains(&(7.0, -50.0)));
        assert!(kept.windows(2).all(|w| w[0].0 < w[1].0), "time order lost");
    }
}
