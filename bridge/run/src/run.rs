//! The in-process run: plant and controller in one loop, lockstep by construction.
//!
//! For `k = 0 … steps`: the state of step `k` (only what the sensors allow, the very message a
//! plant service publishes) ⇒ the active law ⇒ torques; record row `k`; if `k < steps`,
//! advance the plant one control period with the torques held. Written once for every plant
//! kind ([`PlantKind`]). Time is simulation time (integer ns); the wall clock only
//! measures the run for the summary and is never given to the plant or the controller.
//!
//! A plant or controller error stops the run; everything recorded so far is still written
//! and the error ([`RunError::Stopped`]) carries the partial result.

use std::io;
use std::path::PathBuf;
use std::time::Instant;

use handsim_scenario::any::Header;
use handsim_scenario::{
    AnyScenario, Expectation, InitialProjection, KindVisitor, LawError, PlantKind, RecordedReport, RowLayout, Scenario,
    ScenarioError, SimPlant,
};
use thiserror::Error;

use crate::output::{self, CsvSink, Summary};
use crate::record::{RecordOptions, Recorder, RecorderError, RowSink};

/// How to run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunOptions {
    /// Write `trajectory.csv` and `summary.json` here (created if needed); `None`: write nothing.
    pub out_dir: Option<PathBuf>,
    /// Write every N-th row (and the last); expectations still see every step. 0 counts as 1.
    pub record_every: u64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            out_dir: None,
            record_every: 1,
        }
    }
}

/// Passed to the progress callback after every recorded step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub step: u64,
    pub steps: u64,
    pub time_ns: u64,
}

/// A finished (or stopped) run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    pub summary: Summary,
    /// Where the outputs were written.
    pub out_dir: Option<PathBuf>,
}

impl RunResult {
    /// No error and every expectation passed.
    pub fn passed(&self) -> bool {
        self.summary.passed
    }

    pub fn trajectory_path(&self) -> Option<PathBuf> {
        self.out_dir.as_ref().map(|d| d.join(output::TRAJECTORY_FILE))
    }

    pub fn summary_path(&self) -> Option<PathBuf> {
        self.out_dir.as_ref().map(|d| d.join(output::SUMMARY_FILE))
    }
}

/// What stopped a run mid-way.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StepFailure {
    #[error("plant: {0}")]
    Plant(String),
    #[error("controller: {0}")]
    Controller(LawError),
}

#[derive(Debug, Error)]
pub enum RunError {
    /// The plant or controller could not be built.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The recorder could not start (an expectation names a signal that is not recorded).
    #[error("{0}")]
    Recorder(RecorderError),
    #[error("{}: {source}", path.display())]
    Output { path: PathBuf, source: io::Error },
    /// A plant or controller error at step `step`; outputs up to it were written.
    #[error("the run stopped at step {step} (t = {time_s} s): {failure}")]
    Stopped {
        step: u64,
        time_s: f64,
        failure: StepFailure,
        result: Box<RunResult>,
    },
}

impl RunError {
    /// The partial result of a stopped run.
    pub fn partial(&self) -> Option<&RunResult> {
        match self {
            RunError::Stopped { result, .. } => Some(result),
            _ => None,
        }
    }
}

/// Runs `scenario` with plant and controller in this process.
///
/// Every controller the scenario names is built; only the active one answers. A
/// `[[schedule]]` entry takes effect at the first step boundary at or after its time (one
/// entry per boundary, as the plant service does), and the new controller is reset when it
/// takes over.
pub fn run_in_process<K: PlantKind, F: FnMut(&Progress)>(
    scenario: &Scenario<K>,
    options: &RunOptions,
    mut progress: F,
) -> Result<RunResult, RunError> {
    let mut plant = scenario.build_plant()?;
    let ids = scenario.controller_ids();
    let mut laws = ids
        .iter()
        .map(|id| scenario.build_law(id))
        .collect::<Result<Vec<_>, _>>()?;
    let mut schedule = scenario.schedule.clone();
    let mut active = 0;
    laws[active].reset();
    let mut recorder = start_recorder(scenario.layout(&plant), &scenario.expectations, options)?;
    let steps = scenario.timing.steps;
    let period_ns = scenario.timing.control_period_ns;
    let mut torques = vec![0.0; plant.joint_count()];
    let mut signals = Vec::new();
    let mut failure: Option<(u64, u64, StepFailure)> = None;
    let start = Instant::now();
    let mut k = 0;
    loop {
        let time_ns = plant.report().time_ns();
        if let Some(i) = schedule.iter().position(|e| e.at_ns <= time_ns) {
            let entry = schedule.remove(i);
            let next = ids.iter().position(|id| *id == entry.controller).unwrap_or(active);
            if next != active {
                active = next;
                laws[active].reset();
            }
        }
        let state = plant.state(scenario.sensors, &ids[active]);
        let answered = laws[active].answer(&state, &mut torques, &mut signals);
        if answered.is_err() {
            torques.fill(handsim_scenario::kind::ABSENT);
            signals.clear();
        }
        recorder
            .record(plant.report(), &torques, &signals)
            .map_err(output_error(options))?;
        progress(&Progress {
            step: k,
            steps,
            time_ns,
        });
        if let Err(e) = answered {
            failure = Some((k, time_ns, StepFailure::Controller(e)));
            break;
        }
        if k == steps {
            break;
        }
        if let Err(e) = plant.advance(period_ns, &torques) {
            failure = Some((k, time_ns, StepFailure::Plant(e)));
            break;
        }
        k += 1;
    }
    let projection = plant.initial_projection();
    finish(scenario.into(), recorder, start.elapsed(), failure, projection, options)
}

/// [`run_in_process`] for a scenario of any kind.
pub fn run_any<F: FnMut(&Progress)>(
    scenario: &AnyScenario,
    options: &RunOptions,
    progress: F,
) -> Result<RunResult, RunError> {
    struct InProcess<'a, F>(&'a RunOptions, F);
    impl<F: FnMut(&Progress)> KindVisitor for InProcess<'_, F> {
        type Output = Result<RunResult, RunError>;
        fn visit<K: PlantKind>(self, scenario: &Scenario<K>) -> Self::Output {
            run_in_process(scenario, self.0, self.1)
        }
    }
    scenario.visit(InProcess(options, progress))
}

/// Why a recorder could not start.
#[derive(Debug, Error)]
pub enum RecorderStartError {
    #[error("{}: {source}", path.display())]
    Output { path: PathBuf, source: io::Error },
    /// An expectation names a signal that is not recorded.
    #[error("{0}")]
    Recorder(RecorderError),
}

impl From<RecorderStartError> for RunError {
    fn from(e: RecorderStartError) -> Self {
        match e {
            RecorderStartError::Output { path, source } => RunError::Output { path, source },
            RecorderStartError::Recorder(e) => RunError::Recorder(e),
        }
    }
}

/// `options.out_dir` created, and a recorder for `layout` writing `trajectory.csv` there.
pub fn start_recorder<L: RowLayout>(
    layout: L,
    expectations: &[Expectation],
    options: &RunOptions,
) -> Result<Recorder<L>, RecorderStartError> {
    let output = |path: PathBuf| move |source| RecorderStartError::Output { path, source };
    if let Some(dir) = &options.out_dir {
        output::create_out_dir(dir).map_err(output(dir.clone()))?;
    }
    let trajectory = trajectory_path(options);
    let sink: Option<Box<dyn RowSink>> = match &trajectory {
        Some(path) => Some(Box::new(CsvSink::create(path).map_err(output(path.clone()))?)),
        None => None,
    };
    let record_options = RecordOptions {
        record_every: options.record_every.max(1),
    };
    Recorder::new(layout, expectations, record_options, sink).map_err(|e| match e {
        RecorderError::Io(source) => output(trajectory.unwrap_or_default())(source),
        e => RecorderStartError::Recorder(e),
    })
}

fn trajectory_path(options: &RunOptions) -> Option<PathBuf> {
    options.out_dir.as_ref().map(|d| d.join(output::TRAJECTORY_FILE))
}

/// An I/O error on the trajectory file ⇒ the run error naming it.
pub fn output_error(options: &RunOptions) -> impl Fn(io::Error) -> RunError + '_ {
    move |source| RunError::Output {
        path: trajectory_path(options).unwrap_or_default(),
        source,
    }
}

/// The recording closed, summary.json written, and the result (or the failure that stopped
/// the run, carrying it).
pub fn finish<L: RowLayout>(
    header: Header<'_>,
    recorder: Recorder<L>,
    wall: std::time::Duration,
    failure: Option<(u64, u64, StepFailure)>,
    initial_projection: InitialProjection,
    options: &RunOptions,
) -> Result<RunResult, RunError> {
    let recording = recorder.finish().map_err(output_error(options))?;
    let error = failure
        .as_ref()
        .map(|(step, time_ns, f)| format!("step {step} (t = {} s): {f}", *time_ns as f64 / 1e9));
    let mut summary = Summary::new(header, &recording, wall, error);
    summary.initial_projection = initial_projection;
    let out_dir = options.out_dir.clone();
    if let Some(dir) = &out_dir {
        output::write_summary(dir, &summary).map_err(|source| RunError::Output {
            path: dir.join(output::SUMMARY_FILE),
            source,
        })?;
    }
    let result = RunResult { summary, out_dir };
    match failure {
        None => Ok(result),
        Some((step, time_ns, failure)) => Err(RunError::Stopped {
            step,
            time_s: time_ns as f64 / 1e9,
            failure,
            result: Box::new(result),
        }),
    }
}

#[cfg(test)]
mod tests {
    use handsim_scenario::expect::{DeclaredOutcome, Outcome};

    use super::*;

    /// A one-link pendulum swinging down from q1 = 0.75 rad under zero torque, with a check
    /// that holds (`expect[0]`).
    const PENDULUM: &str = r#"description = "one-link pendulum"

[model]
gravity_m_per_s2 = 9.81

[[model.fingers]]
name = "finger"
base_m = [0.0, 0.0]
tip_radius_m = 0.02

[[model.fingers.links]]
length_m = 0.1
com_m = 0.045
mass_kg = 0.5
inertia_kgm2 = 6.5e-4

[initial]
q_rad = [[0.75]]

[controller]
law = "zero"

[timing]
control_period_s = 0.001
duration_s = 0.01

[[expect]]
signal = "energy.input_work_j"
max_abs = 1e-12
"#;

    const DEVIATION: &str = "the idealised plant lets the link pass through the object";

    /// The pendulum plus `entries` (TOML `[[expect]]` tables), run in memory.
    fn run(entries: &str) -> RunResult {
        let scenario = AnyScenario::from_source(format!("{PENDULUM}\n{entries}"), "pendulum.toml").unwrap();
        run_any(&scenario, &RunOptions::default(), |_| {}).unwrap()
    }

    /// q1 starts at 0.75 rad: `max = 0.0` is violated from the first sample.
    fn violated(outcome: &str) -> String {
        format!("[[expect]]\nsignal = \"finger.q1_rad\"\nmax = 0.0\n{outcome}\n")
    }

    fn deviates() -> String {
        format!("outcome = \"deviates\"\ndeviation = \"{DEVIATION}\"")
    }

    #[test]
    fn a_pass_entry_whose_bound_fails_fails_the_scenario() {
        let r = run(&violated(""));
        let s = &r.summary;
        assert!(!r.passed() && !s.passed);
        let e = &s.expectations[1];
        assert_eq!(
            (e.outcome, e.bounds_met, e.passed),
            (Outcome::Fail, false, false),
            "{e:?}"
        );
        let counts = s.expectation_counts;
        assert_eq!((counts.total, counts.pass, counts.deviates, counts.fail), (2, 1, 0, 1));
        let table = s.table();
        assert!(table.contains("  FAIL  finger.q1_rad max 0e0: "), "{table}");
        assert!(table.contains("FAILED: 1/2 expectations passed\n"), "{table}");
    }

    #[test]
    fn a_declared_deviation_that_holds_passes_the_scenario() {
        let r = run(&violated(&deviates()));
        let s = &r.summary;
        assert!(r.passed() && s.passed, "{}", s.table());
        let e = &s.expectations[1];
        assert_eq!(
            (e.outcome, e.bounds_met, e.passed),
            (Outcome::Deviates, false, true),
            "{e:?}"
        );
        assert_eq!(
            (e.declared, e.deviation.as_deref()),
            (DeclaredOutcome::Deviates, Some(DEVIATION))
        );
        let counts = s.expectation_counts;
        assert_eq!((counts.total, counts.pass, counts.deviates, counts.fail), (2, 1, 1, 0));
        let table = s.table();
        assert!(table.contains("  DEVIATES  finger.q1_rad max 0e0: "), "{table}");
        assert!(table.contains(&format!("\n      deviation: {DEVIATION}\n")), "{table}");
        assert!(
            table.contains("PASSED: 1/2 expectations passed, 1 deviate as declared\n"),
            "{table}"
        );
    }

    #[test]
    fn a_claim_that_holds_is_printed_reproduced_with_its_sentence_and_counted() {
        let claim = "[[expect]]\nsignal = \"finger.q1_rad\"\nmax = 1.0\n\
                     claim = \"the joint stays below one radian\"\nsource = \"a test, Fig. 0\"\n";
        let r = run(claim);
        let s = &r.summary;
        assert!(r.passed() && s.passed, "{}", s.table());
        let counts = s.expectation_counts;
        assert_eq!((counts.total, counts.pass, counts.reproduced), (2, 2, 1));
        let table = s.table();
        assert!(table.contains("  REPRODUCED  finger.q1_rad max 1e0: "), "{table}");
        assert!(
            table.contains("\n      claim (a test, Fig. 0): “the joint stays below one radian”\n"),
            "{table}"
        );
        assert!(
            table.contains("PASSED: 2/2 expectations passed (1 of them papers' claims, REPRODUCED)\n"),
            "{table}"
        );
        // The same claim declared to deviate, with its bound violated: DEVIATES, not reproduced.
        let r = run(&format!(
            "{}claim = \"q1 stays at or below zero\"\nsource = \"a test\"\n",
            violated(&deviates())
        ));
        assert_eq!(r.summary.expectation_counts.reproduced, 0);
        assert!(r.summary.table().contains("  DEVIATES  finger.q1_rad max 0e0: "));
    }

    #[test]
    fn a_stale_declared_deviation_fails_the_scenario() {
        let stale = format!(
            "[[expect]]\nsignal = \"finger.q1_rad\"\nmin = -10.0\nmax = 10.0\n{}\n",
            deviates()
        );
        let r = run(&stale);
        let s = &r.summary;
        assert!(!r.passed() && !s.passed, "{}", s.table());
        for e in &s.expectations[1..] {
            assert_eq!(
                (e.outcome, e.bounds_met, e.passed),
                (Outcome::Fail, true, false),
                "{e:?}"
            );
            assert!(
                e.message.contains(
                    "declared to deviate but met its bounds: remove outcome = \"deviates\" or fix the scenario"
                ),
                "{}",
                e.message
            );
        }
        let table = s.table();
        assert!(table.contains("FAILED: 1/3 expectations passed\n"), "{table}");
        assert!(!table.contains("DEVIATES"), "{table}");
    }

    #[test]
    fn summary_json_reports_outcomes_and_counts() {
        let dir = std::env::temp_dir().join(format!("handsim-run-deviates-{}", std::process::id()));
        let scenario = AnyScenario::from_source(format!("{PENDULUM}\n{}", violated(&deviates())), "p.toml").unwrap();
        let options = RunOptions {
            out_dir: Some(dir.clone()),
            record_every: 1,
        };
        let r = run_any(&scenario, &options, |_| {}).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(r.summary_path().unwrap()).unwrap()).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(json["passed"], true);
        assert_eq!(
            json["expectation_counts"],
            serde_json::json!({"total": 2, "pass": 1, "deviates": 1, "fail": 0, "reproduced": 0})
        );
        let [ok, deviating] = json["expectations"].as_array().unwrap().as_slice() else {
            panic!("{json}")
        };
        assert_eq!(
            (&ok["outcome"], &ok["declared"], &ok["bounds_met"], &ok["passed"]),
            (&"pass".into(), &"pass".into(), &true.into(), &true.into())
        );
        assert_eq!(ok["deviation"], serde_json::Value::Null);
        assert_eq!(
            (
                &deviating["outcome"],
                &deviating["declared"],
                &deviating["bounds_met"],
                &deviating["passed"]
            ),
            (&"deviates".into(), &"deviates".into(), &false.into(), &true.into())
        );
        assert_eq!(deviating["deviation"], DEVIATION);
    }
}
