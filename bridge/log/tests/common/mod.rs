//! Logs for the verification tests: a run recorded the way the plant service publishes it
//! (the same plant, law and messages, in the same order, without a bus), and copies of a log
//! rewritten with the `mcap` crate — messages dropped or changed, chunks of a chosen size.

use std::borrow::Cow;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use handsim_log::{LogHeader, LogWriter};
use handsim_scenario::{AnyScenario, KindVisitor, PlantKind, Scenario, SimPlant, PRIMARY_CONTROLLER};
use handsim_schemas::{keys, Command, Event, FinishReason};
use handsim_wire::codec::encode;

pub const SESSION: &str = "verify";
/// 500 steps of a pinch that drops its object: contact events on the event topic.
pub const PLANAR: &str = "demo-pinch-hold-or-drop-drop";
pub const SPATIAL: &str = "demo-spatial-free-fall-lossless";

/// A fresh directory for test `name`.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handsim-verify-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// How the recorded run goes.
#[derive(Debug, Clone, Copy, Default)]
pub struct RunShape {
    /// At this step the controller misses its deadline, the run pauses, and a backup
    /// controller joins and takes over (the state is published again, for it).
    pub takeover_at: Option<u64>,
}

/// Records scenario `scenario` (a file of `scenarios/`) to `dir/run.mcap` as the plant service
/// publishes it; returns the log's path and the run's last step.
pub fn record(dir: &Path, scenario: &str, shape: RunShape) -> (PathBuf, u64) {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{scenario}.toml"));
    let source = std::fs::read_to_string(&file).unwrap();
    let scenario = AnyScenario::from_source(source, &file).unwrap();
    let path = dir.join("run.mcap");
    let header = LogHeader::of(scenario.header(), SESSION);
    let steps = scenario.visit(Record {
        log: LogWriter::create(&path, &header).unwrap(),
        shape,
    });
    (path, steps)
}

struct Record {
    log: LogWriter,
    shape: RunShape,
}

impl Record {
    fn put(&mut self, suffix: &str, message: &impl serde::Serialize) {
        let key = format!("{}/{SESSION}/{suffix}", keys::ROOT);
        let bytes = encode(message).unwrap();
        self.log.write(&key, handsim_wire::codec::ENCODING, &bytes, 0).unwrap();
    }
}

impl KindVisitor for Record {
    type Output = u64;
    fn visit<K: PlantKind>(mut self, scenario: &Scenario<K>) -> u64 {
        let mut plant = scenario.build_plant().unwrap();
        let description = K::description(scenario, &plant, SESSION);
        let truth = keys::ground_truth_suffix(<K::Plant as SimPlant>::SPACE);
        // Published periodically until a controller is live.
        self.put(keys::DESCRIPTION, &description);
        self.put(keys::DESCRIPTION, &description);
        let mut id = PRIMARY_CONTROLLER.to_string();
        self.put(
            keys::EVENT,
            &Event::ControllerJoined {
                controller_id: id.clone(),
                instance: "c1".into(),
                k: 0,
            },
        );
        self.put(
            keys::EVENT,
            &Event::ControllerActivated {
                controller_id: id.clone(),
                k: 0,
            },
        );
        let joints = plant.joint_count();
        self.put(truth, &plant.ground_truth(&vec![0.0; joints], None));
        let mut law = K::build_law(scenario, &id).unwrap();
        law.reset();
        let steps = scenario.timing.steps;
        let mut previous: Option<Command> = None;
        for k in 0..=steps {
            let mut state = plant.state(scenario.sensors, &id);
            self.put(keys::STATE, &state);
            if let Some(command) = &previous {
                for e in plant.events() {
                    self.put(keys::EVENT, &e);
                }
                self.put(truth, &plant.ground_truth(&command.torques_nm, Some(command)));
            }
            if self.shape.takeover_at == Some(k) {
                let backup = "backup".to_string();
                let events = [
                    Event::DeadlineMissed {
                        controller_id: id.clone(),
                        k,
                        waited_ns: 1_000_000_000,
                    },
                    Event::RunPaused {
                        k,
                        detail: format!("controller {id} missed the deadline"),
                    },
                    Event::ControllerJoined {
                        controller_id: backup.clone(),
                        instance: "c2".into(),
                        k,
                    },
                    Event::ControllerActivated {
                        controller_id: backup.clone(),
                        k,
                    },
                    Event::RunResumed {
                        k,
                        controller_id: backup.clone(),
                    },
                ];
                for e in events {
                    self.put(keys::EVENT, &e);
                }
                id = backup;
                law = K::build_law(scenario, PRIMARY_CONTROLLER).unwrap();
                law.reset();
                state = plant.state(scenario.sensors, &id);
                self.put(keys::STATE, &state);
            }
            let mut command = Command {
                k,
                controller_id: id.clone(),
                torques_nm: vec![0.0; joints],
                instance: Some(format!("{id}-instance")),
                signals: Vec::new(),
            };
            law.answer(&state, &mut command.torques_nm, &mut command.signals)
                .unwrap();
            self.put(keys::COMMAND, &command);
            if k == steps {
                break;
            }
            plant
                .advance(scenario.timing.control_period_ns, &command.torques_nm)
                .unwrap();
            previous = Some(command);
        }
        self.put(
            keys::EVENT,
            &Event::RunFinished {
                k: steps,
                reason: FinishReason::Completed,
            },
        );
        self.log.finish().unwrap();
        steps
    }
}

/// Copies the log `source` to `target` through the `mcap` crate (metadata, attachment,
/// channels and schemas as they are), each message through `edit` (its key suffix and payload ⇒
/// the new payload, `None` drops it), closing a chunk every `per_chunk` messages.
pub fn rewrite(
    source: &Path,
    target: &Path,
    per_chunk: usize,
    mut edit: impl FnMut(&str, &[u8]) -> Option<Vec<u8>>,
) -> PathBuf {
    rewrite_messages(source, target, per_chunk, |suffix, message| {
        let data = edit(suffix, &message.data)?;
        message.data = Cow::Owned(data);
        Some(())
    })
}

/// [`rewrite`], each whole message (channel included) through `edit` (`None` drops it).
pub fn rewrite_messages(
    source: &Path,
    target: &Path,
    per_chunk: usize,
    mut edit: impl FnMut(&str, &mut mcap::Message<'_>) -> Option<()>,
) -> PathBuf {
    let bytes = std::fs::read(source).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished log");
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(None);
    let mut w = options.create(BufWriter::new(File::create(target).unwrap())).unwrap();
    for index in &summary.metadata_indexes {
        w.write_metadata(&mcap::read::metadata(&bytes, index).unwrap()).unwrap();
    }
    for index in &summary.attachment_indexes {
        w.attach(&mcap::read::attachment(&bytes, index).unwrap()).unwrap();
    }
    let prefix = format!("{}/{SESSION}/", keys::ROOT);
    let mut written = 0usize;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let mut message = message.unwrap();
        let suffix = message.channel.topic.strip_prefix(&prefix).unwrap_or("").to_string();
        if edit(&suffix, &mut message).is_none() {
            continue;
        }
        w.write(&message).unwrap();
        written += 1;
        if written.is_multiple_of(per_chunk) {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
    target.to_path_buf()
}

/// `channel` owning its schema, so that an edit of [`rewrite_messages`] may put it on any message.
pub fn owned_channel(channel: &mcap::Channel<'_>) -> std::sync::Arc<mcap::Channel<'static>> {
    let schema = channel.schema.as_ref().map(|s| {
        std::sync::Arc::new(mcap::Schema {
            id: s.id,
            name: s.name.clone(),
            encoding: s.encoding.clone(),
            data: Cow::Owned(s.data.to_vec()),
        })
    });
    std::sync::Arc::new(mcap::Channel {
        id: channel.id,
        topic: channel.topic.clone(),
        schema,
        message_encoding: channel.message_encoding.clone(),
        metadata: channel.metadata.clone(),
    })
}

/// The step `k` of a message with one (states, commands, ground truths, bus events).
pub fn step_of(payload: &[u8]) -> Option<u64> {
    handsim_wire::codec::decode::<handsim_wire::Stamp>(payload).ok()?.k
}
