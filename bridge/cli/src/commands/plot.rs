//! `handsim plot`: PNG or SVG figures of a recorded planar run.

use std::path::PathBuf;

use crate::exit::Exit;

/// Plot a recorded run (run.mcap) as PNG or SVG figures in the layout of the papers' figures
/// (force errors, α_i, object coordinates and θ, Δθ̄, energies; angles clockwise as in the
/// papers), and the tip contacts' slip velocity and friction-cone ratio with their slip
/// intervals (slip.png).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The log.
    pub log: PathBuf,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// File format of the figures.
    #[arg(long, value_enum, default_value_t = Format::Png)]
    pub format: Format,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Svg,
}

#[cfg(feature = "view")]
pub fn run(args: Args) -> anyhow::Result<Exit> {
    use handsim_log::{mcap_log, replay};
    use handsim_view::plot;
    let log = mcap_log::read(&args.log)?;
    let (description, truths) = replay::ground_truths(&log)?;
    let format = match args.format {
        Format::Png => plot::Format::Png,
        Format::Svg => plot::Format::Svg,
    };
    for f in plot::write_figures(&description, &truths, &args.out, format)? {
        println!("{}", f.path.display());
    }
    Ok(Exit::Success)
}

#[cfg(not(feature = "view"))]
pub fn run(_: Args) -> anyhow::Result<Exit> {
    anyhow::bail!(crate::recording::NO_VIEW)
}
