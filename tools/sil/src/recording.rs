//! The MCAP recording of a SIL run: the channel list, the schemas, a writer that keeps the file
//! readable when its process dies and closes it with a digest of its contents, and the reader
//! that proves a file before anything uses it ([`read_verified`]).
//!
//! Foxglove channels carry Foxglove's well-known messages (`foxglove.FrameTransform`,
//! `foxglove.SceneUpdate`, `foxglove.Log`) from the Foxglove SDK: its types, its protobuf
//! encoding, its schemas. Plot channels are JSON with their own `lander.*` JSON Schemas
//! (Foxglove plots any JSON field). The raw sensor frames
//! and commands are protobuf (`lander.SensorFrame`, `lander.ActuatorCmd`, the schema embedded:
//! [`proto`]) that keeps every bit of `interfaces::msgs::{SensorFrame, ActuatorCmd}` for exact
//! replay. Every message's `sequence` is its frame index k and its log time the flight time
//! \[ns since the scenario epoch\].

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};

pub mod proto;
mod read;
pub use read::{CHUNK_LIMIT, MAX_EXPANSION, ReadBack, Verdict, read_verified};
#[cfg(test)]
mod tests;

/// One channel of the recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Topic.
    pub topic: &'static str,
    /// Schema name (empty: no schema).
    pub schema: &'static str,
    /// Message encoding.
    pub encoding: &'static str,
    /// What it carries.
    pub doc: &'static str,
}

/// Raw sensor frames.
pub const SENSOR_FRAME: ChannelSpec = ChannelSpec {
    topic: "/sil/sensor_frame",
    schema: proto::SENSOR_FRAME_SCHEMA,
    encoding: "protobuf",
    doc: "every sensor frame the flight software flew, `interfaces::msgs::SensorFrame` field for field (a frame the host refused is absent)",
};
/// Raw commands.
pub const ACTUATOR_CMD: ChannelSpec = ChannelSpec {
    topic: "/sil/actuator_cmd",
    schema: proto::ACTUATOR_CMD_SCHEMA,
    encoding: "protobuf",
    doc: "every command the host sent, `interfaces::msgs::ActuatorCmd` field for field",
};
/// Frames the host refused.
pub const HELD: ChannelSpec = ChannelSpec {
    topic: "/sil/held",
    schema: "lander.Held",
    encoding: "json",
    doc: "frames the host refused and answered with its previous command",
};
/// Poses.
pub const TF: ChannelSpec = ChannelSpec {
    topic: "/tf",
    schema: "foxglove.FrameTransform",
    encoding: "protobuf",
    doc: "true (`lander`) and estimated (`lander_estimate`) body poses in the frame `site` (landing frame at the true site: x downrange, y crossrange, z up), 5 Hz",
};
/// 3D scene.
pub const SCENE: ChannelSpec = ChannelSpec {
    topic: "/scene",
    schema: "foxglove.SceneUpdate",
    encoding: "protobuf",
    doc: "the site, the Moon, the vehicle, and the true and estimated trajectories as lines (every 10 s and at the end)",
};
/// Navigation error.
pub const NAV_ERROR: ChannelSpec = ChannelSpec {
    topic: "/nav/error",
    schema: "lander.NavError",
    encoding: "json",
    doc: "truth minus estimate (position, velocity: LVLH m, m/s; attitude: body arcsec) with the filter's and LinCov's ±3σ, 5 Hz",
};
/// Dispersions.
pub const DISPERSION: ChannelSpec = ChannelSpec {
    topic: "/gnc/dispersion",
    schema: "lander.Dispersion",
    encoding: "json",
    doc: "truth minus the reference trajectory at the same time (LVLH of the reference) and the ΔV dispersion, 5 Hz",
};
/// ΔV.
pub const DV: ChannelSpec =
    ChannelSpec { topic: "/gnc/dv", schema: "lander.DeltaV", encoding: "json", doc: "true and estimated ΔV, 5 Hz" };
/// Thrust.
pub const THRUST: ChannelSpec = ChannelSpec {
    topic: "/gnc/thrust",
    schema: "lander.Thrust",
    encoding: "json",
    doc: "commanded and true thrust acceleration, commanded torque, phase, 5 Hz",
};
/// Residuals of each aiding sensor, in [`interfaces::msgs::Sensor`] order after the IMU.
pub const RESIDUALS: [ChannelSpec; 5] = [
    ChannelSpec {
        topic: "/nav/residual/star_tracker",
        schema: "lander.Residual",
        encoding: "json",
        doc: "star-tracker residual [rad], NIS and the gate's decision, per measurement",
    },
    ChannelSpec {
        topic: "/nav/residual/altimeter",
        schema: "lander.Residual",
        encoding: "json",
        doc: "altimeter residual [m], NIS and the gate's decision, per measurement",
    },
    ChannelSpec {
        topic: "/nav/residual/trn",
        schema: "lander.Residual",
        encoding: "json",
        doc: "TRN residual [m], NIS and the gate's decision, per measurement",
    },
    ChannelSpec {
        topic: "/nav/residual/velocimeter",
        schema: "lander.Residual",
        encoding: "json",
        doc: "velocimeter residual [m/s], NIS and the gate's decision, per measurement",
    },
    ChannelSpec {
        topic: "/nav/residual/hda",
        schema: "lander.Residual",
        encoding: "json",
        doc: "HDA imager residual [m], NIS and the gate's decision, per measurement",
    },
];
/// The flight software's input counters.
pub const SENSORS: ChannelSpec = ChannelSpec {
    topic: "/nav/sensors",
    schema: "lander.SensorCounters",
    encoding: "json",
    doc: "per sensor: measurements accepted, refused (invalid, time, gate), silences, unused; frames missed and refused, covariance faults; 1 Hz",
};
/// Log.
pub const LOG: ChannelSpec = ChannelSpec {
    topic: "/log",
    schema: "foxglove.Log",
    encoding: "protobuf",
    doc: "phase changes, PDI, rejected measurements, refused frames and commands, envelope violations, faults, the end",
};
/// Summary.
pub const SUMMARY: ChannelSpec = ChannelSpec {
    topic: "/sil/summary",
    schema: "lander.SilSummary",
    encoding: "json",
    doc: "written once at the end: how the run ended and the envelope check",
};

/// Every channel, in the order they are created.
pub fn channels() -> Vec<ChannelSpec> {
    let mut v = vec![SENSOR_FRAME, ACTUATOR_CMD, HELD, TF, SCENE, NAV_ERROR, DISPERSION, DV, THRUST];
    v.extend(RESIDUALS);
    v.push(SENSORS);
    v.push(LOG);
    v.push(SUMMARY);
    v
}

/// Name of the attachment that holds the scenario (TOML) of the run.
pub const SCENARIO_ATTACHMENT: &str = "scenario.toml";
/// Name of the metadata record with the run's identity.
pub const RUN_METADATA: &str = "lander.run";
/// Name of the metadata record that closes the data of a recording: its [`Digest`] (`digest`, 16
/// hex digits), the number of messages it covers (`messages`) and how the writer ended (`end`:
/// [`END_FINISHED`] or [`END_DROPPED`]).
pub const DIGEST_METADATA: &str = "lander.digest";
/// `end` of a writer that was finished: the run ended and the recording holds all of it.
pub const END_FINISHED: &str = "finished";
/// `end` of a writer dropped without being finished (its process failed with an error): what the
/// file holds is proven, but the run did not end there, so the reader calls it incomplete.
pub const END_DROPPED: &str = "dropped";
/// `end` of a recording [`recover`] rewrote from one whose writer died: a complete, indexed MCAP
/// file (any reader's seeking and streaming modes read it), holding the run only up to the last
/// record the dead writer completed, so the reader still calls it incomplete.
pub const END_RECOVERED: &str = "recovered";

/// The running digest of a recording: the scenario attachment, the run metadata and every
/// message, in the order they are written, each field of each message (topic, schema, encoding,
/// sequence, log time, payload) with its length. The writer keeps it as it writes and stores it
/// last ([`DIGEST_METADATA`]); the reader recomputes it over what it read, so an edit that kept
/// the MCAP CRCs valid (or recomputed them) is still found.
///
/// The word-wise FNV-1a of `harness::run::digest_command` (same offset basis, prime and
/// shift-xor), over 8-byte little-endian words. It is tamper *evidence* against edits and
/// damage, not cryptography: anyone who edits a recording can recompute it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Digest {
    h: u64,
    messages: u64,
}

impl Default for Digest {
    fn default() -> Self {
        Digest { h: harness::run::DIGEST_START, messages: 0 }
    }
}

/// What a digested item is; each starts with its tag, so no sequence of items can be read as
/// another.
const TAG_SCENARIO: u64 = 1;
const TAG_METADATA: u64 = 2;
const TAG_MESSAGE: u64 = 3;

impl Digest {
    fn word(&mut self, w: u64) {
        let h = (self.h ^ w).wrapping_mul(0x0000_0100_0000_01b3);
        self.h = h ^ (h >> 29);
    }

    fn bytes(&mut self, b: &[u8]) {
        self.word(b.len() as u64);
        let mut words = b.chunks_exact(8);
        for w in &mut words {
            let mut a = [0u8; 8];
            a.copy_from_slice(w);
            self.word(u64::from_le_bytes(a));
        }
        let rest = words.remainder();
        if !rest.is_empty() {
            let mut a = [0u8; 8];
            a[..rest.len()].copy_from_slice(rest);
            self.word(u64::from_le_bytes(a));
        }
    }

    /// The scenario attachment's bytes.
    pub fn scenario(&mut self, toml: &[u8]) {
        self.word(TAG_SCENARIO);
        self.bytes(toml);
    }

    /// The run metadata.
    pub fn metadata(&mut self, meta: &BTreeMap<String, String>) {
        self.word(TAG_METADATA);
        self.word(meta.len() as u64);
        for (k, v) in meta {
            self.bytes(k.as_bytes());
            self.bytes(v.as_bytes());
        }
    }

    /// One message, every field a [`Message`] read back has.
    pub fn message(&mut self, topic: &str, schema: &str, encoding: &str, sequence: u32, log_time: u64, data: &[u8]) {
        self.word(TAG_MESSAGE);
        self.bytes(topic.as_bytes());
        self.bytes(schema.as_bytes());
        self.bytes(encoding.as_bytes());
        self.word(u64::from(sequence));
        self.word(log_time);
        self.bytes(data);
        self.messages += 1;
    }

    /// The digest value.
    pub fn value(&self) -> u64 {
        self.h
    }

    /// Messages digested.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// The content of the [`DIGEST_METADATA`] record.
    pub fn record(&self, end: &str) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("digest".to_owned(), format!("{:016x}", self.h)),
            ("messages".to_owned(), self.messages.to_string()),
            ("end".to_owned(), end.to_owned()),
        ])
    }
}

fn vec3_schema() -> Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn lvlh_schema() -> Value {
    json!({"type": "object", "properties": {
        "downrange": {"type": "number"}, "crossrange": {"type": "number"}, "up": {"type": "number"}}})
}

/// A channel's schema: its encoding (`protobuf`: a serialized `FileDescriptorSet`;
/// `jsonschema`) and data. Foxglove's well-known messages carry the Foxglove SDK's own schemas.
pub fn schema_data(c: &ChannelSpec) -> Result<(&'static str, Vec<u8>)> {
    use foxglove::Encode;
    let sdk = |s: Option<foxglove::Schema>| -> Result<(&'static str, Vec<u8>)> {
        let s = s.ok_or_else(|| anyhow::anyhow!("the Foxglove SDK has no schema for {}", c.schema))?;
        Ok(("protobuf", s.data.into_owned()))
    };
    match (c.encoding, c.schema) {
        ("protobuf", "foxglove.FrameTransform") => sdk(foxglove::messages::FrameTransform::get_schema()),
        ("protobuf", "foxglove.SceneUpdate") => sdk(foxglove::messages::SceneUpdate::get_schema()),
        ("protobuf", "foxglove.Log") => sdk(foxglove::messages::Log::get_schema()),
        ("protobuf", proto::SENSOR_FRAME_SCHEMA | proto::ACTUATOR_CMD_SCHEMA) => {
            Ok(("protobuf", proto::descriptor_set()))
        }
        ("protobuf", other) => bail!("no protobuf schema {other}"),
        _ => Ok(("jsonschema", serde_json::to_vec(&schema_json(c.schema))?)),
    }
}

/// The JSON Schema of a schema name.
pub fn schema_json(name: &str) -> Value {
    let axes3 = json!({"type": "object", "properties": {"pos_m": lvlh_schema(), "vel_m_s": lvlh_schema(), "att_arcsec": vec3_schema()}});
    let body = match name {
        "lander.NavError" => json!({"type": "object", "properties": {
            "t_s": {"type": "number"}, "phase": {"type": "string"}, "error": axes3.clone(),
            "filter_plus_3sigma": axes3.clone(), "filter_minus_3sigma": axes3.clone(),
            "lincov_plus_3sigma": axes3.clone(), "lincov_minus_3sigma": axes3,
            "attitude_error_arcsec": {"type": "number"}}}),
        "lander.Dispersion" => json!({"type": "object", "properties": {
            "t_s": {"type": "number"}, "pos_m": lvlh_schema(), "vel_m_s": lvlh_schema(), "dv_m_s": {"type": "number"}}}),
        "lander.DeltaV" => json!({"type": "object", "properties": {
            "t_s": {"type": "number"}, "true_m_s": {"type": "number"}, "estimate_m_s": {"type": "number"}, "error_m_s": {"type": "number"}}}),
        "lander.Thrust" => json!({"type": "object", "properties": {
            "t_s": {"type": "number"}, "phase": {"type": "string"}, "commanded_m_s2": {"type": "number"},
            "true_m_s2": {"type": "number"}, "commanded_body_m_s2": vec3_schema(), "torque_body_n_m": vec3_schema()}}),
        "lander.Residual" => json!({"type": "object", "properties": {
            "t_s": {"type": "number"}, "residual": {"type": "array", "items": {"type": "number"}},
            "nis": {"type": "number"}, "dim": {"type": "integer"}, "accepted": {"type": "boolean"}, "gate": {"type": "number"}}}),
        "lander.SensorCounters" => {
            let int = json!({"type": "integer"});
            let counters = json!({"type": "object", "properties": {
                "accepted": int, "rejected_invalid": int, "rejected_time": int, "rejected_gate": int,
                "silences": int, "unused_ambiguous": int}});
            let sensors: serde_json::Map<String, Value> =
                interfaces::msgs::Sensor::ALL.iter().map(|s| (s.name().to_owned(), counters.clone())).collect();
            json!({"type": "object", "properties": {
                "t_s": {"type": "number"}, "sensors": {"type": "object", "properties": sensors},
                "frames_missed": int, "frames_rejected_time": int, "time_resyncs": int,
                "covariance_faults": int, "guidance_rejects": int}})
        }
        "lander.Held" => {
            json!({"type": "object", "properties": {"frame": {"type": "integer"}, "t_s": {"type": "number"}}})
        }
        "lander.SilSummary" => json!({"type": "object"}),
        _ => json!({"type": "object"}),
    };
    let mut b = body;
    if let Some(o) = b.as_object_mut() {
        o.insert("$schema".into(), json!("https://json-schema.org/draft/2020-12/schema"));
        o.insert("title".into(), json!(name));
    }
    b
}

/// The recording writer. [`RecordingWriter::finish`] closes the data with the [`Digest`]
/// record and writes the summary and footer; dropped unfinished, it writes the digest record with
/// `end` [`END_DROPPED`] (mcap's writer then finishes the file on drop).
pub struct RecordingWriter<W: Write + Seek> {
    w: mcap::Writer<W>,
    ids: BTreeMap<&'static str, u16>,
    digest: Digest,
    finished: bool,
    /// Added to every time handed to `write_*` to give the message's log and publish time.
    epoch_ns: u64,
    /// The live view every message is also sent to.
    live: Option<crate::live::Live>,
}

impl<W: Write + Seek> std::fmt::Debug for RecordingWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordingWriter")
            .field("channels", &self.ids)
            .field("digest", &self.digest)
            .finish_non_exhaustive()
    }
}

/// The flight time of a message's log time, given the recording's epoch (both in ns; the epoch
/// since 1970): a recording made before scenarios had an epoch stamped flight time itself, which
/// is earlier than any epoch a scenario may give after 1970-01-01 plus 1e6 s.
pub fn flight_ns(log_time: u64, epoch_ns: u64) -> u64 {
    log_time.checked_sub(epoch_ns).unwrap_or(log_time)
}

/// A writer that keeps nothing (the live view without a recording): it counts what it is
/// given so that the MCAP writer's seeks and offsets are consistent.
#[derive(Debug, Default)]
pub struct Discard {
    pos: u64,
    len: u64,
}

impl Write for Discard {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.pos += buf.len() as u64;
        self.len = self.len.max(self.pos);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Discard {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        let target = match to {
            std::io::SeekFrom::Start(p) => Some(p),
            std::io::SeekFrom::End(d) => self.len.checked_add_signed(d),
            std::io::SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = target.ok_or_else(|| std::io::Error::other("seek before the start"))?;
        Ok(self.pos)
    }
}

impl RecordingWriter<BufWriter<std::fs::File>> {
    /// Creates `path` with every channel, the scenario attachment and the run metadata.
    pub fn create(path: &std::path::Path, scenario_toml: &str, meta: BTreeMap<String, String>) -> Result<Self> {
        let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        Self::new(BufWriter::new(f), scenario_toml, meta)
    }
}

impl<W: Write + Seek> RecordingWriter<W> {
    /// A recording on `w`.
    pub fn new(w: W, scenario_toml: &str, meta: BTreeMap<String, String>) -> Result<Self> {
        // zstd, single-threaded (the recorder shares two cores with three other processes);
        // chunks of 1 MiB with message indexes; summary, chunk and statistics records at the end.
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(1 << 20))
            .profile("")
            .create(w)?;
        w.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: SCENARIO_ATTACHMENT.into(),
            media_type: "application/toml".into(),
            data: std::borrow::Cow::Owned(scenario_toml.as_bytes().to_vec()),
        })?;
        let mut digest = Digest::default();
        digest.scenario(scenario_toml.as_bytes());
        digest.metadata(&meta);
        w.write_metadata(&mcap::records::Metadata { name: RUN_METADATA.into(), metadata: meta })?;
        let mut ids = BTreeMap::new();
        let mut schema_ids: BTreeMap<&str, u16> = BTreeMap::new();
        for c in channels() {
            let schema_id = if c.schema.is_empty() {
                0
            } else if let Some(id) = schema_ids.get(c.schema) {
                *id
            } else {
                let (encoding, data) = schema_data(&c)?;
                let id = w.add_schema(c.schema, encoding, &data)?;
                schema_ids.insert(c.schema, id);
                id
            };
            let id = w.add_channel(schema_id, c.topic, c.encoding, &BTreeMap::new())?;
            ids.insert(c.topic, id);
        }
        Ok(RecordingWriter { w, ids, digest, finished: false, epoch_ns: 0, live: None })
    }

    /// Times handed to `write_*` are from now on nanoseconds since `epoch_ns` (nanoseconds since
    /// 1970-01-01T00:00:00Z: the scenario's `time.epoch_utc`), so that log and publish times are
    /// real instants. Without it (a rewrite of messages already stamped) they are written as given.
    #[must_use]
    pub fn with_epoch_ns(mut self, epoch_ns: u64) -> Self {
        self.epoch_ns = epoch_ns;
        self
    }

    /// Every message written from now on is also sent, with the same bytes and log time, to the
    /// clients of `live`.
    #[must_use]
    pub fn with_live(mut self, live: crate::live::Live) -> Self {
        self.live = Some(live);
        self
    }

    /// The live view, if any.
    pub fn live(&self) -> Option<&crate::live::Live> {
        self.live.as_ref()
    }

    /// The epoch the times handed to `write_*` count from \[ns since 1970\] (JSON timestamps in
    /// the messages use it too).
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }

    /// Writes raw bytes on `channel`, at `t_ns` after the epoch ([`with_epoch_ns`](Self::with_epoch_ns)).
    pub fn write_bytes(&mut self, channel: &ChannelSpec, frame: u64, t_ns: u64, data: &[u8]) -> Result<()> {
        let Some(&channel_id) = self.ids.get(channel.topic) else { bail!("no channel {}", channel.topic) };
        let sequence = frame.min(u64::from(u32::MAX)) as u32;
        let Some(t_ns) = self.epoch_ns.checked_add(t_ns) else {
            bail!("a log time of {t_ns} ns after the epoch {} ns does not fit in 64 bits", self.epoch_ns)
        };
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader { channel_id, sequence, log_time: t_ns, publish_time: t_ns },
            data,
        )?;
        self.digest.message(channel.topic, channel.schema, channel.encoding, sequence, t_ns, data);
        if let Some(l) = &self.live {
            l.log(channel.topic, data, t_ns);
        }
        Ok(())
    }

    /// Writes a JSON value on `channel`.
    pub fn write_json(&mut self, channel: &ChannelSpec, frame: u64, t_ns: u64, v: &Value) -> Result<()> {
        let bytes = serde_json::to_vec(v)?;
        self.write_bytes(channel, frame, t_ns, &bytes)
    }

    /// Ends the current chunk and pushes everything to the file: after this the file is readable
    /// up to here even if the process dies.
    pub fn flush(&mut self) -> Result<()> {
        self.w.flush()?;
        Ok(())
    }

    /// The digest of everything written so far.
    pub fn digest(&self) -> Digest {
        self.digest
    }

    /// Closes the data with the digest record, then writes the summary section and the footer.
    pub fn finish(self) -> Result<()> {
        self.finish_as(END_FINISHED)
    }

    /// [`finish`](Self::finish) with the digest record's `end` set to `end`.
    fn finish_as(mut self, end: &str) -> Result<()> {
        self.finished = true;
        let metadata = self.digest.record(end);
        self.w.write_metadata(&mcap::records::Metadata { name: DIGEST_METADATA.into(), metadata })?;
        self.w.finish()?;
        Ok(())
    }
}

impl<W: Write + Seek> Drop for RecordingWriter<W> {
    fn drop(&mut self) {
        if !self.finished {
            // Best effort: the process is failing already; mcap's writer finishes the file when
            // it is dropped right after this.
            let metadata = self.digest.record(END_DROPPED);
            let _ = self.w.write_metadata(&mcap::records::Metadata { name: DIGEST_METADATA.into(), metadata });
        }
    }
}

/// A message read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// Topic.
    pub topic: String,
    /// Schema name ("" without a schema).
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Sequence (frame index).
    pub sequence: u32,
    /// Log time \[ns\].
    pub log_time: u64,
    /// Payload.
    pub data: Vec<u8>,
}

/// What [`recover`] read and wrote.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Recovery {
    /// The damaged recording.
    pub input: String,
    /// The recovered file.
    pub output: String,
    /// The reader's verdict on the input.
    pub input_verdict: String,
    /// Bytes of the input read as complete records.
    pub input_bytes_read: u64,
    /// Bytes of the input after its last complete record (lost: an unfinished chunk or record).
    pub input_bytes_lost: u64,
    /// Messages recovered (every message of the input's complete records).
    pub messages: u64,
    /// Messages per topic.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Flight time of the last message recovered (its log time less the scenario's epoch)
    /// \[s\], if any.
    pub last_flight_time_s: Option<f64>,
    /// The recovered file's digest (the same as the input's over the same messages), 16 hex digits.
    pub digest: String,
}

/// Rewrites the readable part of a recording whose writer died (`--fault kill-recorder@K`, a
/// killed or crashed recorder: no summary, no footer, perhaps an unfinished chunk) as a complete,
/// indexed MCAP file at `output`: the same scenario, run metadata, channels and messages, in the
/// same order, then a digest record with `end` [`END_RECOVERED`], the summary and the footer.
///
/// Refuses, writing nothing: an input that is complete (nothing to recover), one that is corrupt
/// (its messages are not proven: a damaged chunk or a changed message is not laundered into a
/// valid file), one without its scenario, `output` the same file as `input`, and an `output`
/// that exists. The file is written next to `output` and renamed into place, so a failure
/// leaves no partial `output`.
pub fn recover(input: &std::path::Path, output: &std::path::Path) -> Result<Recovery> {
    let bytes = std::fs::read(input).with_context(|| format!("reading {}", input.display()))?;
    if output.exists() {
        bail!("{} exists: recover writes a new file and overwrites nothing", output.display());
    }
    let rb = read_verified(&bytes);
    let (start, end) = match &rb.verdict {
        Verdict::Complete => bail!("{}: complete and valid: there is nothing to recover", input.display()),
        Verdict::Corrupt { .. } => {
            bail!("{}: {}: not recovered (a damaged file's messages are not proven)", input.display(), rb.verdict)
        }
        Verdict::Incomplete { start, end, .. } => (*start, *end),
    };
    let Some(scenario) = rb.scenario_toml.as_deref() else {
        bail!("{}: no scenario attachment was read: the writer died before its first records", input.display())
    };
    let epoch_ns = sim::scenario::parse(SCENARIO_ATTACHMENT, scenario).map_or(0, |s| s.time.epoch_utc.unix_ns());
    let specs = channels();
    let mut per_topic = BTreeMap::new();
    let tmp = output.with_file_name(format!(
        ".{}.partial",
        output.file_name().map_or("recovered".into(), |n| n.to_string_lossy().into_owned())
    ));
    let written = (|| -> Result<Digest> {
        let mut w = RecordingWriter::create(&tmp, scenario, rb.metadata.clone())?;
        for m in &rb.messages {
            let Some(spec) = specs.iter().find(|c| c.topic == m.topic) else {
                bail!("a message on {:?}, which this recorder does not write", m.topic)
            };
            if spec.schema != m.schema || spec.encoding != m.encoding {
                bail!(
                    "{:?} holds schema {:?}, encoding {:?}; this recorder's channel has {:?}, {:?}",
                    m.topic,
                    m.schema,
                    m.encoding,
                    spec.schema,
                    spec.encoding
                );
            }
            w.write_bytes(spec, u64::from(m.sequence), m.log_time, &m.data)?;
            *per_topic.entry(m.topic.clone()).or_insert(0u64) += 1;
        }
        let digest = w.digest();
        w.finish_as(END_RECOVERED)?;
        Ok(digest)
    })();
    let digest = match written {
        Ok(d) => d,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e.context(format!("recovering {}", input.display())));
        }
    };
    if output.exists() {
        let _ = std::fs::remove_file(&tmp);
        bail!("{} appeared while it was being written: recover overwrites nothing", output.display());
    }
    std::fs::rename(&tmp, output).with_context(|| format!("renaming {} to {}", tmp.display(), output.display()))?;
    Ok(Recovery {
        input: input.display().to_string(),
        output: output.display().to_string(),
        input_verdict: rb.verdict.to_string(),
        input_bytes_read: start,
        input_bytes_lost: end - start,
        messages: digest.messages(),
        messages_per_topic: per_topic,
        last_flight_time_s: rb.messages.iter().map(|m| m.log_time).max().map(|t| flight_ns(t, epoch_ns) as f64 * 1e-9),
        digest: format!("{:016x}", digest.value()),
    })
}
