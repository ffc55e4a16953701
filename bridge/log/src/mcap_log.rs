//! MCAP logs of the bus: every message on its own channel with its exact bytes.
//!
//! Layout of a handsim log (`run.mcap`):
//! * one channel per Zenoh key (`handsim/<s>/state`, `…/command`, …), message encoding
//!   [`MESSAGE_ENCODING`] (`msgpack`: the bus bytes, untouched), schema encoding
//!   [`SCHEMA_ENCODING`] (`jsonschema`, from [`handsim_schemas::all_schemas`]); a key handsim
//!   does not know is logged too, schemaless, with its Zenoh encoding as message encoding;
//! * a payload over [`MAX_RECORDED_PAYLOAD_BYTES`] (never one of handsim's: 20 × 10 MB of
//!   garbage once took a log from 24 to 234 MB) as its size and first bytes only, an
//!   [`Oversize`] record on `<key>/oversize`;
//! * log time = simulation time in ns (`time_ns`, else `k · control_period_ns`, else the last
//!   one seen), publish time = wall-clock receipt time (ns since the Unix epoch);
//! * a metadata record [`METADATA_NAME`] (scenario name, session, handsim version, git commit,
//!   schema version, control period, the wall-clock start [`WALL_CLOCK_START_KEY`]) and the scenario file as an attachment, both written
//!   first so that they survive a crash;
//! * zstd chunks closed at least every [`FLUSH_PERIOD`] (a crash loses the open chunk and the
//!   recorder's short backlog: less than the last second), and the summary written by [`LogWriter::finish`] on every clean stop.
//!
//! [`read`] reads a log back, tolerating a truncated tail (a killed recorder) and corrupt
//! chunks: it returns what the complete, intact chunks hold, and says where it stopped and
//! which records (at which byte offsets) it skipped.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use handsim_scenario::any::Header;
use handsim_schemas::{keys, SCHEMA_VERSION};
use handsim_wire::{
    codec, message_of_key, unix_time_ns, BusMessage, MessageSink, SinkError, SinkReport, Stamp,
    MAX_RECORDED_PAYLOAD_BYTES, OVERSIZE_HEAD_BYTES,
};
use thiserror::Error;

/// Message encoding of every handsim channel (registered in the MCAP spec).
pub const MESSAGE_ENCODING: &str = "msgpack";
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Name of the metadata record.
pub const METADATA_NAME: &str = "handsim";
/// Metadata key of the wall-clock time the log was created at, ns since the Unix epoch: for a
/// plant's own log (`handsim run`, `handsim plant`), the run's start, where the Foxglove copy
/// anchors its log times (a recorder attached mid-run writes its own start). Not reproducible,
/// so `replay --verify` never compares it.
pub const WALL_CLOCK_START_KEY: &str = "wall_clock_start_unix_ns";
pub const SCENARIO_MEDIA_TYPE: &str = "application/toml";
/// A chunk is closed (and so readable after a crash) at least this often.
pub const FLUSH_PERIOD: Duration = Duration::from_millis(500);

/// The handsim version and the git commit it was built from.
pub const HANDSIM_VERSION: &str = env!("CARGO_PKG_VERSION");
pub const GIT_COMMIT: &str = env!("HANDSIM_GIT_COMMIT");

#[derive(Debug, Error)]
pub enum LogError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: mcap: {source}", path.display())]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("{}: not a handsim log: {detail}", path.display())]
    NotHandsim { path: PathBuf, detail: String },
}

/// What a log says about its run (its metadata record and scenario attachment).
#[derive(Debug, Clone, PartialEq)]
pub struct LogHeader {
    pub session: String,
    pub scenario_name: String,
    /// File name of the scenario (the attachment's name).
    pub scenario_file: String,
    /// The scenario file's text, verbatim.
    pub scenario_source: String,
    pub control_period_ns: u64,
}

impl LogHeader {
    /// The header of a log of `scenario` on session `session`.
    pub fn of(scenario: Header<'_>, session: &str) -> Self {
        Self {
            session: session.into(),
            scenario_name: scenario.name.to_string(),
            scenario_file: scenario.path.file_name().map_or_else(
                || format!("{}.toml", scenario.name),
                |n| n.to_string_lossy().into_owned(),
            ),
            scenario_source: scenario.source.to_string(),
            control_period_ns: scenario.timing.control_period_ns,
        }
    }
}

/// Writes a handsim MCAP log.
pub struct LogWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    session_prefix: String,
    control_period_ns: u64,
    schema_ids: HashMap<&'static str, u16>,
    channels: HashMap<String, Channel>,
    last_time_ns: u64,
    last_flush: Instant,
    messages: u64,
}

struct Channel {
    id: u16,
    next_sequence: u32,
}

impl LogWriter {
    /// Creates `path` and writes the header records (metadata, scenario attachment, schemas).
    pub fn create(path: &Path, header: &LogHeader) -> Result<Self, LogError> {
        let io = |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mcap_err = mcap_error(path);
        let file = File::create(path).map_err(io)?;
        // zstd's fastest level, in the writer's own thread (mcap's default starts a worker per
        // CPU): the recorder shares two cores with the lockstep and must stay in its low-priority
        // thread.
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(0)
            .profile("handsim")
            .library(format!("handsim {HANDSIM_VERSION}"));
        let mut writer = options.create(BufWriter::new(file)).map_err(&mcap_err)?;
        let now_ns = unix_time_ns();
        let metadata = BTreeMap::from([
            ("session".to_string(), header.session.clone()),
            ("scenario".to_string(), header.scenario_name.clone()),
            ("scenario_file".to_string(), header.scenario_file.clone()),
            ("handsim_version".to_string(), HANDSIM_VERSION.to_string()),
            ("git_commit".to_string(), GIT_COMMIT.to_string()),
            ("schema_version".to_string(), SCHEMA_VERSION.to_string()),
            ("control_period_ns".to_string(), header.control_period_ns.to_string()),
            (WALL_CLOCK_START_KEY.to_string(), now_ns.to_string()),
        ]);
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.into(),
                metadata,
            })
            .map_err(&mcap_err)?;
        writer
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: now_ns,
                name: header.scenario_file.clone(),
                media_type: SCENARIO_MEDIA_TYPE.into(),
                data: header.scenario_source.as_bytes().into(),
            })
            .map_err(&mcap_err)?;
        let mut schema_ids = HashMap::new();
        for (name, schema) in handsim_schemas::all_schemas() {
            let text = serde_json::to_vec(&schema).expect("a JSON Schema serialises");
            let id = writer
                .add_schema(&schema_name(name), SCHEMA_ENCODING, &text)
                .map_err(&mcap_err)?;
            schema_ids.insert(name, id);
        }
        writer.flush().map_err(&mcap_err)?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            session_prefix: format!("{}/{}/", keys::ROOT, header.session),
            control_period_ns: header.control_period_ns,
            schema_ids,
            channels: HashMap::new(),
            last_time_ns: 0,
            last_flush: Instant::now(),
            messages: 0,
        })
    }

    /// One bus message (its key, Zenoh encoding and exact payload) ⇒ the log. A payload
    /// over [`MAX_LOGGED_PAYLOAD_BYTES`] is logged as an [`Oversize`] record on the channel
    /// `<key>/oversize` instead.
    pub fn write(
        &mut self,
        key: &str,
        zenoh_encoding: &str,
        payload: &[u8],
        publish_time_ns: u64,
    ) -> Result<(), LogError> {
        if payload.len() > MAX_RECORDED_PAYLOAD_BYTES {
            return self.write_oversize(key, zenoh_encoding, payload.len(), payload, publish_time_ns);
        }
        let channel_id = self.channel(key, zenoh_encoding)?;
        let channel = self.channels.get_mut(key).expect("just added");
        let sequence = channel.next_sequence;
        channel.next_sequence = channel.next_sequence.wrapping_add(1);
        if let Ok(stamp) = codec::decode::<Stamp>(payload) {
            if let Some(t) = stamp
                .time_ns
                .or(stamp.k.map(|k| k.saturating_mul(self.control_period_ns)))
            {
                self.last_time_ns = t;
            }
        }
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: self.last_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer
            .write_to_known_channel(&header, payload)
            .map_err(mcap_error(&self.path))?;
        self.messages += 1;
        self.flush_if_due()
    }

    /// A payload of `size_bytes` over [`MAX_RECORDED_PAYLOAD_BYTES`], of which `head` holds the
    /// first bytes (at least [`OVERSIZE_HEAD_BYTES`]) ⇒ its [`Oversize`] record.
    fn write_oversize(
        &mut self,
        key: &str,
        zenoh_encoding: &str,
        size_bytes: usize,
        head: &[u8],
        publish_time_ns: u64,
    ) -> Result<(), LogError> {
        let record = Oversize {
            size_bytes: size_bytes as u64,
            zenoh_encoding: zenoh_encoding.to_string(),
            head: head[..OVERSIZE_HEAD_BYTES.min(head.len())].to_vec(),
        };
        let bytes = codec::encode(&record).expect("an Oversize record encodes");
        let key = format!("{key}/{OVERSIZE_SUFFIX}");
        self.write(&key, MESSAGE_ZENOH_ENCODING, &bytes, publish_time_ns)
    }

    /// Closes the current chunk if the last one is [`FLUSH_PERIOD`] old.
    pub fn flush_if_due(&mut self) -> Result<(), LogError> {
        if self.last_flush.elapsed() >= FLUSH_PERIOD {
            self.writer.flush().map_err(mcap_error(&self.path))?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// Writes the summary and closes the file; returns the number of messages logged.
    pub fn finish(mut self) -> Result<u64, LogError> {
        self.writer.finish().map_err(mcap_error(&self.path))?;
        Ok(self.messages)
    }

    fn channel(&mut self, key: &str, zenoh_encoding: &str) -> Result<u16, LogError> {
        if let Some(c) = self.channels.get(key) {
            return Ok(c.id);
        }
        let message = key.strip_prefix(&self.session_prefix).and_then(message_of_key);
        let (schema_id, encoding) = match message {
            Some(name) => (self.schema_ids[name], MESSAGE_ENCODING),
            None => (0, zenoh_encoding),
        };
        let metadata = BTreeMap::from([("zenoh_encoding".to_string(), zenoh_encoding.to_string())]);
        let id = self
            .writer
            .add_channel(schema_id, key, encoding, &metadata)
            .map_err(mcap_error(&self.path))?;
        self.channels.insert(key.to_string(), Channel { id, next_sequence: 0 });
        Ok(id)
    }
}

/// The channel of a key's oversized payloads is `<key>/oversize` (no handsim message's key).
pub const OVERSIZE_SUFFIX: &str = "oversize";
/// The Zenoh encoding of handsim's messages (and of [`Oversize`] records).
const MESSAGE_ZENOH_ENCODING: &str = handsim_schemas::ENCODING;

/// What the log keeps of a payload over [`MAX_RECORDED_PAYLOAD_BYTES`] (MessagePack, on
/// `<key>/oversize`): its size, its encoding and its first [`OVERSIZE_HEAD_BYTES`] bytes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Oversize {
    pub size_bytes: u64,
    pub zenoh_encoding: String,
    pub head: Vec<u8>,
}

/// The log as a sink of the bus recorder: every message, in arrival order.
impl MessageSink for LogWriter {
    fn message(&mut self, m: &BusMessage) -> Result<(), SinkError> {
        if m.payload_len > m.payload.len() {
            // The recorder kept the head only.
            return Ok(self.write_oversize(&m.key, &m.encoding, m.payload_len, &m.payload, m.received_unix_ns)?);
        }
        Ok(self.write(&m.key, &m.encoding, &m.payload, m.received_unix_ns)?)
    }
    fn idle(&mut self) -> Result<(), SinkError> {
        Ok(self.flush_if_due()?)
    }
    fn finish(self: Box<Self>) -> Result<SinkReport, SinkError> {
        let logged = LogWriter::finish(*self)?;
        Ok(SinkReport { logged, dropped: 0 })
    }
}

/// MCAP schema name of a message (`handsim.state`, …).
pub fn schema_name(message: &str) -> String {
    format!("handsim.{message}")
}

fn mcap_error(path: &Path) -> impl Fn(mcap::McapError) -> LogError + '_ {
    move |source| LogError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}

// ---------------------------------------------------------------------------------------------
// Reading.

/// A finished log's size in bytes and its messages per topic, from its summary section (a log
/// without one was not finished: an error).
pub fn message_counts(path: &Path) -> Result<(u64, BTreeMap<String, u64>), LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let not_finished = |detail: &str| LogError::NotHandsim {
        path: path.to_path_buf(),
        detail: detail.into(),
    };
    let summary = mcap::Summary::read(&bytes)
        .map_err(mcap_error(path))?
        .ok_or_else(|| not_finished("no summary section: the log was not finished"))?;
    let stats = summary.stats.ok_or_else(|| not_finished("no statistics record"))?;
    let counts = stats
        .channel_message_counts
        .iter()
        .map(|(id, n)| {
            let topic = summary
                .channels
                .get(id)
                .map_or_else(|| format!("channel {id}"), |c| c.topic.clone());
            (topic, *n)
        })
        .collect();
    Ok((bytes.len() as u64, counts))
}

/// One logged message.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedMessage {
    /// The Zenoh key (MCAP topic).
    pub topic: String,
    pub message_encoding: String,
    /// Its channel's schema name and encoding (empty for a schemaless channel).
    pub schema_name: String,
    pub schema_encoding: String,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// A record of the file that could not be read (a chunk failing its CRC or decompression, a
/// damaged record header), skipped: the records after it are read on.
#[derive(Debug, Clone, PartialEq)]
pub struct CorruptRecord {
    /// Byte offset of the record in the file.
    pub offset: u64,
    /// Where its messages would be in [`Log::messages`] (the index of the first message after it).
    pub at_message: usize,
    pub detail: String,
}

impl std::fmt::Display for CorruptRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "the record at byte {}: {}", self.offset, self.detail)
    }
}

/// A log read back.
#[derive(Debug, Clone)]
pub struct Log {
    pub header: LogHeader,
    /// The whole metadata record (version, commit, …).
    pub metadata: BTreeMap<String, String>,
    /// In file order (the bus order as the recorder saw it).
    pub messages: Vec<LoggedMessage>,
    /// Why reading stopped before the end (a truncated file), if it did.
    pub truncated: Option<String>,
    /// Records skipped as unreadable, in file order.
    pub corrupt: Vec<CorruptRecord>,
}

impl Log {
    /// The topic of key `handsim/<session>/<suffix>` of this log's session.
    pub fn topic(&self, suffix: &str) -> String {
        format!("{}/{}/{suffix}", keys::ROOT, self.header.session)
    }
}

/// Reads a handsim log, checking chunk CRCs. A truncated tail ends the messages (noted in
/// [`Log::truncated`]); a corrupt chunk is skipped and the chunks after it are read on (noted in
/// [`Log::corrupt`]); a missing metadata record or scenario attachment is an error.
pub fn read(path: &Path) -> Result<Log, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(mcap_error(path)(mcap::McapError::BadMagic));
    }
    let mut records = Records::default();
    records.walk(&bytes);
    let not_handsim = |detail: String| {
        let why = match records.corrupt.first() {
            Some(c) => format!("{detail} ({c})"),
            None => detail,
        };
        LogError::NotHandsim {
            path: path.to_path_buf(),
            detail: why,
        }
    };
    let metadata = records
        .metadata
        .take()
        .ok_or_else(|| not_handsim(format!("no {METADATA_NAME:?} metadata record")))?;
    let (scenario_file, scenario_source) = records
        .attachment
        .take()
        .ok_or_else(|| not_handsim("no scenario attachment".to_string()))?;
    let field = |name: &str| {
        metadata
            .get(name)
            .cloned()
            .ok_or_else(|| not_handsim(format!("metadata has no {name:?}")))
    };
    let control_period_ns = field("control_period_ns")?
        .parse()
        .map_err(|e| not_handsim(format!("control_period_ns: {e}")))?;
    let header = LogHeader {
        session: field("session")?,
        scenario_name: field("scenario")?,
        scenario_file,
        scenario_source,
        control_period_ns,
    };
    Ok(Log {
        header,
        metadata,
        messages: records.messages,
        truncated: records.truncated,
        corrupt: records.corrupt,
    })
}

/// A channel as its messages need it.
struct ChannelInfo {
    topic: String,
    message_encoding: String,
    schema_name: String,
    schema_encoding: String,
}

/// The records of a file, walked one by one by their own framing (opcode, length) so that a
/// bad chunk is skipped rather than ending the read.
#[derive(Default)]
struct Records {
    metadata: Option<BTreeMap<String, String>>,
    attachment: Option<(String, String)>,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, ChannelInfo>,
    messages: Vec<LoggedMessage>,
    truncated: Option<String>,
    corrupt: Vec<CorruptRecord>,
}

/// Opcode (1 byte) and length (8 bytes) before every record's body.
const RECORD_HEADER_LEN: usize = 9;

impl Records {
    fn walk(&mut self, bytes: &[u8]) {
        // The summary, when the file has one, lists every chunk: after a damaged record header
        // the walk goes on at the next chunk.
        let chunk_starts: Vec<u64> = mcap::Summary::read(bytes)
            .ok()
            .flatten()
            .map(|s| s.chunk_indexes.iter().map(|c| c.chunk_start_offset).collect())
            .unwrap_or_default();
        let mut offset = mcap::MAGIC.len();
        loop {
            let Some(head) = bytes.get(offset..offset + RECORD_HEADER_LEN) else {
                self.truncated = Some(format!("the file ends at byte {} without a footer", bytes.len()));
                return;
            };
            let opcode = head[0];
            let length = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
            let body_start = offset + RECORD_HEADER_LEN;
            let body = usize::try_from(length)
                .ok()
                .and_then(|l| body_start.checked_add(l))
                .and_then(|end| bytes.get(body_start..end));
            let known = (mcap::records::op::HEADER..=mcap::records::op::DATA_END).contains(&opcode);
            let (Some(body), true) = (body, known) else {
                // A cut tail, or a damaged record header: the next chunk, if the summary knows one.
                let detail = if known {
                    format!("its length ({length} bytes) runs past the end of the file")
                } else {
                    format!("unknown opcode {opcode:#04x}")
                };
                match chunk_starts.iter().find(|&&s| s > offset as u64) {
                    Some(&next) => {
                        self.skip(offset, detail);
                        offset = next as usize;
                        continue;
                    }
                    None => {
                        self.truncated = Some(format!("the record at byte {offset} is cut: {detail}"));
                        return;
                    }
                }
            };
            if opcode == mcap::records::op::FOOTER {
                return;
            }
            if let Err(detail) = self.record(opcode, body) {
                self.skip(offset, detail);
            }
            offset = body_start + body.len();
        }
    }

    fn skip(&mut self, offset: usize, detail: String) {
        self.corrupt.push(CorruptRecord {
            offset: offset as u64,
            at_message: self.messages.len(),
            detail,
        });
    }

    /// One top-level record; `Err`: why it is unreadable (nothing of it is kept).
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<(), String> {
        use mcap::records::Record;
        match mcap::parse_record(opcode, body).map_err(|e| e.to_string())? {
            Record::Metadata(m) if m.name == METADATA_NAME => self.metadata = Some(m.metadata),
            Record::Attachment { header, data, .. } if header.media_type == SCENARIO_MEDIA_TYPE => {
                self.attachment = Some((header.name, String::from_utf8_lossy(&data).into_owned()))
            }
            Record::Chunk { header, data } => {
                // All of a chunk or nothing: its CRC is checked at its end.
                let inner = mcap::read::ChunkReader::new(header, &data)
                    .and_then(|records| records.collect::<Result<Vec<_>, _>>())
                    .map_err(|e| format!("chunk: {e}"))?;
                let mut chunk = Vec::new();
                for record in inner {
                    self.inner(record, &mut chunk)?;
                }
                self.messages.append(&mut chunk);
            }
            other => {
                let mut message = Vec::new();
                self.inner(other, &mut message)?;
                self.messages.append(&mut message);
            }
        }
        Ok(())
    }

    /// A schema, channel or message record (in a chunk or not) ⇒ `messages`.
    fn inner(&mut self, record: mcap::records::Record<'_>, messages: &mut Vec<LoggedMessage>) -> Result<(), String> {
        use mcap::records::Record;
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                let (schema_name, schema_encoding) = match c.schema_id {
                    0 => Default::default(),
                    id => self
                        .schemas
                        .get(&id)
                        .cloned()
                        .ok_or_else(|| format!("channel {} names an unknown schema {id}", c.topic))?,
                };
                let info = ChannelInfo {
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    schema_name,
                    schema_encoding,
                };
                self.channels.insert(c.id, info);
            }
            Record::Message { header, data } => {
                let c = self
                    .channels
                    .get(&header.channel_id)
                    .ok_or_else(|| format!("a message on unknown channel {}", header.channel_id))?;
                messages.push(LoggedMessage {
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    schema_name: c.schema_name.clone(),
                    schema_encoding: c.schema_encoding.clone(),
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    data: data.into_owned(),
                });
            }
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_schemas::{Command, State};

    fn header() -> LogHeader {
        LogHeader {
            session: "s1".into(),
            scenario_name: "demo".into(),
            scenario_file: "demo.toml".into(),
            scenario_source: "name = \"demo\"\n".into(),
            control_period_ns: 1_000_000,
        }
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("handsim-mcap-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("run.mcap")
    }

    #[test]
    fn an_oversized_payload_is_logged_as_its_size_and_first_bytes() {
        let path = temp("oversize");
        let mut log = LogWriter::create(&path, &header()).unwrap();
        let garbage: Vec<u8> = (0..10_000_000u32).map(|i| (i % 251) as u8).collect();
        for _ in 0..20 {
            log.write("handsim/s1/command", "application/octet-stream", &garbage, 1)
                .unwrap();
        }
        let command = codec::encode(&Command::default()).unwrap();
        log.write("handsim/s1/command", "application/msgpack", &command, 2)
            .unwrap();
        assert_eq!(log.finish().unwrap(), 21);
        assert!(
            std::fs::metadata(&path).unwrap().len() < 1_000_000,
            "200 MB of garbage is not logged"
        );
        let back = read(&path).unwrap();
        let oversize: Vec<&LoggedMessage> = back
            .messages
            .iter()
            .filter(|m| m.topic == "handsim/s1/command/oversize")
            .collect();
        assert_eq!(oversize.len(), 20);
        let record: Oversize = codec::decode(&oversize[0].data).unwrap();
        assert_eq!(record.size_bytes, 10_000_000);
        assert_eq!(record.zenoh_encoding, "application/octet-stream");
        assert_eq!(record.head, garbage[..OVERSIZE_HEAD_BYTES]);
        // The valid command is logged as it is, on its own channel.
        let commands: Vec<&LoggedMessage> = back
            .messages
            .iter()
            .filter(|m| m.topic == "handsim/s1/command")
            .collect();
        assert_eq!((commands.len(), commands[0].data.as_slice()), (1, command.as_slice()));
    }

    #[test]
    fn messages_round_trip_with_their_bytes_and_simulation_times() {
        let path = temp("round-trip");
        let mut log = LogWriter::create(&path, &header()).unwrap();
        let state = codec::encode(&State {
            k: 2,
            time_ns: 2_000_000,
            ..State::default()
        })
        .unwrap();
        let command = codec::encode(&Command {
            k: 3,
            controller_id: "pd".into(),
            ..Command::default()
        })
        .unwrap();
        log.write("handsim/s1/state", "application/msgpack", &state, 11)
            .unwrap();
        log.write("handsim/s1/command", "application/msgpack", &command, 12)
            .unwrap();
        log.write("handsim/s1/user/extra", "text/plain", b"hello", 13).unwrap();
        assert_eq!(log.finish().unwrap(), 3);

        let back = read(&path).unwrap();
        assert_eq!(back.header, header());
        assert_eq!(back.metadata["git_commit"], GIT_COMMIT);
        assert_eq!(back.truncated, None);
        let got: Vec<_> = back
            .messages
            .iter()
            .map(|m| {
                (
                    m.topic.as_str(),
                    m.message_encoding.as_str(),
                    m.log_time_ns,
                    m.data.clone(),
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                ("handsim/s1/state", "msgpack", 2_000_000, state),
                ("handsim/s1/command", "msgpack", 3_000_000, command),
                // No time of its own: the last one seen.
                ("handsim/s1/user/extra", "text/plain", 3_000_000, b"hello".to_vec()),
            ]
        );
        assert_eq!(back.topic(keys::STATE), "handsim/s1/state");
    }

    #[test]
    fn a_truncated_log_gives_its_complete_chunks() {
        let path = temp("truncated");
        let mut log = LogWriter::create(&path, &header()).unwrap();
        for k in 0..100u64 {
            let state = codec::encode(&State {
                k,
                time_ns: k * 1_000_000,
                ..State::default()
            })
            .unwrap();
            log.write("handsim/s1/state", "application/msgpack", &state, 0).unwrap();
            if k == 49 {
                log.writer.flush().unwrap();
            }
        }
        log.finish().unwrap();
        let full = std::fs::read(&path).unwrap();
        // Cut inside the last chunk: the one before (50 states) stays readable.
        let summary = mcap::Summary::read(&full).unwrap().unwrap();
        let last = summary.chunk_indexes.last().unwrap();
        std::fs::write(&path, &full[..last.chunk_start_offset as usize + 20]).unwrap();
        let back = read(&path).unwrap();
        assert!(back.truncated.is_some());
        assert_eq!(back.messages.len(), 50);
        assert_eq!(back.messages[49].log_time_ns, 49_000_000);
    }

    #[test]
    fn a_file_without_handsim_metadata_is_refused() {
        let path = temp("foreign");
        let mut w = mcap::Writer::new(BufWriter::new(File::create(&path).unwrap())).unwrap();
        w.finish().unwrap();
        drop(w);
        assert!(matches!(read(&path), Err(LogError::NotHandsim { .. })));
        std::fs::write(&path, b"not an mcap").unwrap();
        assert!(matches!(read(&path), Err(LogError::Mcap { .. })));
    }
}
