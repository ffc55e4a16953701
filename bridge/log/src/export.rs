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

use handsim_schemas::{keys, Description};

use crate::mcap_log::{self, Log, LoggedMessage, MESSAGE_ENCODING, WALL_CLOCK_START_KEY};
use crate::scene;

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
        decode_msgpack(index, message)
    } else {
        Ok(text(String::from_utf8_lossy(&message.data).into_owned()))
    }
}

/// A MessagePack payload as `T`.
fn decode_msgpack<T: serde::de::DeserializeOwned>(index: usize, message: &LoggedMessage) -> Result<T, ExportError> {
    handsim_wire::codec::decode(&message.data).map_err(|detail| ExportError::Undecodable {
        index,
        topic: message.topic.clone(),
        detail,
    })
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

/// The per-joint vectors of handsim's messages (all joints, finger after finger in model
/// order): their CSV columns are named `<field>.<finger>.<joint>`.
const JOINT_VECTORS: [&str; 3] = ["q_rad", "qdot_rad_per_s", "torques_nm"];

/// `<finger>.<joint>` for every joint of the plant, in model order: the description's joint
/// name when it starts with its finger's (handsim's `left.q1`), else prefixed with it.
fn joint_names(description: &Description) -> Vec<String> {
    description
        .fingers
        .iter()
        .flat_map(|f| {
            let prefix = format!("{}.", f.name);
            f.joints.iter().map(move |j| {
                if j.starts_with(&prefix) {
                    j.clone()
                } else {
                    format!("{prefix}{j}")
                }
            })
        })
        .collect()
}

/// Flattens `value` into `(column, cell)` pairs: `a.b`, `tips.0`, …; an absent value (nil) is
/// an empty cell. A top-level [`JOINT_VECTORS`] field with one value per entry of `joints`
/// is named by them (`q_rad.left.j1`), any other sequence by index.
fn flatten(prefix: &str, value: &Tree, joints: &[String], out: &mut Vec<(String, String)>) {
    let join = |key: &str| {
        if prefix.is_empty() {
            key.to_string()
        } else {
            format!("{prefix}.{key}")
        }
    };
    match value {
        Tree::Map(entries) => entries.iter().for_each(|(k, v)| match v {
            Tree::Seq(items)
                if prefix.is_empty() && JOINT_VECTORS.contains(&k.as_str()) && items.len() == joints.len() =>
            {
                items
                    .iter()
                    .zip(joints)
                    .for_each(|(v, joint)| flatten(&format!("{k}.{joint}"), v, &[], out))
            }
            _ => flatten(&join(k), v, &[], out),
        }),
        Tree::Seq(items) => items
            .iter()
            .enumerate()
            .for_each(|(i, v)| flatten(&join(&i.to_string()), v, &[], out)),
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
/// empty); joints named by the log's description (`q_rad.<finger>.<joint>`; by index in a log
/// without one). Returns the files written.
pub fn csv(log: &Log, dir: &Path) -> Result<Vec<PathBuf>, ExportError> {
    std::fs::create_dir_all(dir).map_err(|source| ExportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let joints = description(log)?.as_ref().map(joint_names).unwrap_or_default();
    let mut tables: BTreeMap<&str, Table> = BTreeMap::new();
    for (index, message) in log.messages.iter().enumerate() {
        let mut cells = vec![("log_time_ns".to_string(), message.log_time_ns.to_string())];
        flatten("", &decode_payload(index, message, Tree::Cell)?, &joints, &mut cells);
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

/// What [`foxglove`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FoxgloveCopy {
    /// The log's messages, as JSON.
    pub messages: u64,
    /// `foxglove.SceneUpdate`s on [`scene::TOPIC`] (none without a description in the log).
    pub scene_updates: u64,
}

/// A copy of the log that Foxglove opens and draws: the log's messages as JSON (message encoding
/// `json`, the same JSON Schemas but for `signals` and nullable numbers), same topics, metadata and attachment, and a
/// [`scene`] of the hand every [`scene::PERIOD_NS`] of simulation time.
///
/// - **Times**: log times are the run's wall clock, the log's [`WALL_CLOCK_START_KEY`] plus the
///   simulation time (Foxglove shows the date of the run, not 1970); the simulation time stays in
///   the messages (`time_ns`, `k`), publish times stay the receipt times (see
///   `wall_clock_start_ns` for a log that starts mid-run).
/// - **Numbers**: JSON has no NaN or infinities: they are `null`, and the copy's schemas allow
///   `null` for every number.
/// - **Signals**: `command.signals` and the ground truths' `signals`, `[name, value]` pairs on
///   the bus, are a map `{"name": value}`, so that a plot path is `signals.theta_hat_rad`; a
///   name repeated in one message keeps its last value.
pub fn foxglove(log: &Log, out: &Path) -> Result<FoxgloveCopy, ExportError> {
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
    let start_ns = wall_clock_start_ns(log);
    w.attach(&mcap::Attachment {
        log_time: start_ns,
        create_time: handsim_wire::unix_time_ns(),
        name: log.header.scenario_file.clone(),
        media_type: mcap_log::SCENARIO_MEDIA_TYPE.into(),
        data: log.header.scenario_source.as_bytes().into(),
    })
    .map_err(mcap_err)?;
    let schemas: HashMap<String, Vec<u8>> = handsim_schemas::all_schemas()
        .into_iter()
        .map(|(name, s)| {
            let mut s = serde_json::to_value(&s).expect("a JSON Schema serialises");
            copy_schema(&mut s);
            (
                name.to_string(),
                serde_json::to_vec(&s).expect("a JSON value serialises"),
            )
        })
        .collect();
    let description = description(log)?;
    let mut scene_channel = None;
    let mut next_scene_ns = 0;
    let mut scene_updates = 0;
    let mut channels: HashMap<&str, u16> = HashMap::new();
    let mut sequence: HashMap<u16, u32> = HashMap::new();
    let prefix = format!("{}/{}/", handsim_schemas::keys::ROOT, log.header.session);
    for (index, message) in log.messages.iter().enumerate() {
        let message_name = message
            .topic
            .strip_prefix(&prefix)
            .and_then(handsim_wire::message_of_key);
        let channel = match channels.get(message.topic.as_str()) {
            Some(id) => *id,
            None => {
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
        let mut value = decode_payload(index, message, Value::String)?;
        signals_as_map(&mut value);
        let json = serde_json::to_vec(&value).expect("a JSON value serialises");
        let seq = sequence.entry(channel).or_default();
        let log_time_ns = start_ns.saturating_add(message.log_time_ns);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: *seq,
                log_time: log_time_ns,
                publish_time: message.publish_time_ns,
            },
            &json,
        )
        .map_err(mcap_err)?;
        *seq += 1;
        let Some(description) = &description else {
            continue;
        };
        if message.log_time_ns < next_scene_ns {
            continue;
        }
        let hand = match message_name {
            Some(keys::GROUND_TRUTH) => scene::Hand::planar(&decode_msgpack(index, message)?),
            Some(keys::GROUND_TRUTH_SPATIAL) => scene::Hand::spatial(&decode_msgpack(index, message)?),
            _ => continue,
        };
        let scene_channel = match scene_channel {
            Some(id) => id,
            None => {
                let schema_id = w
                    .add_schema(
                        scene::SCHEMA_NAME,
                        mcap_log::SCHEMA_ENCODING,
                        scene::SCHEMA_JSON.as_bytes(),
                    )
                    .map_err(mcap_err)?;
                let id = w
                    .add_channel(schema_id, scene::TOPIC, "json", &BTreeMap::new())
                    .map_err(mcap_err)?;
                *scene_channel.insert(id)
            }
        };
        let update = scene::update(description, &hand, log_time_ns);
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: scene_channel,
                sequence: scene_updates as u32,
                log_time: log_time_ns,
                publish_time: message.publish_time_ns,
            },
            &serde_json::to_vec(&update).expect("a JSON value serialises"),
        )
        .map_err(mcap_err)?;
        scene_updates += 1;
        // On the grid of periods: a late step does not shift the later updates.
        next_scene_ns = (message.log_time_ns / scene::PERIOD_NS + 1) * scene::PERIOD_NS;
    }
    w.finish().map_err(mcap_err)?;
    Ok(FoxgloveCopy {
        messages: log.messages.len() as u64,
        scene_updates,
    })
}

/// The run's wall-clock start (see [`foxglove`]), ns since the Unix epoch: the log's
/// [`WALL_CLOCK_START_KEY`] when it holds the run from its first state; for a recorder that
/// attached mid-run (or a log without the key), its first state's receipt time less its
/// simulation time.
fn wall_clock_start_ns(log: &Log) -> u64 {
    let state = log.topic(keys::STATE);
    let first_state = log.messages.iter().find(|m| m.topic == state);
    let recorded = log.metadata.get(WALL_CLOCK_START_KEY).and_then(|v| v.parse().ok());
    match (recorded, first_state) {
        (Some(start_ns), None) => start_ns,
        (Some(start_ns), Some(first)) if first.log_time_ns == 0 => start_ns,
        (_, Some(first)) => first.publish_time_ns.saturating_sub(first.log_time_ns),
        (None, None) => 0,
    }
}

/// The plant's description (its first publication in the log), if the log has one.
fn description(log: &Log) -> Result<Option<Description>, ExportError> {
    let topic = log.topic(keys::DESCRIPTION);
    log.messages
        .iter()
        .enumerate()
        .find(|(_, m)| m.topic == topic && m.message_encoding == MESSAGE_ENCODING)
        .map(|(index, m)| decode_msgpack(index, m))
        .transpose()
}

/// `"signals": [[name, value], …]` ⇒ `"signals": {name: value, …}` in a message's JSON.
fn signals_as_map(message: &mut Value) {
    let Some(signals) = message.get_mut(SIGNALS) else {
        return;
    };
    let Value::Array(pairs) = signals else {
        return;
    };
    let map: Option<serde_json::Map<String, Value>> = pairs
        .iter()
        .map(|pair| match pair.as_array().map(Vec::as_slice) {
            Some([Value::String(name), value]) => Some((name.clone(), value.clone())),
            _ => None,
        })
        .collect();
    if let Some(map) = map {
        *signals = Value::Object(map);
    }
}

/// A message's JSON Schema for the copy: `signals` a map of names to numbers (see
/// [`signals_as_map`]), and every number nullable, since JSON has no NaN or infinities (an
/// infinite `link_clearance_m`, a NaN signal) and the copy writes them `null`.
fn copy_schema(schema: &mut Value) {
    if let Some(signals) = schema.get_mut("properties").and_then(|p| p.get_mut(SIGNALS)) {
        let description = signals.get("description").cloned();
        *signals = serde_json::json!({
            "type": "object",
            "additionalProperties": {"type": "number"},
        });
        if let Some(d) = description {
            signals["description"] = d;
        }
    }
    numbers_nullable(schema);
}

/// `"type": "number"` ⇒ `"type": ["number", "null"]`, everywhere in `schema`.
fn numbers_nullable(schema: &mut Value) {
    match schema {
        Value::Object(map) => {
            if map.get("type").and_then(Value::as_str) == Some("number") {
                map.insert("type".into(), serde_json::json!(["number", "null"]));
            }
            if let Some(Value::Array(types)) = map.get_mut("type") {
                if types.iter().any(|t| t == "number") && !types.iter().any(|t| t == "null") {
                    types.push("null".into());
                }
            }
            map.values_mut().for_each(numbers_nullable);
        }
        Value::Array(items) => items.iter_mut().for_each(numbers_nullable),
        _ => {}
    }
}

const SIGNALS: &str = "signals";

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
        let joints = ["left.base".to_string(), "right.base".to_string()];
        flatten(
            "",
            &handsim_wire::codec::decode::<Tree>(&bytes).unwrap(),
            &joints,
            &mut out,
        );
        let got: Vec<(&str, &str)> = out.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
        assert_eq!(
            got,
            [
                ("k", "3"),
                ("q_rad.left.base", "0.5"),
                ("q_rad.right.base", "-1"),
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
    fn signals_become_a_map_and_their_schema_follows() {
        let mut command = serde_json::json!({"k": 1, "signals": [["theta_hat_rad", 0.25], ["f_d_left_n", null]]});
        signals_as_map(&mut command);
        assert_eq!(
            command,
            serde_json::json!({"k": 1, "signals": {"theta_hat_rad": 0.25, "f_d_left_n": null}})
        );
        // Not pairs of a name and a value: left as they are.
        let mut odd = serde_json::json!({"signals": [[1, 2]]});
        signals_as_map(&mut odd);
        assert_eq!(odd, serde_json::json!({"signals": [[1, 2]]}));
        let (_, schema) = handsim_schemas::all_schemas()
            .into_iter()
            .find(|(name, _)| *name == "command")
            .unwrap();
        let mut schema = serde_json::to_value(schema).unwrap();
        copy_schema(&mut schema);
        assert_eq!(schema["properties"]["signals"]["type"], "object");
        assert_eq!(
            schema["properties"]["signals"]["additionalProperties"]["type"],
            serde_json::json!(["number", "null"])
        );
        assert_eq!(
            schema["properties"]["torques_nm"]["items"]["type"],
            serde_json::json!(["number", "null"])
        );
    }

    #[test]
    fn the_wall_clock_start_is_the_recorded_one_unless_the_log_starts_mid_run() {
        let state = |log_time_ns: u64, publish_time_ns: u64| LoggedMessage {
            topic: "handsim/s1/state".into(),
            message_encoding: MESSAGE_ENCODING.into(),
            schema_name: String::new(),
            schema_encoding: String::new(),
            log_time_ns,
            publish_time_ns,
            data: vec![],
        };
        let log = |recorded: Option<u64>, messages: Vec<LoggedMessage>| Log {
            header: crate::LogHeader {
                session: "s1".into(),
                scenario_name: "x".into(),
                scenario_file: "x.toml".into(),
                scenario_source: String::new(),
                control_period_ns: 500_000,
            },
            metadata: recorded
                .map(|t| (WALL_CLOCK_START_KEY.to_string(), t.to_string()))
                .into_iter()
                .collect(),
            messages,
            truncated: None,
            corrupt: vec![],
        };
        let start_ns = 1_700_000_000_000_000_000;
        // From the run's first state: the recorded start.
        let from_start = vec![state(0, start_ns + 3_000_000), state(500_000, start_ns + 4_000_000)];
        assert_eq!(wall_clock_start_ns(&log(Some(start_ns), from_start.clone())), start_ns);
        // Without the key: the first state's receipt.
        assert_eq!(wall_clock_start_ns(&log(None, from_start)), start_ns + 3_000_000);
        // Attached at simulation time 2 s: its receipt then, less 2 s.
        let attached = vec![state(2_000_000_000, start_ns + 9_000_000_000)];
        assert_eq!(
            wall_clock_start_ns(&log(Some(start_ns + 8_000_000_000), attached)),
            start_ns + 7_000_000_000
        );
    }

    #[test]
    fn topics_name_their_files() {
        assert_eq!(csv_name("s1", "handsim/s1/ground_truth"), "ground_truth.csv");
        assert_eq!(csv_name("s1", "handsim/s1/control/active"), "control_active.csv");
        assert_eq!(csv_name("s1", "other/key"), "other_key.csv");
    }
}
