//! The reproduction report (`handsim report`, `REPRODUCTION.md`): the papers' claims that the
//! paper scenarios (`paper*.toml`) encode, with what handsim measured.
//!
//! Every `[[expect]]` entry with `claim` and `source` is one row of its paper's table (paper
//! `NNN` is the file name's `paperNNN-` prefix): its outcome (REPRODUCED, DEVIATES as declared,
//! or FAIL when not as declared), the check as encoded beside what the run measured (the
//! summary's message of each criterion), and the `deviation` note. Guards and other checks are
//! only counted, per scenario. The text depends on nothing but the runs' expectation results,
//! errors and file names (no time), so a report can be compared byte for byte:
//! the scenario tests render it from their own runs and compare it with the shipped file.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use handsim_scenario::expect::{Outcome, Role};
use handsim_scenario::ExpectationResult;
use thiserror::Error;

use crate::batch::FileRun;

/// The report's file at the repository root.
pub const REPORT_FILE: &str = "REPRODUCTION.md";

/// A paper scenario: a `paper*.toml` file.
fn is_paper_scenario(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "toml")
        && path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("paper"))
}

#[derive(Debug, Error)]
pub enum ReportError {
    #[error("reading the scenario directory {}: {source}", dir.display())]
    ReadDir { dir: PathBuf, source: std::io::Error },
}

/// The paper scenarios directly in `dir` (not in its subfolders), sorted by file name.
pub fn paper_scenarios(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let read_error = |source| ReportError::ReadDir {
        dir: dir.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read_error)? {
        let path = entry.map_err(read_error)?.path();
        if path.is_file() && is_paper_scenario(&path) {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// What the report reads of one scenario's run.
#[derive(Debug, Clone, Copy)]
pub struct ScenarioResults<'a> {
    /// The scenario file (its name gives the paper).
    pub path: &'a Path,
    /// The scenario's `name`.
    pub name: &'a str,
    /// Every criterion's result, in file order (empty when the file did not load).
    pub expectations: &'a [ExpectationResult],
    /// Why the run did not load, or stopped.
    pub error: Option<&'a str>,
}

/// How the report was produced, named by the last components of the paths so that the text
/// does not depend on where the command was run from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Invocation {
    pub scenario_dir: String,
    pub out: String,
}

impl Invocation {
    pub fn new(scenario_dir: &Path, out: &Path) -> Self {
        let last = |p: &Path| {
            p.components().next_back().map_or_else(
                || p.display().to_string(),
                |c| c.as_os_str().to_string_lossy().into_owned(),
            )
        };
        Self {
            scenario_dir: last(scenario_dir),
            out: last(out),
        }
    }

    /// The command line that writes the report.
    pub fn command(&self) -> String {
        format!("handsim report {} --out {}", self.scenario_dir, self.out)
    }
}

/// How many claims of a paper (or a scenario) came out how, and what else was checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClaimCounts {
    pub scenarios: usize,
    pub claims: usize,
    pub reproduced: usize,
    pub deviates: usize,
    /// Claims not as their scenario declares.
    pub fail: usize,
    /// `guard = true` entries.
    pub guards: usize,
    /// Entries that are neither claims nor guards.
    pub checks: usize,
}

impl ClaimCounts {
    fn add(&mut self, other: &ClaimCounts) {
        self.scenarios += other.scenarios;
        self.claims += other.claims;
        self.reproduced += other.reproduced;
        self.deviates += other.deviates;
        self.fail += other.fail;
        self.guards += other.guards;
        self.checks += other.checks;
    }

    /// `"3 claims: 2 REPRODUCED, 1 DEVIATES"` (FAIL only when there are).
    pub fn line(&self) -> String {
        let noun = if self.claims == 1 { "claim" } else { "claims" };
        let mut out = format!(
            "{} {noun}: {} REPRODUCED, {} DEVIATES",
            self.claims, self.reproduced, self.deviates
        );
        if self.fail > 0 {
            let _ = write!(out, ", {} FAIL (not as declared)", self.fail);
        }
        out
    }
}

/// One claim: an `[[expect]]` entry with `claim` and `source`, all its criteria.
#[derive(Debug, Clone, PartialEq)]
struct ClaimRow {
    index: usize,
    source: String,
    claim: String,
    /// FAIL if any criterion is, else DEVIATES if any is, else PASS (REPRODUCED).
    outcome: Outcome,
    /// Each criterion as encoded: signal, key, bound, window.
    checks: Vec<String>,
    /// Each criterion's summary message.
    measured: Vec<String>,
    deviation: Option<String>,
}

impl ClaimRow {
    fn label(&self) -> &'static str {
        match self.outcome {
            Outcome::Pass => "REPRODUCED",
            other => other.label(),
        }
    }
}

#[derive(Debug, Clone)]
struct ScenarioRows {
    file_name: String,
    name: String,
    claims: Vec<ClaimRow>,
    counts: ClaimCounts,
    error: Option<String>,
}

impl ScenarioRows {
    fn new(s: &ScenarioResults<'_>) -> Self {
        // An entry's criteria are consecutive results with its index.
        let mut entries: Vec<Vec<&ExpectationResult>> = Vec::new();
        for r in s.expectations {
            match entries.last_mut() {
                Some(entry) if entry[0].index == r.index => entry.push(r),
                _ => entries.push(vec![r]),
            }
        }
        let mut counts = ClaimCounts {
            scenarios: 1,
            ..ClaimCounts::default()
        };
        let mut claims = Vec::new();
        for criteria in entries {
            let first = criteria[0];
            let (source, claim) = match &first.role {
                Role::Claim { source, claim } => (source, claim),
                Role::Guard => {
                    counts.guards += 1;
                    continue;
                }
                Role::Check => {
                    counts.checks += 1;
                    continue;
                }
            };
            let has = |o: Outcome| criteria.iter().any(|r| r.outcome == o);
            let outcome = if has(Outcome::Fail) {
                Outcome::Fail
            } else if has(Outcome::Deviates) {
                Outcome::Deviates
            } else {
                Outcome::Pass
            };
            counts.claims += 1;
            match outcome {
                Outcome::Pass => counts.reproduced += 1,
                Outcome::Deviates => counts.deviates += 1,
                Outcome::Fail => counts.fail += 1,
            }
            claims.push(ClaimRow {
                index: first.index,
                source: source.clone(),
                claim: claim.clone(),
                outcome,
                checks: criteria.iter().map(|r| encoded_check(r)).collect(),
                measured: criteria.iter().map(|r| r.message.clone()).collect(),
                deviation: first.deviation.clone(),
            });
        }
        Self {
            file_name: s
                .path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            name: s.name.to_string(),
            claims,
            counts,
            error: s.error.map(str::to_string),
        }
    }
}

/// A criterion as the scenario encodes it: `signal: key bound over [from, to] s` (no bound for
/// `settles_before` and `monotone`, whose message names the other column or the direction).
fn encoded_check(r: &ExpectationResult) -> String {
    let bound = match r.criterion {
        "settles_before" | "monotone" => String::new(),
        _ => format!(" {}", r.bound),
    };
    format!("{}: {}{bound} over [{}, {}] s", r.signal, r.criterion, r.from_s, r.to_s)
}

/// The reproduction report of a set of paper scenarios' runs.
#[derive(Debug, Clone)]
pub struct Report {
    /// By paper key (`paper000`), each paper's scenarios by file name.
    papers: BTreeMap<String, Vec<ScenarioRows>>,
}

impl Report {
    /// The report of `scenarios`; those that are no paper scenario are left out, and the order
    /// they come in does not matter.
    pub fn new<'a>(scenarios: impl IntoIterator<Item = ScenarioResults<'a>>) -> Self {
        let mut papers: BTreeMap<String, Vec<ScenarioRows>> = BTreeMap::new();
        for s in scenarios.into_iter().filter(|s| is_paper_scenario(s.path)) {
            let rows = ScenarioRows::new(&s);
            papers.entry(paper_key(&rows.file_name)).or_default().push(rows);
        }
        for scenarios in papers.values_mut() {
            scenarios.sort_by(|a, b| a.file_name.cmp(&b.file_name));
        }
        Self { papers }
    }

    /// The report of batch runs (a file that did not load is listed with its error).
    pub fn of_runs(runs: &[FileRun]) -> Self {
        let stems: Vec<String> = runs
            .iter()
            .map(|r| {
                r.path
                    .file_stem()
                    .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
            })
            .collect();
        let errors: Vec<Option<String>> = runs
            .iter()
            .map(|r| r.outcome.as_ref().err().map(ToString::to_string))
            .collect();
        Self::new(runs.iter().zip(&stems).zip(&errors).map(|((run, stem), error)| {
            let summary = run.result().map(|r| &r.summary);
            ScenarioResults {
                path: &run.path,
                name: summary.map_or(stem, |s| &s.scenario),
                expectations: summary.map_or(&[][..], |s| s.expectations.as_slice()),
                error: error.as_deref(),
            }
        }))
    }

    /// Each paper's heading (`Paper 000`) and counts, in the report's order.
    pub fn counts(&self) -> Vec<(String, ClaimCounts)> {
        self.papers
            .iter()
            .map(|(key, scenarios)| (paper_heading(key), paper_counts(scenarios)))
            .collect()
    }

    /// The Markdown text.
    pub fn render(&self, invocation: &Invocation) -> String {
        let mut out = String::new();
        let dir = &invocation.scenario_dir;
        let _ = writeln!(out, "# Reproduction of the papers' claims\n");
        let _ = writeln!(
            out,
            "Written by `{}`; do not edit it by hand. That command runs every paper scenario \
             (`{dir}/paper*.toml`) in process and lists each `[[expect]]` entry that quotes a paper \
             (`claim`, from `source`): **REPRODUCED** when handsim's run meets the check, \
             **DEVIATES** when it does not and the scenario declares so and says why \
             (`outcome = \"deviates\"`, `deviation`), FAIL when the outcome is not the declared one. \
             The check is shown as the scenario encodes it (signal, criterion, the paper's bound, \
             window) beside what handsim measured. Guards of handsim's own behaviour \
             (`guard = true`) and other checks are only counted. The text holds no times: a report \
             regenerated from the same scenarios is the same, byte for byte.\n",
            invocation.command()
        );
        let _ = writeln!(
            out,
            "| paper | scenarios | claims | REPRODUCED | DEVIATES | FAIL | guards | other checks |"
        );
        let _ = writeln!(out, "|---|--:|--:|--:|--:|--:|--:|--:|");
        let mut total = ClaimCounts::default();
        for (heading, c) in self.counts() {
            total.add(&c);
            let _ = writeln!(out, "| {heading} {} |", count_cells(&c));
        }
        let _ = writeln!(out, "| all {} |", count_cells(&total));
        for (key, scenarios) in &self.papers {
            let _ = writeln!(out, "\n## {}\n", paper_heading(key));
            let counts = paper_counts(scenarios);
            if counts.claims == 0 {
                let _ = writeln!(out, "No claim of this paper is encoded in its scenarios.\n");
            } else {
                let _ = writeln!(out, "{}.\n", counts.line());
                let _ = writeln!(
                    out,
                    "| source | claim | scenario | outcome | check (the paper's bound) | measured (handsim) | deviation |"
                );
                let _ = writeln!(out, "|---|---|---|---|---|---|---|");
                for s in scenarios {
                    for c in &s.claims {
                        let _ = writeln!(
                            out,
                            "| {} | “{}” | {} (expect[{}]) | {} | {} | {} | {} |",
                            cell(&c.source),
                            cell(&c.claim),
                            cell(&s.name),
                            c.index,
                            c.label(),
                            cells(&c.checks),
                            cells(&c.measured),
                            c.deviation.as_deref().map_or_else(String::new, cell),
                        );
                    }
                }
                out.push('\n');
            }
            let _ = writeln!(
                out,
                "| scenario | claims | REPRODUCED | DEVIATES | FAIL | guards | other checks |"
            );
            let _ = writeln!(out, "|---|--:|--:|--:|--:|--:|--:|");
            for s in scenarios {
                let c = &s.counts;
                let _ = writeln!(
                    out,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    cell(&s.name),
                    c.claims,
                    c.reproduced,
                    c.deviates,
                    c.fail,
                    c.guards,
                    c.checks
                );
            }
            for s in scenarios.iter().filter(|s| s.error.is_some()) {
                let _ = writeln!(
                    out,
                    "\n**{}** did not run to its end: {}",
                    cell(&s.name),
                    s.error.as_deref().map_or_else(String::new, cell)
                );
            }
        }
        out
    }
}

/// The counts table's cells after the paper's name.
fn count_cells(c: &ClaimCounts) -> String {
    format!(
        "| {} | {} | {} | {} | {} | {} | {}",
        c.scenarios, c.claims, c.reproduced, c.deviates, c.fail, c.guards, c.checks
    )
}

fn paper_counts(scenarios: &[ScenarioRows]) -> ClaimCounts {
    let mut total = ClaimCounts::default();
    for s in scenarios {
        total.add(&s.counts);
    }
    total
}

/// `paper000-fig08.toml` ⇒ `paper000`.
fn paper_key(file_name: &str) -> String {
    let stem = file_name.strip_suffix(".toml").unwrap_or(file_name);
    stem.split('-').next().unwrap_or(stem).to_string()
}

/// `paper000` ⇒ `Paper 000`.
fn paper_heading(key: &str) -> String {
    match key.strip_prefix("paper").map(str::trim) {
        Some("") | None => "Paper".to_string(),
        Some(number) => format!("Paper {number}"),
    }
}

/// Several texts in one cell, one per line.
fn cells(texts: &[String]) -> String {
    texts.iter().map(|t| cell(t)).collect::<Vec<_>>().join("<br>")
}

/// `text` as one Markdown table cell: the lines of a paragraph joined by spaces, paragraphs
/// (blank lines between) by `<br>`; `|` escaped (it would end the cell), `<` as `&lt;` (it
/// could open an HTML tag), and a backslash before ASCII punctuation doubled (Markdown would
/// read it as an escape and drop it).
fn cell(text: &str) -> String {
    let mut paragraphs: Vec<Vec<&str>> = vec![Vec::new()];
    for line in text.lines().map(str::trim) {
        match (line.is_empty(), paragraphs.last_mut()) {
            (true, Some(last)) if !last.is_empty() => paragraphs.push(Vec::new()),
            (false, Some(last)) => last.push(line),
            _ => {}
        }
    }
    paragraphs
        .iter()
        .filter(|p| !p.is_empty())
        .map(|p| escape(&p.join(" ")))
        .collect::<Vec<_>>()
        .join("<br>")
}

fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '|' => out.push_str("\\|"),
            '<' => out.push_str("&lt;"),
            '\\' if chars.peek().is_some_and(char::is_ascii_punctuation) => out.push_str("\\\\"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use handsim_scenario::expect::{results, trackers, DeclaredOutcome};
    use handsim_scenario::{Criterion, Expectation};

    use super::*;

    /// An entry on the column `x` over [0, 1] s.
    fn entry(index: usize, role: Role, criteria: &[Criterion], declared: DeclaredOutcome) -> Expectation {
        Expectation {
            index,
            signal: "x".into(),
            minus: None,
            settles_before: None,
            other_minus: None,
            from_ns: 0,
            to_ns: 1_000_000_000,
            criteria: criteria.to_vec(),
            note: None,
            role,
            outcome: declared,
            deviation: (declared == DeclaredOutcome::Deviates).then(|| "the paper's base is not printed".into()),
        }
    }

    fn claim(text: &str, source: &str) -> Role {
        Role::Claim {
            claim: text.into(),
            source: source.into(),
        }
    }

    /// The entries' results on `x = 1 − t` sampled every 0.1 s over [0, 1] s (so |x| ≤ 1).
    fn judged(entries: &[Expectation]) -> Vec<ExpectationResult> {
        let mut all = trackers(entries, &["x".to_string()]).unwrap();
        for k in 0..=10u64 {
            for t in &mut all {
                t.observe(k * 100_000_000, 1.0 - k as f64 / 10.0);
            }
        }
        results(&all)
    }

    fn scenario<'a>(path: &'a Path, results: &'a [ExpectationResult]) -> ScenarioResults<'a> {
        ScenarioResults {
            path,
            name: path.file_stem().unwrap().to_str().unwrap(),
            expectations: results,
            error: None,
        }
    }

    fn invocation() -> Invocation {
        Invocation::new(Path::new("./scenarios/"), Path::new("/somewhere/REPRODUCTION.md"))
    }

    /// The lines of the first table after `heading`'s first occurrence (header row included).
    fn table<'a>(text: &'a str, heading: &str) -> Vec<&'a str> {
        let start = text
            .find(heading)
            .unwrap_or_else(|| panic!("no {heading:?} in\n{text}"));
        text[start..]
            .lines()
            .skip_while(|l| !l.starts_with('|'))
            .take_while(|l| l.starts_with('|'))
            .collect()
    }

    #[test]
    fn a_cell_escapes_pipes_tags_and_backslashes_and_keeps_to_one_line() {
        assert_eq!(cell("|x| ≤ 0.1"), "\\|x\\| ≤ 0.1");
        assert_eq!(cell("a <br> b"), "a &lt;br> b");
        // A backslash before punctuation would be an escape; before a letter it is kept as is.
        assert_eq!(cell("a\\|b \\Delta \\*"), "a\\\\\\|b \\Delta \\\\*");
        // Lines of a paragraph join with spaces, paragraphs with <br>; indentation and the
        // blank lines at either end go.
        assert_eq!(
            cell("\n  one internal angle\n  reaches zero\n\n\n  quickly  \n"),
            "one internal angle reaches zero<br>quickly"
        );
        assert_eq!(cell("a\r\nb"), "a b");
        assert_eq!(cell(""), "");
    }

    #[test]
    fn claims_are_rows_by_paper_scenario_and_entry_and_the_rest_is_counted() {
        let holds = Criterion::MaxAbs(1.0);
        let broken = Criterion::Max(0.5);
        let fig8 = judged(&[
            entry(0, Role::Guard, &[holds], DeclaredOutcome::Pass),
            entry(
                1,
                claim("θ → 0 | quickly", "Fig. 8"),
                &[holds, broken],
                DeclaredOutcome::Deviates,
            ),
            entry(
                2,
                claim("it converges", "Fig. 9, §4.2"),
                &[holds],
                DeclaredOutcome::Pass,
            ),
            entry(3, Role::Check, &[holds], DeclaredOutcome::Pass),
        ]);
        let fig15 = judged(&[entry(0, claim("slower", "Fig. 15"), &[holds], DeclaredOutcome::Pass)]);
        let p1 = judged(&[entry(0, claim("stops", "Fig. 4"), &[broken], DeclaredOutcome::Pass)]);
        let (a, b, c, d) = (
            PathBuf::from("s/paper000-fig08.toml"),
            PathBuf::from("s/paper000-fig15.toml"),
            PathBuf::from("s/paper001-fig04.toml"),
            PathBuf::from("s/demo-grasp.toml"),
        );
        // Given in no particular order, a demo among them.
        let report = Report::new([
            scenario(&c, &p1),
            scenario(&b, &fig15),
            scenario(&d, &fig8),
            scenario(&a, &fig8),
        ]);
        let text = report.render(&invocation());
        assert!(
            text.contains("Written by `handsim report scenarios --out REPRODUCTION.md`"),
            "{text}"
        );
        assert!(!text.contains("demo-grasp"), "{text}");
        assert_eq!(
            table(&text, "| paper |"),
            [
                "| paper | scenarios | claims | REPRODUCED | DEVIATES | FAIL | guards | other checks |",
                "|---|--:|--:|--:|--:|--:|--:|--:|",
                "| Paper 000 | 2 | 3 | 2 | 1 | 0 | 1 | 1 |",
                "| Paper 001 | 1 | 1 | 0 | 0 | 1 | 0 | 0 |",
                "| all | 3 | 4 | 2 | 1 | 1 | 1 | 1 |",
            ]
        );
        assert!(
            text.contains("## Paper 000\n\n3 claims: 2 REPRODUCED, 1 DEVIATES.\n"),
            "{text}"
        );
        // By scenario file, then entry; both criteria of the deviating claim, each beside its
        // measurement; the claim's pipe escaped.
        assert_eq!(
            table(&text, "## Paper 000"),
            [
                "| source | claim | scenario | outcome | check (the paper's bound) | measured (handsim) | deviation |",
                "|---|---|---|---|---|---|---|",
                "| Fig. 8 | “θ → 0 \\| quickly” | paper000-fig08 (expect[1]) | DEVIATES \
                 | x: max_abs 1 over [0, 1] s<br>x: max 0.5 over [0, 1] s \
                 | max \\|x\\| over [0, 1] s = 1.0000e0 at t = 0 s, needed ≤ 1e0; this bound is met, the entry \
                 deviates as declared through its max<br>max over [0, 1] s = 1.0000e0 at t = 0 s, needed ≤ 5e-1; \
                 deviates as declared | the paper's base is not printed |",
                "| Fig. 9, §4.2 | “it converges” | paper000-fig08 (expect[2]) | REPRODUCED \
                 | x: max_abs 1 over [0, 1] s | max \\|x\\| over [0, 1] s = 1.0000e0 at t = 0 s, needed ≤ 1e0 |  |",
                "| Fig. 15 | “slower” | paper000-fig15 (expect[0]) | REPRODUCED \
                 | x: max_abs 1 over [0, 1] s | max \\|x\\| over [0, 1] s = 1.0000e0 at t = 0 s, needed ≤ 1e0 |  |",
            ]
        );
        assert_eq!(
            table(&text, "| scenario | claims")[2..],
            [
                "| paper000-fig08 | 2 | 1 | 1 | 0 | 1 | 1 |",
                "| paper000-fig15 | 1 | 1 | 0 | 0 | 0 | 0 |",
            ]
        );
        assert!(
            text.contains("## Paper 001\n\n1 claim: 0 REPRODUCED, 0 DEVIATES, 1 FAIL (not as declared).\n"),
            "{text}"
        );
        assert_eq!(
            table(&text, "## Paper 001")[2],
            "| Fig. 4 | “stops” | paper001-fig04 (expect[0]) | FAIL | x: max 0.5 over [0, 1] s \
             | max over [0, 1] s = 1.0000e0 at t = 0 s, needed ≤ 5e-1 |  |"
        );
        assert_eq!(
            report
                .counts()
                .iter()
                .map(|(h, c)| (h.as_str(), c.claims))
                .collect::<Vec<_>>(),
            [("Paper 000", 3), ("Paper 001", 1)]
        );
        // The same runs in another order: the same bytes.
        let again = Report::new([scenario(&a, &fig8), scenario(&c, &p1), scenario(&b, &fig15)]).render(&invocation());
        assert_eq!(again, text);
    }

    #[test]
    fn a_paper_without_claims_and_a_scenario_that_did_not_run_say_so() {
        let guards = judged(&[entry(0, Role::Guard, &[Criterion::MaxAbs(1.0)], DeclaredOutcome::Pass)]);
        let path = PathBuf::from("paper002-cases.toml");
        let broken = PathBuf::from("paper002-broken.toml");
        let report = Report::new([
            scenario(&path, &guards),
            ScenarioResults {
                path: &broken,
                name: "paper002-broken",
                expectations: &[],
                error: Some("paper002-broken.toml:3: timing.duration_s = -1: must be > 0 | or so"),
            },
        ]);
        let text = report.render(&invocation());
        assert!(
            text.contains("## Paper 002\n\nNo claim of this paper is encoded in its scenarios.\n"),
            "{text}"
        );
        assert!(
            text.contains(
                "**paper002-broken** did not run to its end: paper002-broken.toml:3: timing.duration_s = -1: \
                 must be > 0 \\| or so"
            ),
            "{text}"
        );
        assert_eq!(
            table(&text, "| scenario | claims")[2..],
            [
                "| paper002-broken | 0 | 0 | 0 | 0 | 0 | 0 |",
                "| paper002-cases | 0 | 0 | 0 | 0 | 1 | 0 |",
            ]
        );
    }

    #[test]
    fn paper_scenarios_are_the_paper_files_of_the_folder_itself() {
        let dir = std::env::temp_dir().join(format!("handsim-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("experiments")).unwrap();
        for name in [
            "paper001-b.toml",
            "paper000-a.toml",
            "demo-c.toml",
            "paper000-notes.md",
            "experiments/paper000-variant.toml",
        ] {
            std::fs::write(dir.join(name), "").unwrap();
        }
        let found = paper_scenarios(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(found, [dir.join("paper000-a.toml"), dir.join("paper001-b.toml")]);
        let missing = dir.join("missing");
        let err = paper_scenarios(&missing).unwrap_err();
        assert!(err.to_string().contains(&*missing.to_string_lossy()), "{err}");
    }
}
