//! The reader that proves a recording before `lander replay` or `lander report` uses it.
//!
//! One linear pass of mcap's sans-io [`LinearReader`] over the file's bytes, fed by this module
//! exactly as much as the reader asks for, never past the end of the file: every chunk's CRC is
//! checked before any of its messages is handed out, then the data-section CRC, then the
//! summary-section CRC; the footer and the end magic must be there and nothing after them. Around
//! it, checks of what mcap's reader leaves to its caller: every record's layout (each length
//! field inside its record, before mcap parses it), the order of the sections, every chunk
//! zstd-compressed with a CRC and within the limits below, channels and schemas defined once,
//! the statistics and chunk indexes of the summary against what was read, and the recording's
//! [`Digest`] recomputed over the scenario, the run metadata and every message.
//!
//! The verdict ([`Verdict`]) is one of three. *Complete*: everything above holds. *Incomplete*:
//! the file ends without its footer (a recorder that died): every record up to the last complete
//! one is read, proven as far as its own CRC goes (a chunk is kept only if its CRC matched) and
//! kept. *Corrupt*: anything else, with the byte range where the damage was found. A file that
//! ends with the end magic claims to be finished; if its read then runs out of bytes it does not
//! prove itself, and it is corrupt, not incomplete.
//!
//! Bounded on any input: no read or allocation is sized by a length field before that field is
//! checked. The reader is given at most the file (it asks for more only to learn that the file has
//! ended); its record length limit is the larger of the file's size and [`CHUNK_LIMIT`], so no
//! record outside a chunk, no compressed and no uncompressed chunk can make it buffer more;
//! every chunk's header is checked against the same limit before the reader reaches it; each
//! length field inside a record is checked to fit in that record before mcap's parser (which
//! reserves what a string's length field says) sees it; and the chunks may together decompress to
//! at most [`MAX_EXPANSION`] times the file's size (plus one chunk), which bounds the messages
//! kept. zstd refuses by itself a frame whose window exceeds its default limit (2^27 bytes).

use super::{
    DIGEST_METADATA, Digest, END_DROPPED, END_FINISHED, END_RECOVERED, Message, RUN_METADATA, SCENARIO_ATTACHMENT,
};
use mcap::records::{Record, op};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The largest chunk (uncompressed or compressed) and the largest record outside a chunk a
/// recording may hold when the file is smaller than this (the reader's record length limit is the
/// larger of the file's size and this). The recorder's writer closes a chunk before a message once
/// the chunk holds more than 1 MiB, so a chunk is at most 1 MiB plus one message (and the schema
/// and channel records it repeats). The largest message is a 3D scene, bounded whatever the
/// flight's length (its overview has at most `recorder::SCENE_OVERVIEW_POINTS` points a line and
/// its segment 10 s of track): 23 kB for seed 1. 16 MiB leaves room for recordings of other
/// writers' larger chunks (the recorder's own before the scene was sent incrementally held the
/// whole track in every scene: 575 kB for seed 1's 3966 s).
pub const CHUNK_LIMIT: usize = 16 << 20;

/// The chunks of a recording may together decompress to at most this many times the file's size
/// (plus one [`CHUNK_LIMIT`]). The recorder's zstd chunks expand 3.7 times on the whole (seed 1;
/// its most compressible chunk 4.5 times): the bound is about eight times that, and it keeps a
/// small file from claiming gigabytes of messages (zstd can expand zeros thousands of times).
pub const MAX_EXPANSION: u64 = 32;

/// The start and end magic of an MCAP file.
const MAGIC: &[u8] = mcap::MAGIC;
/// Opcode and length in front of every record.
const RECORD_PREFIX: u64 = 9;
/// The fixed part of a chunk record's header: start and end time, uncompressed size, CRC, the
/// compression string's length, and (after the string) the compressed size.
const CHUNK_HEADER_FIXED: u64 = 8 + 8 + 8 + 4 + 4 + 8;

/// What a read found the file to be.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Verdict {
    /// Every check holds: the file proves itself.
    Complete,
    /// The file ends without its footer (a recorder that died), or its writer was dropped
    /// before the end of the run: read and kept up to the last complete record. `start..end`
    /// holds the bytes after that record.
    Incomplete {
        /// First byte not read as a complete record.
        start: u64,
        /// End of the file.
        end: u64,
        /// Why the read stopped.
        what: String,
    },
    /// The file does not prove itself: the damage was found in bytes `start..end`.
    Corrupt {
        /// First byte of the damaged range (the end of the last good record).
        start: u64,
        /// End of the damaged range (where the failure was found).
        end: u64,
        /// What failed.
        what: String,
    },
}

impl Verdict {
    /// Whether the file is complete and valid.
    pub fn is_complete(&self) -> bool {
        matches!(self, Verdict::Complete)
    }

    /// Whether the file is corrupt.
    pub fn is_corrupt(&self) -> bool {
        matches!(self, Verdict::Corrupt { .. })
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Verdict::Complete => write!(f, "complete and valid"),
            Verdict::Incomplete { start, end, what } => {
                write!(f, "incomplete, read up to byte {start} of {end}: {what}")
            }
            Verdict::Corrupt { start, end, what } if start == end => write!(f, "corrupt at byte {start}: {what}"),
            Verdict::Corrupt { start, end, what } => write!(f, "corrupt in bytes {start}..{end}: {what}"),
        }
    }
}

/// What a read found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadBack {
    /// The messages, in file order: for an incomplete file up to its last complete chunk; for a
    /// corrupt one up to the damage (not to be used).
    pub messages: Vec<Message>,
    /// The scenario attachment, if found.
    pub scenario_toml: Option<String>,
    /// The run metadata, if found.
    pub metadata: BTreeMap<String, String>,
    /// The verdict.
    pub verdict: Verdict,
}

impl ReadBack {
    /// Whether the file is complete and valid.
    pub fn complete(&self) -> bool {
        self.verdict.is_complete()
    }
}

/// A failure found at a place in the file.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Damage {
    start: u64,
    end: u64,
    what: String,
}

/// One top-level record: where it is, and its opcode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Frame {
    start: u64,
    end: u64,
    opcode: u8,
}

/// The top-level records, walked by their opcode and length alone (the framing mcap's reader
/// follows), with the chunk headers checked; stops at the footer, at the first record that does
/// not fit in the file (a truncation: the reader will run out of bytes there), or at the first
/// record that cannot be (`damage`, where the reader is then stopped).
#[derive(Debug, Default)]
struct Framing {
    frames: Vec<Frame>,
    damage: Option<Damage>,
    /// Start of a chunk the writer had begun and not closed: mcap's writer puts the chunk
    /// record's opcode and the placeholder length 2^64 - 1 in front of a chunk it is filling and
    /// writes the real length when it closes it, so a recorder killed meanwhile leaves this as
    /// its last record. The file ends there as it would after a truncation.
    unfinished: Option<u64>,
}

/// The record length mcap's writer puts in front of a chunk it has not closed yet.
const UNFINISHED_CHUNK_LEN: u64 = u64::MAX;

fn u32_at(b: &[u8], at: u64) -> Option<u32> {
    let at = usize::try_from(at).ok()?;
    Some(u32::from_le_bytes(b.get(at..at.checked_add(4)?)?.try_into().ok()?))
}

fn u64_at(b: &[u8], at: u64) -> Option<u64> {
    let at = usize::try_from(at).ok()?;
    Some(u64::from_le_bytes(b.get(at..at.checked_add(8)?)?.try_into().ok()?))
}

fn frame_of(bytes: &[u8], limit: u64) -> Framing {
    let len = bytes.len() as u64;
    let mut out = Framing::default();
    let budget = MAX_EXPANSION.saturating_mul(len).saturating_add(CHUNK_LIMIT as u64);
    let mut uncompressed_total = 0u64;
    let mut at = MAGIC.len() as u64;
    while let (Some(&opcode), Some(body_len)) = (bytes.get(at as usize), u64_at(bytes, at + 1)) {
        let body = at + RECORD_PREFIX;
        let end = body.saturating_add(body_len);
        let fail = |what: String| Damage { start: at, end: end.min(len), what };
        let after_header = out.frames.first().is_some_and(|f| f.opcode == op::HEADER);
        if opcode == op::CHUNK && body_len == UNFINISHED_CHUNK_LEN && after_header {
            out.unfinished = Some(at);
            break;
        }
        // A chunk is its header (zstd named) and at most `limit` compressed bytes.
        let record_limit = if opcode == op::CHUNK { limit + CHUNK_HEADER_FIXED + 4 } else { limit };
        if body_len > record_limit {
            out.damage = Some(fail(format!(
                "a {} record of {body_len} bytes over the limit of {record_limit}",
                opcode_name(opcode)
            )));
            break;
        }
        if opcode == op::CHUNK {
            let (Some(size), Some(crc), Some(name_len)) =
                (u64_at(bytes, body + 16), u32_at(bytes, body + 24), u32_at(bytes, body + 28))
            else {
                break;
            };
            let header_len = CHUNK_HEADER_FIXED + u64::from(name_len);
            if header_len > body_len {
                out.damage = Some(fail(format!("a chunk header of {header_len} bytes in a record of {body_len}")));
                break;
            }
            let name_at = (body + 32) as usize;
            let (Some(name), Some(compressed)) =
                (bytes.get(name_at..name_at + name_len as usize), u64_at(bytes, body + 32 + u64::from(name_len)))
            else {
                break;
            };
            uncompressed_total = uncompressed_total.saturating_add(size);
            let problem = if name != b"zstd" {
                Some(format!("a chunk compressed with {:?} (the recorder writes zstd)", String::from_utf8_lossy(name)))
            } else if crc == 0 && size > 0 {
                Some("a chunk without a CRC".to_owned())
            } else if size > limit || compressed > limit {
                Some(format!("a chunk of {size} bytes ({compressed} compressed) over the limit of {limit}"))
            } else if compressed != body_len - header_len {
                Some(format!(
                    "a chunk whose {compressed} compressed bytes do not fill its record ({} bytes after its header)",
                    body_len - header_len
                ))
            } else if uncompressed_total > budget {
                Some(format!(
                    "chunks that decompress to more than {MAX_EXPANSION} times the file's size ({uncompressed_total} bytes)"
                ))
            } else {
                None
            };
            if let Some(what) = problem {
                out.damage = Some(fail(what));
                break;
            }
        }
        if end > len {
            break;
        }
        out.frames.push(Frame { start: at, end, opcode });
        if opcode == op::FOOTER {
            break;
        }
        at = end;
    }
    out
}

/// The layout of a record, field by field: enough to check every length field against the
/// record before mcap's parser trusts it.
#[derive(Clone, Copy, Debug)]
enum Field {
    /// A fixed number of bytes.
    Fixed(u64),
    /// A u32 length and that many bytes (a string, or a schema's data).
    Bytes32,
    /// A u64 length and that many bytes (an attachment's data).
    Bytes64,
    /// A u32 byte length and string-to-string pairs filling it.
    StrMap,
    /// A u32 byte length and entries of this size filling it.
    Array(u64),
    /// The rest of the record (a message's payload).
    Rest,
}

fn layout(opcode: u8) -> Option<&'static [Field]> {
    use Field::*;
    Some(match opcode {
        op::HEADER => &[Bytes32, Bytes32],
        op::FOOTER => &[Fixed(20)],
        op::SCHEMA => &[Fixed(2), Bytes32, Bytes32, Bytes32],
        op::CHANNEL => &[Fixed(4), Bytes32, Bytes32, StrMap],
        op::MESSAGE => &[Fixed(22), Rest],
        op::MESSAGE_INDEX => &[Fixed(2), Array(16)],
        op::CHUNK_INDEX => &[Fixed(32), Array(10), Fixed(8), Bytes32, Fixed(16)],
        op::ATTACHMENT => &[Fixed(16), Bytes32, Bytes32, Bytes64, Fixed(4)],
        op::ATTACHMENT_INDEX => &[Fixed(40), Bytes32, Bytes32],
        op::STATISTICS => &[Fixed(42), Array(10)],
        op::METADATA => &[Bytes32, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Bytes32],
        op::SUMMARY_OFFSET => &[Fixed(17)],
        op::DATA_END => &[Fixed(4)],
        _ => return None,
    })
}

fn opcode_name(opcode: u8) -> String {
    match opcode {
        op::HEADER => "header".into(),
        op::FOOTER => "footer".into(),
        op::SCHEMA => "schema".into(),
        op::CHANNEL => "channel".into(),
        op::MESSAGE => "message".into(),
        op::CHUNK => "chunk".into(),
        op::MESSAGE_INDEX => "message index".into(),
        op::CHUNK_INDEX => "chunk index".into(),
        op::ATTACHMENT => "attachment".into(),
        op::ATTACHMENT_INDEX => "attachment index".into(),
        op::STATISTICS => "statistics".into(),
        op::METADATA => "metadata".into(),
        op::METADATA_INDEX => "metadata index".into(),
        op::SUMMARY_OFFSET => "summary offset".into(),
        op::DATA_END => "data end".into(),
        other => format!("opcode {other:#04x}"),
    }
}

/// Checks that `body` is exactly the fields of `opcode`, each length inside the record.
fn check_layout(opcode: u8, body: &[u8]) -> Result<(), String> {
    let Some(fields) = layout(opcode) else { return Err(format!("a record of unknown {}", opcode_name(opcode))) };
    let len = body.len() as u64;
    let bad = |what: &str| Err(format!("a malformed {} record: {what}", opcode_name(opcode)));
    let mut at = 0u64;
    let take = |n: u64, at: &mut u64| -> bool {
        match at.checked_add(n) {
            Some(e) if e <= len => {
                *at = e;
                true
            }
            _ => false,
        }
    };
    for f in fields {
        let ok = match *f {
            Field::Fixed(n) => take(n, &mut at),
            Field::Bytes32 => u32_at(body, at).is_some_and(|n| take(4, &mut at) && take(u64::from(n), &mut at)),
            Field::Bytes64 => u64_at(body, at).is_some_and(|n| take(8, &mut at) && take(n, &mut at)),
            Field::Array(size) => u32_at(body, at)
                .is_some_and(|n| u64::from(n).is_multiple_of(size) && take(4, &mut at) && take(u64::from(n), &mut at)),
            Field::StrMap => match u32_at(body, at) {
                Some(n) if take(4, &mut at) => {
                    let map_end = at.saturating_add(u64::from(n));
                    let mut ok = map_end <= len;
                    while ok && at < map_end {
                        for _ in 0..2 {
                            ok =
                                ok && u32_at(body, at).is_some_and(|s| take(4, &mut at) && take(u64::from(s), &mut at));
                        }
                    }
                    ok && at == map_end
                }
                _ => false,
            },
            Field::Rest => {
                at = len;
                true
            }
        };
        if !ok {
            return bad("a length field runs past the end of the record");
        }
    }
    if at != len {
        return bad(&format!("{} bytes after its last field", len - at));
    }
    Ok(())
}

/// Where in the file the reader is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Section {
    /// Before the header.
    Start,
    /// The data section: the header read, the data end not yet.
    Data,
    /// After the data end record.
    Summary,
    /// After the footer.
    End,
}

/// Whether a record of `opcode` may stand in `section`.
fn allowed_in(section: Section, opcode: u8) -> bool {
    match section {
        Section::Start => opcode == op::HEADER,
        Section::Data => matches!(
            opcode,
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::MESSAGE_INDEX | op::ATTACHMENT | op::METADATA | op::DATA_END
        ),
        Section::Summary => matches!(
            opcode,
            op::SCHEMA
                | op::CHANNEL
                | op::CHUNK_INDEX
                | op::ATTACHMENT_INDEX
                | op::METADATA_INDEX
                | op::STATISTICS
                | op::SUMMARY_OFFSET
                | op::FOOTER
        ),
        Section::End => false,
    }
}

/// What one read keeps as it goes.
struct Reading<'a> {
    bytes: &'a [u8],
    framing: Framing,
    out: ReadBack,
    section: Section,
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    counts: BTreeMap<u16, u64>,
    attachments: u32,
    metadata_records: u32,
    digest: Digest,
    /// The digest record, once read: how its writer ended.
    digest_end: Option<String>,
    data_end_at: u64,
    first_summary_offset: Option<u64>,
    chunk_indexes: u64,
}

/// Reads `bytes` as a recording and proves it; every input gets a verdict, nothing panics.
pub fn read_verified(bytes: &[u8]) -> ReadBack {
    let len = bytes.len() as u64;
    let out =
        ReadBack { messages: Vec::new(), scenario_toml: None, metadata: BTreeMap::new(), verdict: Verdict::Complete };
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        let what = "not an MCAP file (it does not start with the MCAP magic)".to_owned();
        return ReadBack { verdict: Verdict::Corrupt { start: 0, end: len.min(MAGIC.len() as u64), what }, ..out };
    }
    let limit = bytes.len().max(CHUNK_LIMIT);
    let mut r = Reading {
        bytes,
        framing: frame_of(bytes, limit as u64),
        out,
        section: Section::Start,
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        counts: BTreeMap::new(),
        attachments: 0,
        metadata_records: 0,
        digest: Digest::default(),
        digest_end: None,
        data_end_at: 0,
        first_summary_offset: None,
        chunk_indexes: 0,
    };
    r.out.verdict = r.run(limit);
    r.out
}

impl Reading<'_> {
    fn run(&mut self, limit: usize) -> Verdict {
        let len = self.bytes.len() as u64;
        let options = LinearReaderOptions::default()
            .with_check_finishes_after_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(limit);
        let mut reader = LinearReader::new_with_options(options);
        // The reader is stopped where the framing found a record that cannot be.
        let stop = self.framing.damage.as_ref().map_or(self.framing.unfinished.unwrap_or(len), |d| d.start);
        // The file claims to be finished: it ends with the end magic, after the start magic.
        let claims_end = len > MAGIC.len() as u64 && self.bytes.ends_with(MAGIC);
        // `fed`: bytes given to the reader; `good`: `fed` when it last handed out a good record.
        // The magic is checked already.
        let (mut fed, mut good) = (0u64, MAGIC.len() as u64);
        let failure = loop {
            let Some(event) = reader.next_event() else { break None };
            match event {
                Ok(LinearReadEvent::ReadRequest(0)) => {
                    break Some(self.damage(good, fed, "the MCAP reader asked for no bytes (stalled)".into()));
                }
                Ok(LinearReadEvent::ReadRequest(n)) => {
                    let take = (n as u64).min(stop - fed) as usize;
                    if take == 0 {
                        if let Some(d) = self.framing.damage.take() {
                            break Some(d);
                        }
                        reader.notify_read(0);
                        continue;
                    }
                    let from = fed as usize;
                    reader.insert(take)[..take].copy_from_slice(&self.bytes[from..from + take]);
                    reader.notify_read(take);
                    fed += take as u64;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    if let Err(what) = self.record(opcode, data, good, fed) {
                        break Some(self.damage(good, fed, what));
                    }
                    good = fed;
                }
                Err(mcap::McapError::UnexpectedEof) if !claims_end => {
                    let inside = match self.framing.unfinished {
                        Some(at) if at == good => "a chunk the recorder had begun and not closed".to_owned(),
                        _ => self.record_at(good),
                    };
                    return Verdict::Incomplete {
                        start: good,
                        end: len,
                        what: format!(
                            "the file ends inside {inside} without a footer (the recorder did not finish it)"
                        ),
                    };
                }
                Err(mcap::McapError::UnexpectedEof) => {
                    let what = "the file ends with the end magic, but its records run past the end of the file \
                        instead of reaching a footer there"
                        .to_owned();
                    break Some(self.damage(good, len, what));
                }
                // A section CRC covers its whole section: that is where the damage is.
                Err(e @ mcap::McapError::BadDataCrc { .. }) => {
                    let what = format!("{e}: a byte of the data section differs from what was written");
                    break Some(Damage { start: 0, end: fed, what });
                }
                Err(e @ mcap::McapError::BadSummaryCrc { .. }) => {
                    let what =
                        format!("{e}: a byte of the summary section or the footer differs from what was written");
                    break Some(Damage { start: self.data_end_at, end: fed, what });
                }
                Err(e) => break Some(self.damage(good, fed, e.to_string())),
            }
        };
        if let Some(Damage { start, end, what }) = failure {
            return Verdict::Corrupt { start, end, what };
        }
        self.ending(len)
    }

    /// The verdict on a read that ran to its end without a failure: complete only if it reached
    /// the footer after a finished digest record.
    fn ending(&self, len: u64) -> Verdict {
        let missing = match (self.section, self.digest_end.as_deref()) {
            (Section::End, Some(END_FINISHED)) => None,
            (Section::End, Some(END_DROPPED)) => {
                return Verdict::Incomplete {
                    start: len,
                    end: len,
                    what: "the recorder's writer was dropped before the end of the run (its process failed); \
                        the recording is proven up to there"
                        .into(),
                };
            }
            (Section::End, Some(END_RECOVERED)) => {
                return Verdict::Incomplete {
                    start: len,
                    end: len,
                    what: "recovered by `lander recover` from a recording whose writer died: a complete, indexed \
                        file that holds the run up to the last record the writer completed"
                        .into(),
                };
            }
            (Section::End, Some(other)) => Some(format!("a {DIGEST_METADATA} record with end {other:?}")),
            (Section::End, None) => Some(format!(
                "no {DIGEST_METADATA} record: a finished recording closes its data with the digest of its \
                 scenario, run metadata and messages"
            )),
            _ => Some("the read ended before the footer".to_owned()),
        };
        match missing {
            None => Verdict::Complete,
            Some(what) => {
                let start = self.data_end_at.saturating_sub(13);
                Verdict::Corrupt { start, end: self.data_end_at, what }
            }
        }
    }

    /// The top-level record that holds byte `at`, described.
    fn record_at(&self, at: u64) -> String {
        let frames = &self.framing.frames;
        let i = frames.partition_point(|f| f.start <= at);
        match i.checked_sub(1).map(|i| frames[i]) {
            Some(f) if at < f.end => format!("the {} record at bytes {}..{}", opcode_name(f.opcode), f.start, f.end),
            _ => format!("the record at byte {at}"),
        }
    }

    /// A failure found with the bytes `good..fed` fed since the last good record; inside a chunk
    /// (nothing fed since), the chunk.
    fn damage(&self, good: u64, fed: u64, what: String) -> Damage {
        let (start, end) = if fed > good {
            (good, fed)
        } else {
            let at = fed.saturating_sub(1);
            let frames = &self.framing.frames;
            let i = frames.partition_point(|f| f.start <= at);
            match i.checked_sub(1).map(|i| frames[i]) {
                Some(f) if at < f.end => (f.start, f.end),
                _ => (good, fed),
            }
        };
        let place = self.record_at(start.max(end.saturating_sub(1)));
        Damage { start, end, what: format!("{what} (in {place})") }
    }

    /// One record handed out by the reader: checked, parsed, kept. `good..fed`: the bytes fed
    /// since the last record (a top-level record exactly).
    fn record(&mut self, opcode: u8, data: &[u8], good: u64, fed: u64) -> Result<(), String> {
        check_layout(opcode, data)?;
        let rec =
            mcap::parse_record(opcode, data).map_err(|e| format!("a malformed {} record: {e}", opcode_name(opcode)))?;
        let allowed = allowed_in(self.section, opcode);
        if !allowed {
            return Err(format!("a {} record where it cannot be ({:?} section)", opcode_name(opcode), self.section));
        }
        let after_digest = self.digest_end.is_some();
        match rec {
            Record::Header(_) => self.section = Section::Data,
            Record::Schema { header, data } => {
                if header.id == 0 {
                    return Err("a schema with id 0".into());
                }
                let s = (header.name, header.encoding, data.into_owned());
                if self.schemas.get(&header.id).is_some_and(|old| *old != s) {
                    return Err(format!("schema {} defined twice, differently", header.id));
                }
                self.schemas.insert(header.id, s);
            }
            Record::Channel(c) => {
                if c.schema_id != 0 && !self.schemas.contains_key(&c.schema_id) {
                    return Err(format!("channel {} ({}) on the unknown schema {}", c.id, c.topic, c.schema_id));
                }
                if self.channels.get(&c.id).is_some_and(|old| *old != c) {
                    return Err(format!("channel {} defined twice, differently", c.id));
                }
                self.channels.insert(c.id, c);
            }
            Record::Message { header, data } => self.message(&header, &data, after_digest)?,
            Record::Attachment { header, data, .. } => self.attachment(&header.name, &data, after_digest)?,
            Record::Metadata(m) => self.metadata(m, after_digest)?,
            Record::DataEnd(d) => {
                if d.data_section_crc == 0 {
                    return Err("a data end record without a data-section CRC".into());
                }
                self.section = Section::Summary;
                self.data_end_at = fed;
            }
            Record::ChunkIndex(ci) => self.check_chunk_index(&ci)?,
            Record::Statistics(s) => self.check_statistics(&s)?,
            Record::SummaryOffset(_) => {
                self.first_summary_offset.get_or_insert(good);
            }
            Record::Footer(f) => self.check_footer(&f, good)?,
            Record::MessageIndex(_) | Record::AttachmentIndex(_) | Record::MetadataIndex(_) => {}
            Record::Chunk { .. } | Record::Unknown { .. } => {
                return Err(format!("an unexpected {} record", opcode_name(opcode)));
            }
        }
        Ok(())
    }

    /// A message: on a known channel, before the digest record; digested and kept.
    fn message(
        &mut self,
        header: &mcap::records::MessageHeader,
        data: &[u8],
        after_digest: bool,
    ) -> Result<(), String> {
        if after_digest {
            return Err(format!("a message after the {DIGEST_METADATA} record"));
        }
        let Some(c) = self.channels.get(&header.channel_id) else {
            return Err(format!("a message on the unknown channel {}", header.channel_id));
        };
        let schema = self.schemas.get(&c.schema_id).map_or("", |s| s.0.as_str());
        self.digest.message(&c.topic, schema, &c.message_encoding, header.sequence, header.log_time, data);
        *self.counts.entry(header.channel_id).or_insert(0) += 1;
        self.out.messages.push(Message {
            topic: c.topic.clone(),
            schema: schema.to_owned(),
            encoding: c.message_encoding.clone(),
            sequence: header.sequence,
            log_time: header.log_time,
            data: data.to_vec(),
        });
        Ok(())
    }

    /// The scenario attachment: the only one, before the run metadata; digested and kept.
    fn attachment(&mut self, name: &str, data: &[u8], after_digest: bool) -> Result<(), String> {
        self.attachments += 1;
        if name != SCENARIO_ATTACHMENT {
            return Err(format!("an attachment {:?} (the recorder writes only {SCENARIO_ATTACHMENT})", name));
        }
        if self.out.scenario_toml.is_some() || after_digest || !self.out.metadata.is_empty() {
            return Err(format!("a second or misplaced {SCENARIO_ATTACHMENT} attachment"));
        }
        self.digest.scenario(data);
        let text = String::from_utf8(data.to_vec())
            .map_err(|_| format!("a {SCENARIO_ATTACHMENT} attachment that is not UTF-8"))?;
        self.out.scenario_toml = Some(text);
        Ok(())
    }

    /// The run metadata (once, before any message) or the digest record (checked).
    fn metadata(&mut self, m: mcap::records::Metadata, after_digest: bool) -> Result<(), String> {
        self.metadata_records += 1;
        if after_digest {
            return Err(format!("a metadata record after the {DIGEST_METADATA} record"));
        }
        if m.name == RUN_METADATA {
            if !self.out.metadata.is_empty() || self.digest.messages() > 0 {
                return Err(format!("a second or misplaced {RUN_METADATA} record"));
            }
            self.digest.metadata(&m.metadata);
            self.out.metadata = m.metadata;
        } else if m.name == DIGEST_METADATA {
            self.check_digest(&m.metadata)?;
        } else {
            return Err(format!(
                "a metadata record {:?} (the recorder writes {RUN_METADATA} and {DIGEST_METADATA})",
                m.name
            ));
        }
        Ok(())
    }

    /// A chunk index points at a chunk the framing found, of its length.
    fn check_chunk_index(&mut self, ci: &mcap::records::ChunkIndex) -> Result<(), String> {
        self.chunk_indexes += 1;
        let frames = &self.framing.frames;
        let at = frames.partition_point(|f| f.start < ci.chunk_start_offset);
        let points_at_chunk = frames.get(at).is_some_and(|f| {
            f.opcode == op::CHUNK && f.start == ci.chunk_start_offset && f.end - f.start == ci.chunk_length
        });
        if !points_at_chunk {
            return Err(format!(
                "a chunk index pointing at bytes {}..+{}, where there is no chunk",
                ci.chunk_start_offset, ci.chunk_length
            ));
        }
        Ok(())
    }

    /// The footer: its CRC present, its offsets where the summary is, one index per chunk.
    fn check_footer(&mut self, f: &mcap::records::Footer, good: u64) -> Result<(), String> {
        if f.summary_crc == 0 {
            return Err("a footer without a summary-section CRC".into());
        }
        let summary_start = if self.data_end_at < good { self.data_end_at } else { 0 };
        if f.summary_start != summary_start || f.summary_offset_start != self.first_summary_offset.unwrap_or(0) {
            return Err(format!(
                "a footer whose summary starts at byte {} and its offsets at {} (they are at {} and {})",
                f.summary_start,
                f.summary_offset_start,
                summary_start,
                self.first_summary_offset.unwrap_or(0)
            ));
        }
        let chunks = self.chunks();
        if self.chunk_indexes != chunks {
            return Err(format!("{} chunk indexes for {chunks} chunks", self.chunk_indexes));
        }
        self.section = Section::End;
        Ok(())
    }

    fn chunks(&self) -> u64 {
        self.framing.frames.iter().filter(|f| f.opcode == op::CHUNK).count() as u64
    }

    fn check_digest(&mut self, m: &BTreeMap<String, String>) -> Result<(), String> {
        let recorded = m.get("digest").and_then(|d| u64::from_str_radix(d, 16).ok());
        let count = m.get("messages").and_then(|n| n.parse::<u64>().ok());
        let (Some(recorded), Some(count), Some(end)) = (recorded, count, m.get("end")) else {
            return Err(format!("a {DIGEST_METADATA} record without a digest, a message count or an end"));
        };
        if recorded != self.digest.value() || count != self.digest.messages() {
            return Err(format!(
                "digest mismatch: the {DIGEST_METADATA} record says {recorded:016x} over {count} messages, the \
                 scenario, run metadata and messages read give {:016x} over {}: the recording was changed after it \
                 was written",
                self.digest.value(),
                self.digest.messages()
            ));
        }
        self.digest_end = Some(end.clone());
        Ok(())
    }

    fn check_statistics(&self, s: &mcap::records::Statistics) -> Result<(), String> {
        let messages = self.out.messages.len() as u64;
        let chunks = self.chunks();
        let fine = s.message_count == messages
            && s.channel_message_counts == self.counts
            && u64::from(s.chunk_count) == chunks
            && s.attachment_count == self.attachments
            && s.metadata_count == self.metadata_records;
        if fine {
            Ok(())
        } else {
            Err(format!(
                "statistics that disagree with the data: {} messages, {} chunks, {} attachments, {} metadata records \
                 (read: {messages}, {chunks}, {}, {}) or other per-channel counts",
                s.message_count,
                s.chunk_count,
                s.attachment_count,
                s.metadata_count,
                self.attachments,
                self.metadata_records
            ))
        }
    }
}
