//! `handsim`: run scenarios of the handsim plants and controllers. This file parses and
//! dispatches; each subcommand is a module of [`commands`], the processes it starts are
//! [`spawn`]'s, the exit statuses [`exit`]'s.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod args;
mod commands;
mod conformance;
mod exit;
mod lockstep;
mod recording;
mod sessions;
mod soak;
mod spawn;

use commands::*;

/// Co-simulation server for dexterous robot hands: runs scenario files (TOML) of fingers,
/// grasped objects and control laws, in one process or as separate processes over Zenoh, and
/// checks their expectations.
///
/// Exit status: 0 success (all expectations passed), 2 an expectation failed (or a replay
/// diverged), 1 any error.
#[derive(Parser, Debug)]
#[command(name = "handsim", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    Sim(sim::Args),
    Plant(plant::Args),
    Controller(controller::Args),
    Run(run::Args),
    View(view::Args),
    Record(record::Args),
    Replay(replay::Args),
    Export(export::Args),
    Plot(plot::Args),
    Schema(schema::Args),
    Protocol(protocol::Args),
    Bench(bench::Args),
    Conformance(commands::conformance::Args),
    Swap(swap::Args),
    Router(router::Args),
    List(list::Args),
    Report(report::Args),
}

fn main() -> ExitCode {
    // A usage error is bad input (status 1, as every other); clap's own status 2 would read
    // as "an expectation failed".
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                exit::Exit::Error.into()
            } else {
                exit::Exit::Success.into()
            };
        }
    };
    let outcome = match cli.command {
        Command::Sim(a) => sim::run(a),
        Command::Plant(a) => plant::run(a),
        Command::Controller(a) => controller::run(a),
        Command::Run(a) => run::run(a),
        Command::View(a) => view::run(a),
        Command::Record(a) => record::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Export(a) => export::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Schema(a) => schema::run(a),
        Command::Protocol(a) => protocol::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Conformance(a) => commands::conformance::run(a),
        Command::Swap(a) => swap::run(a),
        Command::Router(a) => router::run(a),
        Command::List(a) => list::run(a),
        Command::Report(a) => report::run(a),
    };
    match outcome {
        Ok(exit) => exit.into(),
        Err(e) => {
            eprintln!("error: {e:#}");
            exit::Exit::Error.into()
        }
    }
}
