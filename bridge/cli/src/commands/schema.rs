//! `handsim schema`: the JSON Schemas of every bus message.

use crate::exit::Exit;

/// Print the JSON Schema of every bus message as one JSON document ({"name": schema, …}); the
/// keys, their QoS and the encoding rules: `handsim protocol`; the protocol: PROTOCOL.md.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_: Args) -> anyhow::Result<Exit> {
    let all: serde_json::Map<String, serde_json::Value> = handsim_schemas::all_schemas()
        .into_iter()
        .map(|(name, schema)| Ok((name.to_string(), serde_json::to_value(schema)?)))
        .collect::<Result<_, serde_json::Error>>()?;
    println!("{}", serde_json::to_string_pretty(&serde_json::Value::Object(all))?);
    Ok(Exit::Success)
}
