//! The rules of PROTOCOL.md a conformance check judges, each from the runs of
//! [`super::Checker`]: what the plant saw (its bus events: joins, activations, rejections,
//! deadlines, pauses, the end) and how the processes of the command ended.

use std::fmt;

use handsim_schemas::{Event, FinishReason, RejectReason};

use super::{
    first_line, sensors_name, Launch, Part, Run, Runs, SwapSteps, EXIT_GRACE, PLANT_GONE_AFTER, REFERENCE_ID,
    SENSOR_CONFIGS, TESTED_ID,
};
use crate::spawn::Ended;

/// A rule's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Pass,
    Fail,
    /// Not judged (the scenario cannot run so, an option is off, or an earlier run failed).
    Skip,
}

/// One line of the report: `PASS|FAIL|SKIP <rule> (PROTOCOL.md <section>): <what it saw>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Verdict {
    pub outcome: Outcome,
    pub rule: &'static str,
    pub section: &'static str,
    pub saw: String,
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let outcome = match self.outcome {
            Outcome::Pass => "PASS",
            Outcome::Fail => "FAIL",
            Outcome::Skip => "SKIP",
        };
        write!(
            f,
            "{outcome} {} (PROTOCOL.md {}): {}",
            self.rule, self.section, self.saw
        )
    }
}

/// Every rule in report order: its id, where PROTOCOL.md states it, and what it asks.
pub const RULES: [(&str, &str, &str); 19] = [
    ("joins", "§5 steps 1-4", "opens a session, fetches the description, declares its token controllers/controller/<instance> and is activated"),
    ("token-before-command", "§6 Binding, §8", "every command comes from a process with a live token under its id (no no_token)"),
    ("encoding", "§3, §8", "every command decodes (no undecodable)"),
    ("answers-each-state", "§5 step 5", "answers state k with command k, each state once, within the deadline (no wrong_step, no deadline_missed)"),
    ("torque-length", "§5 step 5, §8", "exactly joint_count torques (no wrong_length)"),
    ("finite-torques", "§3, §8", "finite torques (no non_finite)"),
    ("final-state", "§5 (the final state)", "answers the final state N too"),
    ("exit-on-finish", "§5 step 5 (run_finished)", "exits 0 once the plant publishes run_finished"),
    ("sensors-none", "§3 (nil), §5", "answers states without object measurements"),
    ("sensors-position", "§3 (nil), §5", "answers states with the object position only"),
    ("sensors-angle", "§3 (nil), §5", "answers states with the object angle only"),
    ("sensors-position-angle", "§3 (nil), §5", "answers states with every object measurement"),
    ("standby", "§5 step 5 (standby), §8", "sends nothing while another id is active (no not_active)"),
    ("takeover", "§5 step 5 (takeover), §6 Swaps", "answers the first state addressed to it after a scheduled swap back"),
    ("reset-on-takeover", "§5 step 5 (takeover)", "resets its law on every takeover (--law-reference)"),
    ("law-reference", "§3 (float64)", "its run is the in-process run of the scenario's law, byte for byte (--law-reference)"),
    ("restart", "§6 Faults (pause), §5 step 5", "a fresh process takes over a paused state k > 0"),
    ("duplicate-id", "§6 Binding, §8", "a second process under the bound id is refused duplicate_id, exits non-zero naming it; the first goes on"),
    ("plant-gone", "§5 step 5 (the plant's token)", "exits non-zero when the plant goes away mid-run"),
];

/// The verdict of `rule` (an id of [`RULES`]).
fn verdict(rule: &str, outcome: Outcome, saw: String) -> Verdict {
    let (rule, section, _) = RULES
        .into_iter()
        .find(|(id, _, _)| *id == rule)
        .expect("a rule of RULES");
    Verdict {
        outcome,
        rule,
        section,
        saw,
    }
}

fn pass(rule: &str, saw: String) -> Verdict {
    verdict(rule, Outcome::Pass, saw)
}
fn fail(rule: &str, saw: String) -> Verdict {
    verdict(rule, Outcome::Fail, saw)
}
fn skip(rule: &str, saw: String) -> Verdict {
    verdict(rule, Outcome::Skip, saw)
}

/// A rejected command of the command under test (or an undecodable one, which names nobody).
struct Rejection<'a> {
    k: u64,
    instance: Option<&'a str>,
    reason: &'a RejectReason,
}

impl fmt::Display for Rejection<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let reason = serde_json::to_string(self.reason).unwrap_or_default();
        match self.instance {
            Some(instance) => write!(
                f,
                "a command of instance {instance} at state {} rejected {reason}",
                self.k
            ),
            None => write!(f, "a command at state {} rejected {reason}", self.k),
        }
    }
}

impl Run {
    fn rejections(&self) -> impl Iterator<Item = Rejection<'_>> {
        self.events().iter().filter_map(|e| match e {
            Event::CommandRejected {
                controller_id,
                instance,
                k,
                reason,
            } if controller_id.as_deref().is_none_or(|id| id == TESTED_ID) => Some(Rejection {
                k: *k,
                instance: instance.as_deref(),
                reason,
            }),
            _ => None,
        })
    }

    /// The rejections of kind `kind`, said with their count (`None`: none).
    fn rejected(&self, kind: &str) -> Option<String> {
        let found: Vec<_> = self.rejections().filter(|r| r.reason.kind() == kind).collect();
        found.first().map(|first| format!("{first} (×{})", found.len()))
    }

    /// The states at which the command under test missed the deadline, with the wait.
    fn deadline_misses(&self) -> Vec<(u64, f64)> {
        self.events()
            .iter()
            .filter_map(|e| match e {
                Event::DeadlineMissed {
                    controller_id,
                    k,
                    waited_ns,
                } if controller_id == TESTED_ID => Some((*k, *waited_ns as f64 * 1e-9)),
                _ => None,
            })
            .collect()
    }

    /// The `run_finished` event's step and reason.
    fn finished(&self) -> Option<(u64, &FinishReason)> {
        self.events().iter().find_map(|e| match e {
            Event::RunFinished { k, reason } => Some((*k, reason)),
            _ => None,
        })
    }

    /// How the run ended, for a verdict.
    fn end(&self) -> String {
        match (&self.plant, self.finished()) {
            (Err(e), _) => format!("the plant could not run: {}", first_line(e)),
            (Ok(_), Some((k, FinishReason::Completed))) => format!("completed at k={k}"),
            (Ok(_), Some((k, FinishReason::Aborted { detail }))) => format!("aborted at k={k}: {detail}"),
            (Ok(_), Some((k, FinishReason::PlantError { detail }))) => format!("the plant failed at k={k}: {detail}"),
            (Ok(_), None) => "no run_finished".into(),
        }
    }

    fn activated(&self, id: &str, at: u64) -> bool {
        self.events()
            .iter()
            .any(|e| matches!(e, Event::ControllerActivated { controller_id, k } if controller_id == id && *k == at))
    }

    fn launch(&self, part: Part) -> Option<&Launch> {
        self.launches.iter().find(|l| l.part == part)
    }
}

/// How a process ended, for a verdict.
fn exit_of(ended: &Ended) -> String {
    let status = match ended.status.code() {
        Some(code) => format!("status {code}"),
        None => format!("{}", ended.status),
    };
    match last_words(ended) {
        Some(line) => format!("{status} ({line})"),
        None => status,
    }
}

/// The last line a process wrote on stderr (else stdout), shortened.
fn last_words(ended: &Ended) -> Option<String> {
    const MAX_CHARS: usize = 240;
    let last = |text: &str| {
        text.lines()
            .rev()
            .map(str::trim)
            .find(|l| !l.is_empty())
            .map(String::from)
    };
    last(&ended.stderr).or_else(|| last(&ended.stdout)).map(|line| {
        if line.chars().count() > MAX_CHARS {
            line.chars().take(MAX_CHARS).chain(['…']).collect()
        } else {
            line
        }
    })
}

/// One verdict per rule, in [`RULES`] order.
pub fn judge(runs: &Runs) -> Vec<Verdict> {
    let mut all: Vec<&Run> = runs.sensors.iter().filter_map(|s| s.run.as_ref().ok()).collect();
    all.extend(runs.swap.as_ref().ok().map(|(run, _)| run));
    all.extend(runs.restart.as_ref().ok().map(|r| &r.run));
    all.extend(runs.duplicate.as_ref().ok().map(|d| &d.run));
    let ran: Vec<&Run> = all.iter().copied().filter(|r| r.plant.is_ok()).collect();
    let n = runs.steps;
    // The rules judged on every run need one that took place.
    let on_ran = |rule: &str, judge: &dyn Fn(&[&Run]) -> Verdict| {
        if ran.is_empty() {
            skip(rule, "no run took place (see joins)".into())
        } else {
            judge(&ran)
        }
    };
    let mut verdicts = vec![
        joins(&all),
        on_ran("token-before-command", &|ran| {
            no_rejection(
                ran,
                "token-before-command",
                "no_token",
                "every command came with a live token of its process",
            )
        }),
        on_ran("encoding", &|ran| {
            no_rejection(ran, "encoding", "undecodable", "every command decoded")
        }),
        on_ran("answers-each-state", &|ran| answers_each_state(ran, n)),
        on_ran("torque-length", &|ran| {
            no_rejection(
                ran,
                "torque-length",
                "wrong_length",
                "every command had joint_count torques",
            )
        }),
        on_ran("finite-torques", &|ran| {
            no_rejection(ran, "finite-torques", "non_finite", "every torque was finite")
        }),
        on_ran("final-state", &|ran| final_state(ran, n)),
        on_ran("exit-on-finish", &|ran| exit_on_finish(ran)),
    ];
    verdicts.extend(sensors(runs));
    verdicts.push(on_ran("standby", &|ran| standby(ran, &runs.swap)));
    verdicts.push(takeover(&runs.swap, n));
    verdicts.push(reset_on_takeover(runs));
    verdicts.push(law_reference(runs));
    verdicts.push(restart(runs));
    verdicts.push(duplicate_id(runs));
    verdicts.push(plant_gone(runs));
    verdicts
}

fn joins(all: &[&Run]) -> Verdict {
    for run in all {
        if let Err(e) = &run.plant {
            return fail("joins", format!("run {}: {}", run.name, first_line(e)));
        }
        if run.tested_instances().is_empty() {
            return fail(
                "joins",
                format!("run {}: no process joined under {TESTED_ID}", run.name),
            );
        }
    }
    pass(
        "joins",
        format!(
            "in {} runs every process of the command declared its token controllers/{TESTED_ID}/<instance> and was activated",
            all.len()
        ),
    )
}

fn no_rejection(ran: &[&Run], rule: &str, kind: &str, saw: &str) -> Verdict {
    for run in ran {
        if let Some(found) = run.rejected(kind) {
            return fail(rule, format!("run {}: {found}", run.name));
        }
    }
    pass(rule, format!("{saw} ({} runs, no {kind})", ran.len()))
}

fn answers_each_state(ran: &[&Run], n: u64) -> Verdict {
    for run in ran {
        let mut problems: Vec<String> = run.rejected("wrong_step").into_iter().collect();
        problems.extend(
            run.deadline_misses()
                .iter()
                .filter(|(k, _)| *k < n)
                .map(|(k, waited_s)| format!("state {k} not answered within the deadline ({waited_s:.1} s)")),
        );
        if run.finished().is_none_or(|(k, _)| k < n) {
            problems.push(run.end());
        }
        if !problems.is_empty() {
            return fail(
                "answers-each-state",
                format!("run {}: {}", run.name, problems.join("; ")),
            );
        }
    }
    pass(
        "answers-each-state",
        format!(
            "states 0…{n} answered with command k in {} runs (no wrong_step, no deadline_missed)",
            ran.len()
        ),
    )
}

fn final_state(ran: &[&Run], n: u64) -> Verdict {
    let reached: Vec<&&Run> = ran
        .iter()
        .filter(|r| r.finished().is_some_and(|(k, _)| k == n))
        .collect();
    for run in &reached {
        if let Some((_, waited_s)) = run.deadline_misses().into_iter().find(|(k, _)| *k == n) {
            return fail(
                "final-state",
                format!(
                    "run {}: the final state {n} was not answered within the deadline ({waited_s:.1} s)",
                    run.name
                ),
            );
        }
        if !run.completed() {
            return fail("final-state", format!("run {}: {}", run.name, run.end()));
        }
    }
    if reached.is_empty() {
        return skip("final-state", format!("no run reached state {n}"));
    }
    pass(
        "final-state",
        format!("command {n} answered and recorded in {} runs", reached.len()),
    )
}

fn exit_on_finish(ran: &[&Run]) -> Verdict {
    let completed: Vec<&&Run> = ran.iter().filter(|r| r.completed()).collect();
    for run in &completed {
        for launch in run.launches.iter().filter(|l| l.part == Part::Tested) {
            match &launch.ended {
                Ok(ended) if ended.status.success() => {}
                Ok(ended) => {
                    return fail(
                        "exit-on-finish",
                        format!("run {}: exited with {} after run_finished", run.name, exit_of(ended)),
                    )
                }
                Err(e) => {
                    return fail(
                        "exit-on-finish",
                        format!(
                            "run {}: still running {EXIT_GRACE:?} after run_finished ({})",
                            run.name,
                            first_line(e)
                        ),
                    )
                }
            }
        }
    }
    if completed.is_empty() {
        return skip("exit-on-finish", "no run completed".into());
    }
    pass(
        "exit-on-finish",
        format!("exited 0 after run_finished in {} completed runs", completed.len()),
    )
}

fn sensors(runs: &Runs) -> Vec<Verdict> {
    let own = runs.sensors.first().map(|s| s.sensors);
    SENSOR_CONFIGS
        .iter()
        .map(|config| {
            let rule = sensors_name(*config);
            let Some(sensor_run) = runs.sensors.iter().find(|s| s.sensors == *config) else {
                return skip(rule, "not run".into());
            };
            let run = match &sensor_run.run {
                Ok(run) => run,
                Err(why) => return skip(rule, why.clone()),
            };
            let present = |on: bool| if on { "present" } else { "nil" };
            let what = format!(
                "states 0…{} with the object position {} and angle {}{}",
                runs.steps,
                present(config.object_position),
                present(config.object_angle),
                if own == Some(*config) {
                    " (the scenario's own)"
                } else {
                    ""
                }
            );
            if !run.completed() {
                let rejected: Vec<String> = run.rejections().map(|r| r.to_string()).take(1).collect();
                return fail(
                    rule,
                    format!(
                        "{what}: {}{}",
                        run.end(),
                        rejected.iter().map(|r| format!("; {r}")).collect::<String>()
                    ),
                );
            }
            match run.launch(Part::Tested).map(|l| &l.ended) {
                Some(Ok(ended)) if ended.status.success() => pass(rule, format!("{what} answered; exited 0")),
                Some(Ok(ended)) => fail(rule, format!("{what} answered, then exited with {}", exit_of(ended))),
                Some(Err(e)) => fail(rule, format!("{what} answered; then {}", first_line(e))),
                None => fail(rule, format!("{what}: the command was not started")),
            }
        })
        .collect()
}

fn standby(ran: &[&Run], swap: &Result<(Run, SwapSteps), String>) -> Verdict {
    for run in ran {
        if let Some(found) = run.rejected("not_active") {
            return fail("standby", format!("run {}: {found}", run.name));
        }
    }
    match swap {
        Ok((run, steps)) if run.activated(REFERENCE_ID, steps.away) => pass(
            "standby",
            format!(
                "sent nothing while {REFERENCE_ID} was active (states {}…{} of run swap; no not_active)",
                steps.away,
                steps.back.saturating_sub(1)
            ),
        ),
        _ => pass(
            "standby",
            format!("no not_active in {} runs (no swap run to stand by in)", ran.len()),
        ),
    }
}

fn takeover(swap: &Result<(Run, SwapSteps), String>, n: u64) -> Verdict {
    let (run, steps) = match swap {
        Ok(swap) => swap,
        Err(why) => return skip("takeover", why.clone()),
    };
    if !run.activated(REFERENCE_ID, steps.away) {
        let reference = match run.launch(Part::Reference).map(|l| &l.ended) {
            Some(Ok(ended)) => format!("; {REFERENCE_ID} exited with {}", exit_of(ended)),
            _ => String::new(),
        };
        return fail(
            "takeover",
            format!(
                "run swap: {REFERENCE_ID} was not activated at k={} ({}){reference}",
                steps.away,
                run.end()
            ),
        );
    }
    if !run.activated(TESTED_ID, steps.back) {
        return fail(
            "takeover",
            format!(
                "run swap: {TESTED_ID} was not activated again at k={} ({})",
                steps.back,
                run.end()
            ),
        );
    }
    let back = steps.back;
    if let Some((_, waited_s)) = run.deadline_misses().into_iter().find(|(k, _)| *k == back) {
        return fail(
            "takeover",
            format!("run swap: state {back}, the first addressed to it after the swap back, was not answered within the deadline ({waited_s:.1} s)"),
        );
    }
    if let Some(rejected) = run.rejections().find(|r| r.k == back) {
        return fail("takeover", format!("run swap: {rejected}"));
    }
    if !run.completed() {
        return fail("takeover", format!("run swap: {}", run.end()));
    }
    pass(
        "takeover",
        format!(
            "the schedule activated {REFERENCE_ID} at k={} and {TESTED_ID} again at k={back}: it answered state {back} and on to {n}",
            steps.away
        ),
    )
}

fn reset_on_takeover(runs: &Runs) -> Verdict {
    let rule = "reset-on-takeover";
    if !runs.law_reference {
        return skip(
            rule,
            "a reset shows only in the torques: --law-reference compares the swap run with the in-process run, which resets each law when it takes over".into(),
        );
    }
    let (run, steps) = match &runs.swap {
        Ok(swap) => swap,
        Err(why) => return skip(rule, why.clone()),
    };
    match &run.law {
        Some(Ok(())) => pass(
            rule,
            format!(
                "the swap run is the in-process run byte for byte (its law reset at the takeovers at k=0 and k={})",
                steps.back
            ),
        ),
        Some(Err(diff)) => fail(
            rule,
            format!("run swap: {diff} (the takeover back is at k={})", steps.back),
        ),
        None => fail(rule, format!("run swap: {}", run.end())),
    }
}

fn law_reference(runs: &Runs) -> Verdict {
    let rule = "law-reference";
    if !runs.law_reference {
        return skip(
            rule,
            "pass --law-reference to compare each run with the in-process run of the scenario's law, byte for byte"
                .into(),
        );
    }
    let ran: Vec<&Run> = runs.sensors.iter().filter_map(|s| s.run.as_ref().ok()).collect();
    for run in &ran {
        match &run.law {
            Some(Ok(())) => {}
            Some(Err(diff)) => return fail(rule, format!("run {}: {diff}", run.name)),
            None => return fail(rule, format!("run {}: {}", run.name, run.end())),
        }
    }
    pass(
        rule,
        format!(
            "trajectory.csv of every sensor run ({}) is the in-process run's, byte for byte",
            ran.len()
        ),
    )
}

fn restart(runs: &Runs) -> Verdict {
    let rule = "restart";
    let restart = match &runs.restart {
        Ok(r) => r,
        Err(why) => return skip(rule, why.clone()),
    };
    let run = &restart.run;
    let killed_after = match &restart.killed_after {
        Ok(k) => *k,
        Err(e) => {
            return fail(
                rule,
                format!("the first process did not reach state {}: {e}", runs.steps / 3),
            )
        }
    };
    let paused = run.events().iter().find_map(|e| match e {
        Event::RunPaused { k, .. } => Some(*k),
        _ => None,
    });
    let resumed = run.events().iter().find_map(|e| match e {
        Event::RunResumed { k, controller_id } if controller_id == TESTED_ID => Some(*k),
        _ => None,
    });
    let fresh = run.launch(Part::Tested).map(|l| &l.ended);
    match (paused, resumed) {
        (Some(p), Some(r)) if p == r && run.completed() => match fresh {
            Some(Ok(ended)) if ended.status.success() => pass(
                rule,
                format!(
                    "killed (SIGKILL) after state {killed_after}, the plant paused at k={p}; a fresh process took over state {p} (run_resumed) and answered to {}",
                    runs.steps
                ),
            ),
            Some(Ok(ended)) => fail(rule, format!("the fresh process answered to the end, then exited with {}", exit_of(ended))),
            Some(Err(e)) => fail(rule, format!("the fresh process: {}", first_line(e))),
            None => fail(rule, "the fresh process was not started".into()),
        },
        (None, _) => fail(rule, format!("killed after state {killed_after}, the plant did not pause: {}", run.end())),
        (Some(p), _) => {
            let rejected: String = run.rejections().take(1).map(|r| format!("; {r}")).collect();
            let exited = match fresh {
                Some(Ok(ended)) => format!("; the fresh process exited with {}", exit_of(ended)),
                _ => String::new(),
            };
            fail(
                rule,
                format!("paused at k={p}, no fresh process took over and answered to the end: {}{rejected}{exited}", run.end()),
            )
        }
    }
}

fn duplicate_id(runs: &Runs) -> Verdict {
    let rule = "duplicate-id";
    let duplicate = match &runs.duplicate {
        Ok(d) => d,
        Err(why) => return skip(rule, why.clone()),
    };
    let run = &duplicate.run;
    let second_after = match &duplicate.second_after {
        Ok(k) => *k,
        Err(e) => return fail(rule, format!("the first process did not get past state 0: {e}")),
    };
    let instances = run.tested_instances();
    let Some(second) = instances.get(1).copied() else {
        return fail(
            rule,
            format!("the second process never joined under {TESTED_ID} ({})", run.end()),
        );
    };
    let refused = run
        .rejections()
        .find(|r| r.instance == Some(second) && *r.reason == RejectReason::DuplicateId)
        .map(|r| r.k);
    let first = run.launch(Part::Tested).map(|l| &l.ended);
    let first_ok = run.completed() && matches!(first, Some(Ok(ended)) if ended.status.success());
    let second_ended = run.launch(Part::Second).map(|l| &l.ended);
    let said = |ended: &Ended| ended.stderr.contains("duplicate_id") || ended.stdout.contains("duplicate_id");
    let first_text = || match first {
        Some(Ok(ended)) => format!("; the first process: {}, exited with {}", run.end(), exit_of(ended)),
        Some(Err(e)) => format!("; the first process: {}", first_line(e)),
        None => String::new(),
    };
    let Some(k) = refused else {
        let exited = match second_ended {
            Some(Ok(ended)) => format!(", exited with {}", exit_of(ended)),
            Some(Err(e)) => format!(", {}", first_line(e)),
            None => String::new(),
        };
        return fail(
            rule,
            format!(
                "the second process (instance {second}, started after state {second_after}) sent no command under the bound id{exited}{}",
                first_text()
            ),
        );
    };
    match second_ended {
        Some(Ok(ended)) if !ended.status.success() && said(ended) && first_ok => pass(
            rule,
            format!(
                "the second process (instance {second}) was refused duplicate_id at state {k} and exited with {}; the first answered to {} and exited 0",
                exit_of(ended),
                runs.steps
            ),
        ),
        Some(Ok(ended)) if !ended.status.success() && said(ended) => fail(
            rule,
            format!("the second process stopped as it should, but the first did not go on{}", first_text()),
        ),
        Some(Ok(ended)) if !ended.status.success() => fail(
            rule,
            format!("refused duplicate_id at state {k}, the second process exited with {} without naming duplicate_id", exit_of(ended)),
        ),
        Some(Ok(ended)) => fail(
            rule,
            format!("refused duplicate_id at state {k}, the second process exited with {}: it must stop with an error", exit_of(ended)),
        ),
        Some(Err(e)) => fail(
            rule,
            format!("refused duplicate_id at state {k}, the second process did not stop: {}", first_line(e)),
        ),
        None => fail(rule, "the second process was not started".into()),
    }
}

fn plant_gone(runs: &Runs) -> Verdict {
    let rule = "plant-gone";
    let gone = match &runs.plant_gone {
        Ok(g) => g,
        Err(why) => return skip(rule, why.clone()),
    };
    let after = PLANT_GONE_AFTER.min(runs.steps / 2);
    if let Err(e) = &gone.killed_after {
        return fail(rule, format!("the run did not reach state {after}: {e}"));
    }
    match &gone.ended {
        Ok(ended) if ended.status.success() => fail(
            rule,
            format!(
                "exited 0 though the plant left without finishing the run ({})",
                exit_of(ended)
            ),
        ),
        Ok(ended) => pass(
            rule,
            format!(
                "exited with {} {:.2} s after the plant was killed (after state {after})",
                exit_of(ended),
                gone.after.as_secs_f64()
            ),
        ),
        Err(e) => fail(
            rule,
            format!(
                "still running {EXIT_GRACE:?} after the plant was killed: {}",
                first_line(e)
            ),
        ),
    }
}
