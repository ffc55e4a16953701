//! `handsim protocol`: the bus protocol's key table and encoding rules.

use crate::exit::Exit;

/// Print every bus key (publisher, payload, QoS) and the encoding rules of the payloads: the
/// reference tables of PROTOCOL.md, which specifies the protocol (`handsim schema` prints the
/// messages' JSON Schemas).
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_: Args) -> anyhow::Result<Exit> {
    print!("{}", handsim_wire::protocol::reference());
    Ok(Exit::Success)
}
