//! `handsim list`: every scenario of a directory with its one-line description, or (`--laws`)
//! every control law.

use std::path::PathBuf;

use anyhow::Context;
use handsim_scenario::AnyScenario;

use crate::exit::Exit;

/// List the scenarios in a directory with their one-line descriptions.
///
/// Every *.toml file is loaded and validated; a file with an error is listed with it.
/// Exit status: 0 when all are valid, 1 otherwise.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Directory of scenario files.
    #[arg(default_value = "scenarios")]
    pub dir: PathBuf,
    /// List the control laws instead: for each plant kind, every `law` of a [controller] table
    /// (or `handsim controller --law`), its formula and its parameters with their defaults.
    #[arg(long, conflicts_with = "dir")]
    pub laws: bool,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    if args.laws {
        return list_laws();
    }
    let dir = &args.dir;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading the scenario directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml") && p.is_file())
        .collect();
    files.sort();
    let loaded: Vec<(String, Result<AnyScenario, String>)> = files
        .iter()
        .map(|p| {
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (stem, AnyScenario::load(p).map_err(|e| e.to_string()))
        })
        .collect();
    let width = loaded
        .iter()
        .map(|(stem, r)| r.as_ref().map_or(stem.len(), |s| s.name().len()))
        .max()
        .unwrap_or(0);
    let mut invalid = 0;
    for (stem, r) in &loaded {
        match r {
            Ok(s) => println!("{:<width$}  {}", s.name(), s.description()),
            Err(e) => {
                invalid += 1;
                println!("{stem:<width$}  INVALID: {e}");
            }
        }
    }
    if loaded.is_empty() {
        println!("no scenario files (*.toml) in {}", dir.display());
    } else {
        println!(
            "\nPlanar scenarios: Coulomb stick–slip at the contacts and link–disc collisions, unless a \
             scenario states the papers' idealisation (friction = \"ideal\", link_object = false).\n\
             3-D scenarios (paper002-*, demo-spatial-*): ideal soft-finger contacts (no slip, no spin), \
             no link collisions."
        );
    }
    if invalid > 0 {
        eprintln!("{invalid} of {} scenarios are invalid", loaded.len());
        return Ok(Exit::Error);
    }
    Ok(Exit::Success)
}

/// Every law, one line each: plant kind, `law`, formula, parameters.
fn list_laws() -> anyhow::Result<Exit> {
    let laws = handsim_scenario::any::laws()?;
    let width = laws.iter().map(|l| l.law.len()).max().unwrap_or(0);
    for l in &laws {
        let parameters: Vec<String> = l.parameters.iter().map(|p| p.to_string()).collect();
        let parameters = if parameters.is_empty() {
            "no parameters".to_string()
        } else {
            parameters.join(", ")
        };
        println!("{:<7}  {:<width$}  {}  [{parameters}]", l.plant, l.law, l.formula);
    }
    Ok(Exit::Success)
}
