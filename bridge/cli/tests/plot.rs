//! `write_figures` on synthetic runs (two fingers `left`/`right` on a disc: forces converging to
//! their desired values, α to 0, θ to a target; the left tip slips twice, the right one is off
//! once; a link contact with outlandish values that the figures must ignore), checked by decoding
//! the PNGs it writes and reading the SVGs' text; and the angle convention of the figures of a
//! real `handsim run` of paper 000's orientation law, from the series they plot.

mod common;

use std::collections::HashSet;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::time::Duration;

use handsim_schemas::{
    ContactMode, ContactTruth, Description, EnergyTruth, FingerDescription, GroundTruth, ObjectGeometry, ObjectKind,
    ObjectTruth, Sensors,
};
use handsim_view::plot::{self, write_figures, Format, PlotError, SERIES_COLOURS_RGB};

const PERIOD_NS: u64 = 1_000_000;
const THETA_TARGET_RAD: f64 = -0.2;
/// The left tip slips over these times [s]; 0.7 s of slip in all.
const LEFT_SLIP_S: [std::ops::Range<f64>; 2] = [0.5..1.0, 1.8..2.0];
/// The right tip is off (not touching) over this time [s].
const RIGHT_OFF_S: std::ops::Range<f64> = 2.2..2.5;
/// The tip contacts' indices in `GroundTruth::contacts` (a link contact comes first).
const LEFT_TIP: usize = 1;

fn description(object: ObjectKind) -> Description {
    let finger = |name: &str| FingerDescription {
        name: name.into(),
        joints: (1..=4).map(|j| format!("{name}_q{j}")).collect(),
        dof: 4,
        tip_radius_m: 0.02,
    };
    Description {
        schema_version: handsim_schemas::SCHEMA_VERSION,
        session: "test".into(),
        scenario: "synthetic_grasp".into(),
        control_period_ns: PERIOD_NS,
        fingers: vec![finger("left"), finger("right")],
        joint_count: 8,
        object,
        object_geometry: ObjectGeometry {
            radius_m: Some(0.05),
            faces: vec![],
        },
        sensors: Sensors::default(),
        space: handsim_schemas::Space::Planar,
        instance: "test".into(),
    }
}

/// `steps` ground truths 1 ms apart; the law's signals from step 1 on, as the plant records them.
fn run(steps: u64, with_object: bool) -> Vec<GroundTruth> {
    (0..steps)
        .map(|k| {
            let t_s = (k * PERIOD_NS) as f64 * 1e-9;
            let decay = |tau_s: f64| (-t_s / tau_s).exp();
            let f_d_n = 2.5;
            let lambda_d_n = 0.1;
            let contact = |finger: &str, f_n: f64, lambda_n: f64, alpha_rad: f64| {
                let slipping = finger == "left" && LEFT_SLIP_S.iter().any(|r| r.contains(&t_s));
                let off = finger == "right" && RIGHT_OFF_S.contains(&t_s);
                ContactTruth {
                    finger: finger.into(),
                    in_contact: !off,
                    normal_force_n: f_n,
                    tangential_force_n: lambda_n,
                    alpha_rad,
                    // Kinetic over static while slipping; the ratio of the forces otherwise.
                    friction_cone_ratio: if slipping { 0.75 } else { lambda_n.abs() / (0.8 * f_n) },
                    slip_velocity_m_per_s: if slipping {
                        0.02 * (1.0 + (9.0 * t_s).sin())
                    } else {
                        0.0
                    },
                    mode: match (off, slipping) {
                        (true, _) => ContactMode::Off,
                        (false, true) => ContactMode::Slip,
                        (false, false) => ContactMode::Stick,
                    },
                    ..ContactTruth::default()
                }
            };
            // Link 1 of the left finger, listed before the tips: the figures plot tips only.
            let link_contact = ContactTruth {
                finger: "left".into(),
                link: Some(1),
                along_link_m: 0.03,
                in_contact: true,
                normal_force_n: 100.0,
                tangential_force_n: 50.0,
                alpha_rad: 5.0,
                friction_cone_ratio: 5.0,
                slip_velocity_m_per_s: 10.0,
                mode: ContactMode::Slip,
                ..ContactTruth::default()
            };
            let theta_rad = THETA_TARGET_RAD + 0.4 * decay(0.6);
            let theta_hat_rad = theta_rad + 0.05 * decay(1.0);
            let signals = if k == 0 {
                vec![]
            } else {
                vec![
                    ("f_d_left_n".to_owned(), f_d_n),
                    ("f_d_right_n".to_owned(), f_d_n),
                    ("lambda_d_left_n".to_owned(), lambda_d_n),
                    ("lambda_d_right_n".to_owned(), lambda_d_n),
                    ("theta_hat_rad".to_owned(), theta_hat_rad),
                    ("delta_theta_bar_rad".to_owned(), theta_hat_rad - THETA_TARGET_RAD),
                ]
            };
            GroundTruth {
                k,
                time_ns: k * PERIOD_NS,
                object: with_object.then_some(ObjectTruth {
                    position_m: [0.075 + 0.01 * decay(0.5), 0.155 - 0.005 * decay(0.3)],
                    // The plant's angle is counter-clockwise; θ, θ̂ and the target are the
                    // papers' clockwise ones.
                    angle_rad: -theta_rad,
                    ..ObjectTruth::default()
                }),
                contacts: vec![
                    link_contact,
                    contact(
                        "left",
                        f_d_n + 1.5 * decay(0.4) * (2.0 * PI * t_s).cos(),
                        lambda_d_n + 0.5 * decay(0.8),
                        0.3 * decay(0.5),
                    ),
                    contact(
                        "right",
                        f_d_n - 1.0 * decay(0.5),
                        lambda_d_n - 0.3 * decay(0.8),
                        -0.2 * decay(0.8),
                    ),
                ],
                energy: EnergyTruth {
                    kinetic_j: 0.01 * decay(0.3),
                    gravity_j: 0.002 * (1.0 - decay(1.0)),
                    elastic_j: 0.004 + 0.002 * decay(0.4),
                    total_j: 0.006 + 0.01 * decay(0.3),
                    ..EnergyTruth::default()
                },
                signals,
                ..GroundTruth::default()
            }
        })
        .collect()
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("plot").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

struct Image {
    width: u32,
    height: u32,
    rgb: Vec<[u8; 3]>,
}

impl Image {
    fn decode(path: &Path) -> Image {
        let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut reader = png::Decoder::new(file).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        let rgb = buf[..info.buffer_size()]
            .chunks(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        Image {
            width: info.width,
            height: info.height,
            rgb,
        }
    }

    /// Text, axes, grid and curves drawn: many colours (anti-aliased text), a fair share of ink.
    fn assert_not_blank(&self, what: &str) {
        let colours: HashSet<[u8; 3]> = self.rgb.iter().copied().collect();
        let ink = self.rgb.iter().filter(|&&p| p != [255, 255, 255]).count();
        assert!(colours.len() >= 50, "{what}: {} colours", colours.len());
        let ink_fraction = ink as f64 / self.rgb.len() as f64;
        assert!(ink_fraction > 0.03, "{what}: ink fraction {ink_fraction}");
    }

    /// Columns and rows holding pixels of exactly this colour, in the rows `rows`.
    fn extent_px(&self, (r, g, b): (u8, u8, u8), rows: std::ops::Range<u32>) -> (usize, usize) {
        let mut columns = HashSet::new();
        let mut lines = HashSet::new();
        for (i, p) in self.rgb.iter().enumerate() {
            let (x, y) = (i as u32 % self.width, i as u32 / self.width);
            if *p == [r, g, b] && rows.contains(&y) {
                columns.insert(x);
                lines.insert(y);
            }
        }
        (columns.len(), lines.len())
    }

    /// Columns a dashed curve of this colour spans in the rows `rows`: its columns with the
    /// gaps between dashes (up to 8 px) counted in, a longer gap left out.
    fn dashed_columns(&self, (r, g, b): (u8, u8, u8), rows: std::ops::Range<u32>) -> usize {
        let columns: Vec<u32> = (0..self.width)
            .filter(|&x| {
                rows.clone()
                    .any(|y| self.rgb[(y * self.width + x) as usize] == [r, g, b])
            })
            .collect();
        let gaps_filled: u32 = columns
            .windows(2)
            .map(|w| w[1] - w[0] - 1)
            .filter(|&gap| gap <= 8)
            .sum();
        columns.len() + gaps_filled as usize
    }
}

/// The first series of the top panel is drawn across the time axis and over most of the panel's
/// height (it converges from far off): the data reached the axes and set their ranges.
fn assert_top_series_fills_its_panel(image: &Image, panels: u32, what: &str) {
    let (columns, rows) = image.extent_px(SERIES_COLOURS_RGB[0], 0..image.height / panels);
    assert!(
        columns as f64 > 0.6 * image.width as f64,
        "{what}: curve spans {columns} columns"
    );
    assert!(rows > 100, "{what}: curve spans {rows} rows");
}

#[test]
fn a_grasp_run_gives_every_figure_with_its_curves() {
    let dir = fresh_dir("grasp");
    let figures = write_figures(&description(ObjectKind::Disc), &run(3000, true), &dir, Format::Png).unwrap();
    let names: Vec<&str> = figures.iter().map(|f| f.name).collect();
    assert_eq!(names, ["forces", "alpha", "object", "theta", "energy", "slip"]);
    for figure in &figures {
        assert_eq!(figure.path, dir.join(format!("{}.png", figure.name)));
        let image = Image::decode(&figure.path);
        image.assert_not_blank(figure.name);
        // Every figure's first panel shows its first series in the first colour.
        let (columns, _) = image.extent_px(SERIES_COLOURS_RGB[0], 0..image.height);
        assert!(columns > 500, "{}: first series spans {columns} columns", figure.name);
    }
    let forces = Image::decode(&dir.join("forces.png"));
    assert_top_series_fills_its_panel(&forces, 2, "forces");
    // Both fingers are drawn, in both panels (f and λ).
    for (i, colour) in SERIES_COLOURS_RGB[..2].iter().enumerate() {
        for half in [0..forces.height / 2, forces.height / 2..forces.height] {
            let (columns, _) = forces.extent_px(*colour, half.clone());
            assert!(columns > 500, "forces, finger {i}, rows {half:?}: {columns} columns");
        }
    }
    // θ and θ̂ in the first panel of theta.png.
    let theta = Image::decode(&dir.join("theta.png"));
    let (columns, _) = theta.extent_px(SERIES_COLOURS_RGB[1], 0..theta.height / 2);
    assert!(columns > 500, "theta: θ̂ spans {columns} columns");
    assert_eq!(
        Image::decode(&dir.join("object.png")).height,
        40 + 3 * 280,
        "one panel per coordinate"
    );
}

#[test]
fn an_empty_run_is_a_typed_error_and_writes_nothing() {
    let dir = fresh_dir("empty");
    let err = write_figures(&description(ObjectKind::Disc), &[], &dir, Format::Png).unwrap_err();
    assert!(matches!(err, PlotError::EmptyRun), "{err}");
    assert!(!dir.exists());
    let spatial = Description {
        space: handsim_schemas::Space::Spatial,
        ..description(ObjectKind::Sphere)
    };
    let err = write_figures(&spatial, &[], &dir, Format::Png).unwrap_err();
    assert!(matches!(err, PlotError::Spatial), "{err}");
    assert!(!dir.exists());
}

#[test]
fn a_run_without_object_has_no_object_figure() {
    let dir = fresh_dir("no_object");
    let mut truths = run(500, false);
    for t in &mut truths {
        t.signals.retain(|(name, _)| !name.contains("theta"));
    }
    let figures = write_figures(&description(ObjectKind::None), &truths, &dir, Format::Png).unwrap();
    let names: Vec<&str> = figures.iter().map(|f| f.name).collect();
    assert_eq!(names, ["forces", "alpha", "energy", "slip"]);
    assert!(!dir.join("object.png").exists());
    assert!(!dir.join("theta.png").exists());
}

#[test]
fn a_run_without_contacts_has_no_contact_figures() {
    let dir = fresh_dir("no_contacts");
    let mut truths = run(500, true);
    for t in &mut truths {
        t.contacts.clear();
    }
    let figures = write_figures(&description(ObjectKind::Disc), &truths, &dir, Format::Png).unwrap();
    let names: Vec<&str> = figures.iter().map(|f| f.name).collect();
    assert_eq!(names, ["object", "theta", "energy"]);
    assert!(!dir.join("slip.png").exists());
}

/// A pixel of the left tip's shading (its blue at low opacity over the white background or the
/// light-grey grid): neutral grey plus a little blue, far less than the curve itself.
fn is_left_shade(p: [u8; 3]) -> bool {
    let blue_over_red = p[2] as i32 - p[0] as i32;
    (15..=45).contains(&blue_over_red) && p[2] < 250
}

#[test]
fn the_slip_figure_shades_the_slip_intervals_and_draws_the_cone_limit() {
    let dir = fresh_dir("slip");
    write_figures(&description(ObjectKind::Disc), &run(3000, true), &dir, Format::Png).unwrap();
    let path = dir.join("slip.png");
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size > 10_000, "slip.png: {size} bytes");
    let image = Image::decode(&path);
    assert_eq!((image.width, image.height), (1000, 40 + 2 * 280), "two panels");
    image.assert_not_blank("slip");
    let top = 40..40 + 280;
    let bottom = 40 + 280..image.height;
    let pixel = |x: u32, y: u32| image.rgb[(y * image.width + x) as usize];

    // The shading: columns mostly tinted with the left tip's colour, in both panels, over the
    // 0.7 s of slip of a 3 s run (plot area ≈ 880 px wide: ≈ 205 columns).
    for (panel, rows) in [("top", top.clone()), ("bottom", bottom.clone())] {
        let shaded_columns = (0..image.width)
            .filter(|&x| rows.clone().filter(|&y| is_left_shade(pixel(x, y))).count() > 120)
            .count();
        assert!(
            (170..=240).contains(&shaded_columns),
            "{panel} panel: {shaded_columns} shaded columns"
        );
    }
    // Both tips' curves (apart in the cone-ratio panel; at 0 m/s the right one, dashed, lies on
    // the left one outside the slips); the right one has a gap (0.3 s off: ≈ 88 columns).
    let (left, _) = image.extent_px(SERIES_COLOURS_RGB[0], bottom.clone());
    let right = image.dashed_columns(SERIES_COLOURS_RGB[1], bottom.clone());
    assert!(left > 800, "left tip spans {left} columns");
    assert!(
        right > 600 && right + 60 < left,
        "right tip spans {right} columns, left {left}"
    );
    let right = image.dashed_columns(SERIES_COLOURS_RGB[1], top.clone());
    assert!(
        right > 600 && right < 820,
        "right tip's slip velocity spans {right} columns"
    );
    // The slip velocity rises to its peak while slipping: the curve fills the top panel's height.
    let (_, rows) = image.extent_px(SERIES_COLOURS_RGB[0], top);
    assert!(rows > 100, "slip velocity spans {rows} rows");
    // The cone limit: a dashed black row in the bottom panel (many 6–10 px black dashes).
    let dashes_in_row = |y: u32| {
        let mut dashes = 0;
        let mut run = 0;
        for x in 0..=image.width {
            if x < image.width && pixel(x, y) == [0, 0, 0] {
                run += 1;
            } else {
                if (6..=10).contains(&run) {
                    dashes += 1;
                }
                run = 0;
            }
        }
        dashes
    };
    let most = bottom.map(dashes_in_row).max().unwrap();
    assert!(most >= 40, "the dashed cone limit: at most {most} dashes in a row");
}

#[test]
fn non_finite_samples_are_skipped_and_leave_the_axis_ranges_alone() {
    let dir = fresh_dir("non_finite");
    let mut truths = run(3000, true);
    truths[1500].contacts[LEFT_TIP].normal_force_n = f64::INFINITY;
    truths[1600].contacts[LEFT_TIP].normal_force_n = f64::NAN;
    truths[1700].contacts[LEFT_TIP].alpha_rad = f64::NEG_INFINITY;
    truths[1800].contacts[LEFT_TIP].friction_cone_ratio = f64::INFINITY;
    truths[10].object.as_mut().unwrap().position_m[0] = f64::NAN;
    // plotters loops forever on an infinite axis range: a hang here must fail, not stall CI.
    let (done, outcome) = std::sync::mpsc::channel();
    let out_dir = dir.clone();
    std::thread::spawn(move || {
        done.send(write_figures(
            &description(ObjectKind::Disc),
            &truths,
            &out_dir,
            Format::Png,
        ))
    });
    let figures = outcome
        .recv_timeout(Duration::from_secs(60))
        .expect("write_figures hung")
        .unwrap();
    assert_eq!(figures.len(), 6);
    // An infinite sample in the range would squash the curve into one row (or fail to draw).
    assert_top_series_fills_its_panel(&Image::decode(&dir.join("forces.png")), 2, "forces");
    assert_top_series_fills_its_panel(&Image::decode(&dir.join("alpha.png")), 1, "alpha");
    assert_top_series_fills_its_panel(&Image::decode(&dir.join("object.png")), 3, "object");
}

#[test]
fn a_series_without_any_finite_sample_is_a_typed_error() {
    let dir = fresh_dir("nan_only");
    let mut truths = run(300, true);
    for t in &mut truths {
        for (name, value) in &mut t.signals {
            if name == "theta_hat_rad" {
                *value = f64::NAN;
            }
        }
    }
    let err = write_figures(&description(ObjectKind::Disc), &truths, &dir, Format::Png).unwrap_err();
    match &err {
        PlotError::NoFiniteSample { figure, series, .. } => {
            assert_eq!(*figure, "theta");
            assert!(series.starts_with("θ_hat"), "{series}");
        }
        other => panic!("unexpected error: {other}"),
    }
    assert!(!dir.join("forces.png").exists(), "checked before writing");
}

#[test]
fn a_write_failure_names_the_file() {
    let dir = fresh_dir("unwritable");
    let blocker = dir.join("alpha.png");
    std::fs::create_dir_all(&blocker).unwrap();
    let err = write_figures(&description(ObjectKind::Disc), &run(100, true), &dir, Format::Png).unwrap_err();
    match &err {
        PlotError::Write { path, .. } => assert_eq!(path, &blocker),
        other => panic!("unexpected error: {other}"),
    }
    assert!(err.to_string().contains("alpha.png"), "{err}");
}

#[test]
fn a_long_run_keeps_a_one_step_spike() {
    let dir = fresh_dir("long");
    let mut truths = run(80_000, true);
    // One step of 80 000, after the transient: decimation by stride would likely drop it.
    truths[54_333].contacts[LEFT_TIP].normal_force_n += 3.0;
    let figures = write_figures(&description(ObjectKind::Disc), &truths, &dir, Format::Png).unwrap();
    assert_eq!(figures.len(), 6);
    let forces = Image::decode(&dir.join("forces.png"));
    forces.assert_not_blank("forces");
    // The spike is a vertical stroke in the right half of the top panel (the converged curves
    // there are flat: one stroke width per column).
    let (r, g, b) = SERIES_COLOURS_RGB[0];
    let tallest_px = (forces.width / 2..forces.width)
        .map(|x| {
            (0..forces.height / 2)
                .filter(|&y| forces.rgb[(y * forces.width + x) as usize] == [r, g, b])
                .count()
        })
        .max()
        .unwrap();
    assert!(tallest_px > 50, "tallest stroke of the left finger: {tallest_px} px");
}

/// The contents of an SVG's `<text>` elements, trimmed.
fn svg_texts(svg: &str) -> Vec<&str> {
    svg.split("<text")
        .skip(1)
        .filter_map(|element| {
            let (_, rest) = element.split_once('>')?;
            Some(rest.split_once("</text>")?.0.trim())
        })
        .collect()
}

#[test]
fn svg_figures_are_vector_files_whose_axes_state_units_and_the_angle_convention() {
    let dir = fresh_dir("svg");
    let figures = write_figures(&description(ObjectKind::Disc), &run(3000, true), &dir, Format::Svg).unwrap();
    assert_eq!(figures.len(), 6);
    let text = |name: &str| std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
    for figure in &figures {
        assert_eq!(figure.path, dir.join(format!("{}.svg", figure.name)));
        let svg = text(figure.name);
        assert!(
            svg.trim_start().starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{}",
            figure.name
        );
        assert!(
            svg_texts(&svg).contains(&"t [s]"),
            "{}: no time axis label",
            figure.name
        );
        // Curves are paths, not a pasted raster.
        assert!(svg.matches("<polyline").count() > 100, "{}", figure.name);
        assert!(!svg.contains("<image"), "{}", figure.name);
    }
    assert!(!dir.join("forces.png").exists());
    // One convention per figure, stated on the axis.
    let labels = |name: &str| {
        svg_texts(&text(name))
            .into_iter()
            .map(str::to_owned)
            .collect::<Vec<_>>()
    };
    let has = |name: &str, label: &str| {
        let found = labels(name);
        assert!(
            found.iter().any(|l| l == label),
            "{name}.svg: no {label:?} in {found:?}"
        );
    };
    has("object", "θ (clockwise, paper) [rad]");
    has("theta", "θ, θ_hat (clockwise, paper) [rad]");
    has("theta", "Δθ_bar (clockwise, paper) [rad]");
    has("forces", "f_i − f_d,i [N]");
    has("energy", "E [J]");
}

/// Pearson's correlation of two equally long series.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (ma, mb) = (mean(a), mean(b));
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let var = |v: &[f64], m: f64| v.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    cov / (var(a, ma) * var(b, mb)).sqrt()
}

#[test]
fn the_angles_of_a_real_run_share_one_convention_in_and_across_figures() {
    // Paper 000's orientation law for 1 s: the object turns, θ̂ follows it.
    let dir = common::temp_dir("plot-orientation");
    let scenario = common::shortened("paper000-fig08-09-orientation", &dir, 1.0);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_handsim"))
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--quiet")
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "handsim run: {status}");
    let log = handsim_log::read(&dir.join("out/run.mcap")).unwrap();
    let (description, truths) = handsim_log::replay::ground_truths(&log).unwrap();
    let plotted = plot::plotted_series(&description, &truths).unwrap();
    let find = |figure: &str, label: &str| {
        plotted
            .iter()
            .find(|s| s.figure == figure && s.label == label)
            .unwrap_or_else(|| panic!("{figure}: no series {label}"))
    };
    let (theta, theta_hat) = (find("theta", "θ"), find("theta", "θ_hat (estimate)"));
    assert_eq!(theta.y_label, "θ, θ_hat (clockwise, paper) [rad]");
    // θ̂ starts with the law's first command (step 1): compare from there, as changes from
    // their first common sample (θ̂ is the tips' line, θ the object's: offset, not opposite).
    let theta_by_time: std::collections::HashMap<u64, f64> = theta
        .points
        .iter()
        .map(|&(t, v)| ((t * 1e9).round() as u64, v))
        .collect();
    let pairs: Vec<(f64, f64)> = theta_hat
        .points
        .iter()
        .filter_map(|&(t, v)| Some((*theta_by_time.get(&((t * 1e9).round() as u64))?, v)))
        .collect();
    assert!(pairs.len() > 1000, "{} common samples", pairs.len());
    let (theta0, hat0) = pairs[0];
    let swing = pairs.iter().map(|(a, _)| (a - theta0).abs()).fold(0.0, f64::max);
    assert!(
        swing > 0.02,
        "the object hardly turns ({swing} rad): the test shows nothing"
    );
    let d_theta: Vec<f64> = pairs.iter().map(|(a, _)| a - theta0).collect();
    let d_hat: Vec<f64> = pairs.iter().map(|(_, b)| b - hat0).collect();
    let r = correlation(&d_theta, &d_hat);
    assert!(
        r > 0.9,
        "θ and θ̂ turn apart: correlation {r} (opposite conventions give ≈ −1)"
    );
    // Δθ̄ = θ̂ − θ_d in the same convention as θ̂ (θ_d constant).
    let delta = find("theta", "Δθ_bar");
    let hat: Vec<f64> = theta_hat.points.iter().map(|p| p.1).collect();
    let del: Vec<f64> = delta.points.iter().map(|p| p.1).collect();
    assert!(correlation(&hat, &del) > 0.999, "Δθ̄ against θ̂");
    // The object figure's θ is the theta figure's, on an axis saying so.
    let object_theta = find("object", "θ");
    assert_eq!(object_theta.y_label, "θ (clockwise, paper) [rad]");
    assert_eq!(object_theta.points, theta.points);
}
