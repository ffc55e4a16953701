//! Many scenario files run in process on a few threads (`handsim report`, the scenario tests):
//! each loaded and run as `handsim sim` runs it, writing nothing, the results in the files'
//! order whatever order they finish in.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use handsim_scenario::AnyScenario;

use crate::run::{run_any, RunError, RunOptions, RunResult};

/// One file's run: its result, or why it could not be loaded or stopped
/// ([`RunError::Scenario`] for a file that does not load; [`RunError::Stopped`] keeps the
/// partial result).
#[derive(Debug)]
pub struct FileRun {
    pub path: PathBuf,
    pub outcome: Result<RunResult, RunError>,
}

impl FileRun {
    /// Loads and runs `path` in process, with no output files.
    pub fn run(path: &Path) -> Self {
        let outcome = AnyScenario::load(path)
            .map_err(RunError::from)
            .and_then(|scenario| run_any(&scenario, &RunOptions::default(), |_| {}));
        Self {
            path: path.to_path_buf(),
            outcome,
        }
    }

    /// The result, also of a run that stopped on an error (its partial result); `None` when
    /// nothing ran.
    pub fn result(&self) -> Option<&RunResult> {
        match &self.outcome {
            Ok(result) => Some(result),
            Err(e) => e.partial(),
        }
    }
}

/// Runs every file of `paths` on `threads` threads (at least one) ⇒ their runs in the order of
/// `paths`. `on_done` is called from the worker threads as each run ends, with how many have
/// ended so far (1 … `paths.len()`).
pub fn run_files(paths: &[PathBuf], threads: usize, on_done: impl Fn(&FileRun, usize) + Sync) -> Vec<FileRun> {
    let next = AtomicUsize::new(0);
    let ended = AtomicUsize::new(0);
    let runs: Mutex<Vec<(usize, FileRun)>> = Mutex::new(Vec::with_capacity(paths.len()));
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, paths.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(path) = paths.get(i) else { break };
                let run = FileRun::run(path);
                on_done(&run, ended.fetch_add(1, Ordering::Relaxed) + 1);
                // A poisoned lock means another worker panicked: the scope re-raises that panic.
                if let Ok(mut runs) = runs.lock() {
                    runs.push((i, run));
                }
            });
        }
    });
    let mut runs = runs.into_inner().unwrap_or_else(|poisoned| poisoned.into_inner());
    runs.sort_by_key(|(i, _)| *i);
    runs.into_iter().map(|(_, run)| run).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_come_back_in_the_order_of_the_paths_and_each_end_is_counted_once() {
        // Files that do not exist: each run is an error naming its own file, cheaply.
        let paths: Vec<PathBuf> = (0..7)
            .map(|i| PathBuf::from(format!("/nonexistent/s{i}.toml")))
            .collect();
        let seen = Mutex::new(Vec::new());
        let runs = run_files(&paths, 3, |run, ended| {
            seen.lock().unwrap().push((run.path.clone(), ended))
        });
        assert_eq!(runs.iter().map(|r| r.path.clone()).collect::<Vec<_>>(), paths);
        for run in &runs {
            let err = run.outcome.as_ref().expect_err("no such file");
            assert!(err.to_string().contains(&*run.path.to_string_lossy()), "{err}");
            assert!(run.result().is_none());
        }
        let mut seen = seen.into_inner().unwrap();
        let mut counts: Vec<usize> = seen.iter().map(|(_, n)| *n).collect();
        counts.sort_unstable();
        assert_eq!(counts, (1..=7).collect::<Vec<_>>());
        seen.sort();
        assert_eq!(seen.into_iter().map(|(p, _)| p).collect::<Vec<_>>(), paths);
        assert!(run_files(&[], 2, |_, _| panic!("no file, no run")).is_empty());
    }
}
