//! Exports of a log: one CSV per topic, and a JSON copy that Foxglove opens.
//!
//! The CSV export decodes the MessagePack payloads keeping every float as it is: a NaN or an
//! infinity (e.g. a friction-cone ratio with no normal force) is written `NaN`, `inf`, `-inf`,
//! an absent value (nil) as an empty cell. The Foxglove copy is JSON, which has no infinities
//! or NaN: there they are `null`.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde_json::Value;
use thiserror::Error;

use crate::mcap_log::{self, Log, LoggedMessage, MESSAGE_ENCODING};

#[derive(Debug, Error)]
pub enum ExportError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {source}", path.display())]
    Csv { path: PathBuf, source: csv::Error },
    #[error("{}: mcap: {source}", path.display())]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("message #{index} on {topic}: {detail}")]
    Undecodable {
        index: usize,
        topic: String,
        detail: String,
    },
}

/// A message's payload as `T` (msgpack decoded; other encodings, as a string if UTF-8,
/// through `text`).
fn decode_payload<T: serde::de::DeserializeOwned>(
    index: usize,
    message: &LoggedMessage,
    text: impl FnOnce(String) -> T,
) -> Result<T, ExportError> {
    if message.message_encoding == MESSAGE_ENCODING {
        handsim_wire::codec::decode(&message.data).map_err(|detail| ExportError::Undecodable {
            index,
            topic: message.topic.clone(),
            detail,
        })
    } else {
        Ok(text(String::from_utf8_lossy(&message.data).into_owned()))
    }
}

/// `handsim/<s>/ground_truth` ⇒ `ground_truth.csv`, `handsim/<s>/control/active` ⇒
/// `control_active.csv`.
fn csv_name(session: &str, topic: &str) -> String {
    let prefix = format!("{}/{session}/", handsim_schemas::keys::ROOT);
    let stem = topic.strip_prefix(&prefix).unwrap_or(topic).replace('/', "_");
    format!("{stem}.csv")
}

/// A decoded payload as the CSV export sees it: JSON's shape, but floats kept as they are, so
/// that a NaN or an infinity is a cell of its own (`NaN`, `inf`) and not the empty cell of an
/// absent value.
#[derive(Debug, Clone, PartialEq)]
enum Tree {
    Map(Vec<(String, Tree)>),
    Seq(Vec<Tree>),
    /// A number, a boolean or a string, as its cell's text.
    Cell(String),
    Null,
}

impl<'de> serde::Deserialize<'de> for Tree {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Tree;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("any value")
            }
            fn visit_bool<E>(self, v: bool) -> Result<Tree, E> {
                Ok(Tree::Cell(v.to_string()))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Tree, E> {
                Ok(Tree::Cell(v.to_string()))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Tree, E> {
                Ok(Tree::Cell(v.to_string()))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Tree, E> {
                // Rust's shortest round-trip text, as trajectory.csv writes it.
                Ok(Tree::Cell(v.to_string()))
            }
            fn visit_str<E>(self, v: &str) -> Result<Tree, E> {
                Ok(Tree::Cell(v.to_string()))
            }
            fn visit_bytes<E>(self, v: &[u8]) -> Result<Tree, E> {
                Ok(Tree::Cell(String::from_utf8_lossy(v).into_owned()))
            }
            fn visit_unit<E>(self) -> Result<Tree, E> {
                Ok(Tree::Null)
            }
            fn visit_none<E>(self) -> Result<Tree, E> {
                Ok(Tree::Null)
            }
            fn visit_some<D: serde::Deserializer<'de>>(self, d: D) -> Result<Tree, D::Error> {
                <Tree as serde::Deserialize>::deserialize(d)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Tree, A::Error> {
                let mut items = Vec::new();
                while let Some(item) = seq.next_element()? {
                    items.push(item);
                }
                Ok(Tree::Seq(items))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Tree, A::Error> {
                let mut entries = Vec::new();
                while let Some((key, value)) = map.next_entry::<Tree, Tree>()? {
                    let key = match key {
                        Tree::Cell(k) => k,
                        other => format!("{other:?}"),
                    };
                    entries.push((key, value));
                }
                Ok(Tree::Map(entries))
            }
        }
        d.deserialize_any(V)
    }
}

/// Flattens `value` into `(column, cell)` pairs: `a.b`, `q_rad.0`, …; an absent value (nil)
/// is an empty cell.
fn flatten(prefix: &str, value: &Tree, out: &mut Vec<(String, String)>) {
    let join = |key: &str| {
        if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        }
    };
    match value {
        Tree::Map(entries) => entries.iter().for_each(|(k, v)| flatten(&join(k), v, out)),
        Tree::Seq(items) => items
            .iter()
            .enumerate()
            .for_each(|(i, v)| flatten(&join(&i.to_string()), v, out)),
        Tree::Cell(text) => out.push((prefix.to_string(), text.clone())),
        Tree::Null => out.push((prefix.to_string(), String::new())),
    }
}

/// One topic's CSV being built: columns in order of first appearance, and rows of
/// `(column index, cell)`.
#[derive(Default)]
struct Table {
    columns: Vec<String>,
    by_name: HashMap<String, usize>,
    rows: Vec<Vec<(usize, String)>>,
}

/// One CSV per topic in `dir`: columns `log_time_ns` then every flattened field, in order of
/// first appearance (messages of one topic may differ, e.g. event variants: missing cells are
/// empty). Returns the files written.
pub fn csv(log: &Log, dir: &Path) -> Result<Vec<PathBuf>, ExportError> {
    std::fs::create_dir_all(dir).map_err(|source| ExportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut tables: BTreeMap<&str, Table> = BTreeMap::new();
    for (index, message) in log.messages.iter().enumerate() {
        let mut cells = vec![("log_time_ns".to_string(), message.log_time_ns.to_string())];
        flatten("", &decode_payload(index, message, Tree::Cell)?, &mut cells);
        let Table { columns, by_name, rows } = tables.entry(&message.topic).or_default();
        let row = cells
            .into_iter()
            .map(|(name, cell)| {
                let i = *by_name.entry(name.clone()).or_insert_with(|| {
                    columns.push(name);
                    columns.len() - 1
                });
                (i, cell)
            })
            .collect();
        rows.push(row);
    }
    let mut written = Vec::new();
    for (topic, Table { columns, rows, .. }) in tables {
        let path = dir.join(csv_name(&log.header.session, topic));
        let csv_err = |source| ExportError::Csv {
            path: path.clone(),
            source,
        };
        let mut w = csv::Writer::from_path(&path).map_err(csv_err)?;
        w.write_record(&columns).map_err(csv_err)?;
        for row in rows {
            let mut record = vec![String::new(); columns.len()];
            for (i, cell) in row {
                record[i] = cell;
            }
            w.write_record(&record).map_err(csv_err)?;
        }
        w.flush().map_err(|source| ExportError::Io {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(written)
}

/// A copy of the log with JSON messages (message encoding `json`, the same JSON Schemas) that
/// Foxglove can decode; same topics, times, metadata and attachment.
pub fn foxglove(log: &Log, out: &Path) -> Result<u64, ExportError> {
    let mcap_err = |source| ExportError::Mcap {
        path: out.to_path_buf(),
        source,
    };
    let file = File::create(out).map_err(|source| ExportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("handsim")
        .create(BufWriter::new(file))
        .map_err(mcap_err)?;
    w.write_metadata(&mcap::records::Metadata {
        name: mcap_log::METADATA_NAME.into(),
        metadata: log.metadata.clone(),
    })
    .map_err(mcap_err)?;
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: handsim_wire::unix_time_ns(),
        name: log.header.scenario_file.clone(),
        media_type: mcap_log::SCENARIO_MEDIA_TYPE.into(),
        data: log.header.scenario_source.as_bytes().into(),
    })
    .map_err(mcap_err)?;
    let schemas: HashMap<String, Vec<u8>> = handsim_schemas::all_schemas()
        .into_iter()
        .map(|(name, s)| {
            (
                name.to_string(),
                serde_json::to_vec(&s).expect("a JSON Schema serialises"),
            )
        })
        .collect();
    let mut channels: HashMap<&str, u16> = HashMap::new();
    let mut sequence: HashMap<u16, u32> = HashMap::new();
    let prefix = format!("{}/{}/", handsim_schemas::keys::ROOT, log.header.session);
    for (index, message) in log.messages.iter().enumerate() {
        let channel = match channels.get(message.topic.as_str()) {
            Some(id) => *id,
            None => {
                let message_name = message
                    .topic
                    .strip_prefix(&prefix)
                    .and_then(handsim_wire::message_of_key);
                let schema_id = match message_name {
                    Some(name) => w
                        .add_schema(&mcap_log::schema_name(name), mcap_log::SCHEMA_ENCODING, &schemas[name])
                        .map_err(mcap_err)?,
                    None => 0,
                };
                let id = w
                    .add_channel(schema_id, &message.topic, "json", &BTreeMap::new())
                    .map_err(mcap_err)?;
                channels.insert(&message.topic, id);
                id
            }
        };
        let json =
            serde_json::to_vec(&decode_payload(index, message, Value::String)?).expect("a JSON value serialises");
        let seq = sequence.entry(channel).or_default();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: *seq,
                log_time: message.log_time_ns,
                publish_time: message.publish_time_ns,
            },
            &json,
        )
        .map_err(mcap_err)?;
        *seq += 1;
    }
    w.finish().map_err(mcap_err)?;
    Ok(log.messages.len() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_values_flatten_to_dotted_columns_and_a_nan_is_not_an_absent_value() {
        #[derive(serde::Serialize)]
        struct Object {
            position_m: [u32; 2],
        }
        #[derive(serde::Serialize)]
        struct Message {
            k: u64,
            q_rad: Vec<f64>,
            object: Object,
            id: &'static str,
            x: Option<f64>,
            ratio: f64,
            force_n: f64,
        }
        let bytes = handsim_wire::codec::encode(&Message {
            k: 3,
            q_rad: vec![0.5, -1.0],
            object: Object { position_m: [1, 2] },
            id: "pd",
            x: None,
            ratio: f64::NAN,
            force_n: f64::NEG_INFINITY,
        })
        .unwrap();
        let mut out = Vec::new();
        flatten("", &handsim_wire::codec::decode::<Tree>(&bytes).unwrap(), &mut out);
        let got: Vec<(&str, &str)> = out.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
        assert_eq!(
            got,
            [
                ("k", "3"),
                ("q_rad.0", "0.5"),
                ("q_rad.1", "-1"),
                ("object.position_m.0", "1"),
                ("object.position_m.1", "2"),
                ("id", "pd"),
                ("x", ""),
                ("ratio", "NaN"),
                ("force_n", "-inf"),
            ]
        );
    }

    #[test]
    fn topics_name_their_files() {
        assert_eq!(csv_name("s1", "handsim/s1/ground_truth"), "ground_truth.csv");
        assert_eq!(csv_name("s1", "handsim/s1/control/active"), "control_active.csv");
        assert_eq!(csv_name("s1", "other/key"), "other_key.csv");
    }
}
