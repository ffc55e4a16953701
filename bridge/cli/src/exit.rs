//! The exit statuses of every `handsim` command, defined once.

use std::process::ExitCode;

/// How a command ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// Done; every expectation passed.
    Success = 0,
    /// An error: bad input, a run stopped on an error, a failed service (the message is on
    /// stderr; outputs up to the error are written).
    Error = 1,
    /// The run finished but an expectation failed, or `replay --verify` found a divergence
    /// (a message that differs from the re-simulation, or one the run published missing).
    Failed = 2,
    /// `replay --verify`: the log ends early (no `run_finished`: a killed plant or recorder);
    /// the steps it holds verified.
    EndsEarly = 3,
    /// `replay --verify`: unreadable records (a chunk failing its CRC) hide steps; the steps
    /// before them verified.
    Partial = 4,
}

impl Exit {
    /// 0 when `passed`, else [`Exit::Failed`].
    pub fn passed(passed: bool) -> Self {
        if passed {
            Self::Success
        } else {
            Self::Failed
        }
    }

    /// A child `handsim`'s exit code ⇒ the same status (anything else: an error).
    pub fn of_code(code: Option<i32>) -> Self {
        match code {
            Some(0) => Self::Success,
            Some(2) => Self::Failed,
            _ => Self::Error,
        }
    }
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> Self {
        ExitCode::from(e as u8)
    }
}
