//! The reader against damaged and edited recordings: single-bit flips, truncations, edits with
//! valid CRCs, files that are not recordings. The recordings are small and written in process
//! with [`RecordingWriter`] (several chunks: the writer is flushed as the recorder flushes it).

use super::*;
use std::cell::RefCell;
use std::io::{Cursor, SeekFrom};
use std::rc::Rc;

/// A `Write + Seek` over a shared buffer: the test keeps the bytes after the writer is gone.
#[derive(Clone, Default)]
struct Shared(Rc<RefCell<Cursor<Vec<u8>>>>);

impl Write for Shared {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Shared {
    fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
        self.0.borrow_mut().seek(p)
    }
}

impl Shared {
    fn bytes(&self) -> Vec<u8> {
        self.0.borrow().get_ref().clone()
    }
}

/// splitmix64: the tests' seeded stream.
fn next(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

const SCENARIO: &str = "name = \"test\"\n[time]\nmax_flight_time_s = 5000.0\n";

fn run_metadata() -> BTreeMap<String, String> {
    BTreeMap::from([
        ("seed".to_owned(), "12".to_owned()),
        ("run".to_owned(), "0".to_owned()),
        ("scenario".to_owned(), "test".to_owned()),
    ])
}

/// Writes a small recording of `frames` frames on `w`, flushed every `flush_every` frames.
fn write_sample<W: Write + Seek>(w: &mut RecordingWriter<W>, frames: u64, flush_every: u64) {
    let mut rng = 12;
    for k in 0..frames {
        let t = k * 20_000_000;
        let mut raw: Vec<u8> = k.to_le_bytes().iter().chain(t.to_le_bytes().iter()).copied().collect();
        raw.extend((0..24).map(|_| (next(&mut rng) % 7) as u8));
        w.write_bytes(&SENSOR_FRAME, k, t, &raw).unwrap();
        w.write_bytes(&ACTUATOR_CMD, k, t, &raw[..20]).unwrap();
        if k % 10 == 0 {
            let up = (next(&mut rng) % 1000) as f64 * 1e-3;
            w.write_json(&NAV_ERROR, k, t, &json!({"t_s": t as f64 * 1e-9, "error": {"pos_m": {"up": up}}})).unwrap();
        }
        if k % 40 == 0 {
            w.write_json(&LOG, k, t, &json!({"level": 2, "message": format!("frame {k}")})).unwrap();
        }
        if (k + 1) % flush_every == 0 {
            w.flush().unwrap();
        }
    }
}

/// A finished recording: its bytes and its writer's digest.
fn sample(frames: u64) -> (Vec<u8>, Digest) {
    let buf = Shared::default();
    let mut w = RecordingWriter::new(buf.clone(), SCENARIO, run_metadata()).unwrap();
    write_sample(&mut w, frames, 60);
    w.write_json(&SUMMARY, frames, frames * 20_000_000, &json!({"end": "frame_limit", "landed": true})).unwrap();
    let digest = w.digest();
    w.finish().unwrap();
    (buf.bytes(), digest)
}

fn standard() -> &'static (Vec<u8>, Digest) {
    static S: std::sync::OnceLock<(Vec<u8>, Digest)> = std::sync::OnceLock::new();
    S.get_or_init(|| sample(300))
}

/// The bytes of the summary section and the footer's fields, from the footer.
fn summary_start(bytes: &[u8]) -> usize {
    let footer = bytes.len() - 8 - 20;
    u64::from_le_bytes(bytes[footer..footer + 8].try_into().unwrap()) as usize
}

#[test]
fn a_finished_recording_is_complete_with_everything_written() {
    let (bytes, digest) = standard();
    let rb = read_verified(bytes);
    assert_eq!(rb.verdict, Verdict::Complete, "{}", rb.verdict);
    assert_eq!(rb.messages.len() as u64, digest.messages());
    assert_eq!(rb.scenario_toml.as_deref(), Some(SCENARIO));
    assert_eq!(rb.metadata, run_metadata());
    assert_eq!(rb.messages.last().unwrap().topic, SUMMARY.topic);
    assert!(rb.messages.iter().all(|m| !m.topic.is_empty()));
    // Several chunks, as the recorder's flushes make them.
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    assert!(summary.chunk_indexes.len() >= 4, "{} chunks", summary.chunk_indexes.len());
    // mcap's own reader agrees on every message.
    let theirs: Vec<_> = mcap::MessageStream::new(bytes).unwrap().map(|m| m.unwrap().data.into_owned()).collect();
    assert_eq!(theirs, rb.messages.iter().map(|m| m.data.clone()).collect::<Vec<_>>());
}

fn flip_is_corrupt(bytes: &[u8], at: usize, bit: u8, failures: &mut Vec<String>) {
    let mut b = bytes.to_vec();
    b[at] ^= 1 << bit;
    let v = read_verified(&b).verdict;
    if !v.is_corrupt() {
        failures.push(format!("bit {bit} of byte {at}: {v}"));
    }
}

/// Every single-bit flip is found: 400 seeded positions over the whole file, every bit of the
/// header and of the footer with the end magic, one seeded bit of every byte of the summary.
#[test]
fn every_single_bit_flip_is_corrupt() {
    let (bytes, _) = standard();
    let len = bytes.len();
    let mut failures = Vec::new();
    let mut rng = 1;
    for _ in 0..400 {
        flip_is_corrupt(bytes, (next(&mut rng) % len as u64) as usize, (next(&mut rng) % 8) as u8, &mut failures);
    }
    let header_end = 8 + 9 + u64::from_le_bytes(bytes[9..17].try_into().unwrap()) as usize;
    for at in (0..header_end).chain(len - 8 - 29..len) {
        for bit in 0..8 {
            flip_is_corrupt(bytes, at, bit, &mut failures);
        }
    }
    let summary = summary_start(bytes);
    assert!(summary > header_end && summary < len - 37);
    for at in summary..len - 37 {
        flip_is_corrupt(bytes, at, (next(&mut rng) % 8) as u8, &mut failures);
    }
    assert!(failures.is_empty(), "{} flips not found: {:#?}", failures.len(), &failures[..failures.len().min(20)]);
}

/// A corrupt verdict names where: a flip inside a chunk is found in that chunk's bytes.
#[test]
fn a_flip_in_a_chunk_is_found_in_that_chunk() {
    let (bytes, _) = standard();
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let ci = &summary.chunk_indexes[1];
    let (start, end) = (ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length);
    let mut b = bytes.clone();
    b[(start + ci.chunk_length / 2) as usize] ^= 0x10;
    match read_verified(&b).verdict {
        Verdict::Corrupt { start: s, end: e, what } => {
            assert!(s >= start && e <= end && s < e, "{s}..{e} outside the chunk {start}..{end}: {what}");
            assert!(what.contains("chunk"), "{what}");
        }
        v => panic!("{v}"),
    }
}

/// The content of a recording, to write again with CRCs valid after an edit.
struct Content {
    meta: BTreeMap<String, String>,
    messages: Vec<Message>,
    digest: Option<BTreeMap<String, String>>,
}

/// Writes `c` with mcap's writer as the recorder does (zstd chunks, summary, CRCs), but with the
/// digest record given, not recomputed.
fn write_raw(c: &Content) -> Vec<u8> {
    let buf = Shared::default();
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .create(buf.clone())
        .unwrap();
    w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: SCENARIO_ATTACHMENT.into(),
        media_type: "application/toml".into(),
        data: std::borrow::Cow::Borrowed(SCENARIO.as_bytes()),
    })
    .unwrap();
    w.write_metadata(&mcap::records::Metadata { name: RUN_METADATA.into(), metadata: c.meta.clone() }).unwrap();
    let mut ids = BTreeMap::new();
    for spec in channels() {
        let schema = if spec.schema.is_empty() {
            0
        } else {
            w.add_schema(spec.schema, "jsonschema", &serde_json::to_vec(&schema_json(spec.schema)).unwrap()).unwrap()
        };
        ids.insert(spec.topic, w.add_channel(schema, spec.topic, spec.encoding, &BTreeMap::new()).unwrap());
    }
    for m in &c.messages {
        let header = mcap::records::MessageHeader {
            channel_id: ids[m.topic.as_str()],
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.log_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    if let Some(d) = &c.digest {
        w.write_metadata(&mcap::records::Metadata { name: DIGEST_METADATA.into(), metadata: d.clone() }).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    buf.bytes()
}

fn content() -> Content {
    let (bytes, digest) = standard();
    let rb = read_verified(bytes);
    Content { meta: rb.metadata, messages: rb.messages, digest: Some(digest.record(END_FINISHED)) }
}

fn edit_json(c: &mut Content, topic: &str, edit: impl Fn(&mut Value)) {
    let m = c.messages.iter_mut().find(|m| m.topic == topic).unwrap();
    let mut v: Value = serde_json::from_slice(&m.data).unwrap();
    edit(&mut v);
    m.data = serde_json::to_vec(&v).unwrap();
}

fn corrupt_with(bytes: &[u8], needle: &str) {
    match read_verified(bytes).verdict {
        Verdict::Corrupt { what, .. } => assert!(what.contains(needle), "{what}"),
        v => panic!("not corrupt: {v}"),
    }
}

/// Written again unchanged, with valid CRCs, the recording is complete: what the edits below
/// change is what makes them corrupt.
#[test]
fn a_faithful_rewrite_is_complete() {
    let v = read_verified(&write_raw(&content())).verdict;
    assert_eq!(v, Verdict::Complete, "{v}");
}

#[test]
fn a_summary_edit_with_valid_crcs_is_corrupt() {
    let mut c = content();
    edit_json(&mut c, SUMMARY.topic, |v| v["landed"] = json!(false));
    corrupt_with(&write_raw(&c), "digest mismatch");
}

#[test]
fn a_metadata_edit_with_valid_crcs_is_corrupt() {
    let mut c = content();
    c.meta.insert("seed".into(), "1".into());
    corrupt_with(&write_raw(&c), "digest mismatch");
}

#[test]
fn a_review_channel_edit_with_valid_crcs_is_corrupt() {
    let mut c = content();
    edit_json(&mut c, NAV_ERROR.topic, |v| v["error"]["pos_m"]["up"] = json!(0.5));
    corrupt_with(&write_raw(&c), "digest mismatch");
}

#[test]
fn a_flipped_digest_is_corrupt() {
    let mut c = content();
    let d = c.digest.as_mut().unwrap();
    let v = u64::from_str_radix(&d["digest"], 16).unwrap() ^ (1 << 17);
    d.insert("digest".into(), format!("{v:016x}"));
    corrupt_with(&write_raw(&c), "digest mismatch");
    let mut c = content();
    let d = c.digest.as_mut().unwrap();
    d.insert("messages".into(), (c.messages.len() + 1).to_string());
    corrupt_with(&write_raw(&c), "digest mismatch");
}

#[test]
fn a_finished_recording_without_its_digest_is_corrupt() {
    let mut c = content();
    c.digest = None;
    corrupt_with(&write_raw(&c), "no lander.digest record");
}

#[test]
fn a_message_removed_or_added_with_valid_crcs_is_corrupt() {
    let mut c = content();
    c.messages.remove(100);
    corrupt_with(&write_raw(&c), "digest mismatch");
    let mut c = content();
    let m = c.messages[5].clone();
    c.messages.insert(6, m);
    corrupt_with(&write_raw(&c), "digest mismatch");
}

/// Messages of every chunk that ends at or before `cut`.
fn messages_before(bytes: &[u8], cut: u64) -> usize {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    summary
        .chunk_indexes
        .iter()
        .filter(|ci| ci.chunk_start_offset + ci.chunk_length <= cut)
        .map(|ci| summary.stream_chunk(bytes, ci).unwrap().count())
        .sum()
}

/// No truncation is complete; an incomplete one yields the messages before the cut, exactly the
/// first ones written, at least every message of every chunk before the cut.
#[test]
fn every_truncation_is_incomplete_or_corrupt_and_keeps_its_messages() {
    let (bytes, _) = standard();
    let all = read_verified(bytes).messages;
    let mut rng = 2;
    let mut cuts: Vec<usize> = (0..300).map(|_| (next(&mut rng) % bytes.len() as u64) as usize).collect();
    cuts.extend([0, 1, 7, 8, 9, 17, bytes.len() - 1, bytes.len() - 8, bytes.len() - 9, bytes.len() - 37]);
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    cuts.extend(summary.chunk_indexes.iter().map(|ci| (ci.chunk_start_offset + ci.chunk_length) as usize));
    let mut incomplete = 0;
    for cut in cuts {
        let rb = read_verified(&bytes[..cut]);
        match &rb.verdict {
            Verdict::Complete => panic!("a file cut at {cut} of {} is complete", bytes.len()),
            Verdict::Corrupt { .. } => assert!(cut < 8, "cut at {cut}: {}", rb.verdict),
            Verdict::Incomplete { start, end, .. } => {
                incomplete += 1;
                assert_eq!(*end, cut as u64);
                assert!(*start <= *end);
                let n = rb.messages.len();
                assert!(n >= messages_before(bytes, cut as u64), "cut at {cut}: {n} messages");
                assert_eq!(&rb.messages[..], &all[..n], "cut at {cut}");
                if cut > 2000 {
                    assert_eq!(rb.scenario_toml.as_deref(), Some(SCENARIO));
                    assert_eq!(rb.metadata, run_metadata());
                }
            }
        }
    }
    assert!(incomplete > 300);
}

/// The data section proven, the summary cut: every message, incomplete.
#[test]
fn a_file_cut_in_its_summary_keeps_every_message() {
    let (bytes, digest) = standard();
    let rb = read_verified(&bytes[..summary_start(bytes) + 20]);
    assert!(matches!(rb.verdict, Verdict::Incomplete { .. }), "{}", rb.verdict);
    assert_eq!(rb.messages.len() as u64, digest.messages());
}

/// A writer dropped before `finish` (its process failed) leaves a file that proves what it
/// holds, but is incomplete.
#[test]
fn a_dropped_writer_leaves_an_incomplete_proven_file() {
    let buf = Shared::default();
    let mut w = RecordingWriter::new(buf.clone(), SCENARIO, run_metadata()).unwrap();
    write_sample(&mut w, 100, 30);
    let digest = w.digest();
    drop(w);
    let rb = read_verified(&buf.bytes());
    match &rb.verdict {
        Verdict::Incomplete { what, .. } => assert!(what.contains("dropped"), "{what}"),
        v => panic!("{v}"),
    }
    assert_eq!(rb.messages.len() as u64, digest.messages());
}

#[test]
fn bytes_after_the_end_magic_are_corrupt() {
    let mut b = standard().0.clone();
    b.push(0);
    corrupt_with(&b, "after end magic");
}

fn corrupt_at_0(bytes: &[u8]) {
    match read_verified(bytes).verdict {
        Verdict::Corrupt { start: 0, what, .. } => assert!(what.contains("not an MCAP file"), "{what}"),
        v => panic!("{v}"),
    }
}

#[test]
fn files_that_are_not_recordings_are_corrupt_at_byte_0() {
    corrupt_at_0(b"");
    corrupt_at_0(b"\x89MC");
    corrupt_at_0(SCENARIO.as_bytes());
    let mut rng = 3;
    let random: Vec<u8> = (0..1 << 20).map(|_| next(&mut rng) as u8).collect();
    corrupt_at_0(&random);
}

/// Magic and one record whose length is 2^64 - 1 (every opcode, and one unknown): corrupt, no
/// panic, no allocation of that size.
#[test]
fn a_record_of_length_2_to_the_64_is_corrupt() {
    for opcode in (0u8..=0x0f).chain([0x80, 0xff]) {
        let mut b = MAGIC_BYTES.to_vec();
        b.push(opcode);
        b.extend(u64::MAX.to_le_bytes());
        b.extend([0; 3]);
        assert_eq!(b.len(), 20);
        let v = read_verified(&b).verdict;
        assert!(v.is_corrupt(), "opcode {opcode:#04x}: {v}");
    }
}

const MAGIC_BYTES: &[u8] = mcap::MAGIC;

/// The first chunk's header, at its offsets in the file.
fn first_chunk(bytes: &[u8]) -> usize {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    summary.chunk_indexes[0].chunk_start_offset as usize
}

/// What mcap's reader would let through unchecked: a chunk without a CRC, one that claims to
/// decompress to more than the limit, one not compressed with zstd.
#[test]
fn chunks_outside_the_recorders_format_are_corrupt() {
    let (bytes, _) = standard();
    let c = first_chunk(bytes);
    let body = c + 9;
    let mut b = bytes.clone();
    b[body + 24..body + 28].copy_from_slice(&[0; 4]);
    corrupt_with(&b, "without a CRC");
    let mut b = bytes.clone();
    b[body + 16..body + 24].copy_from_slice(&(CHUNK_LIMIT as u64 + 1).to_le_bytes());
    corrupt_with(&b, "over the limit");
    let mut b = bytes.clone();
    b[body + 32..body + 36].copy_from_slice(b"lz4\0");
    corrupt_with(&b, "compressed with");
}

#[test]
fn the_digest_covers_every_field_of_a_message() {
    let base = |d: &mut Digest| d.message("/a", "s", "json", 1, 2, b"{}");
    let mut d0 = Digest::default();
    base(&mut d0);
    let variants: [&dyn Fn(&mut Digest); 6] = [
        &|d| d.message("/b", "s", "json", 1, 2, b"{}"),
        &|d| d.message("/a", "t", "json", 1, 2, b"{}"),
        &|d| d.message("/a", "s", "jsom", 1, 2, b"{}"),
        &|d| d.message("/a", "s", "json", 2, 2, b"{}"),
        &|d| d.message("/a", "s", "json", 1, 3, b"{}"),
        &|d| d.message("/a", "s", "json", 1, 2, b"{ }"),
    ];
    for (i, v) in variants.iter().enumerate() {
        let mut d = Digest::default();
        v(&mut d);
        assert_ne!(d.value(), d0.value(), "variant {i}");
    }
    // Field boundaries count: moving a byte from one field to the next changes the digest.
    let mut a = Digest::default();
    a.message("/ab", "", "json", 1, 2, b"");
    let mut b = Digest::default();
    b.message("/a", "b", "json", 1, 2, b"");
    assert_ne!(a.value(), b.value());
}

/// A recorder killed while filling a chunk leaves that chunk's record with mcap's placeholder
/// length (2^64 - 1) as the file's last record: incomplete, read up to the chunk before it,
/// every message of the chunks before kept.
#[test]
fn a_chunk_left_open_by_a_killed_writer_is_incomplete() {
    let (bytes, _) = standard();
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let second = summary.chunk_indexes[1].chunk_start_offset as usize;
    let mut b = bytes[..second].to_vec();
    b.push(mcap::records::op::CHUNK);
    b.extend_from_slice(&u64::MAX.to_le_bytes());
    b.extend_from_slice(&[0x5a; 300]);
    let rb = read_verified(&b);
    match &rb.verdict {
        Verdict::Incomplete { start, end, what } => {
            assert_eq!((*start, *end), (second as u64, b.len() as u64));
            assert!(what.contains("begun and not closed"), "{what}");
        }
        v => panic!("{v}"),
    }
    assert_eq!(rb.messages.len(), messages_before(bytes, second as u64));
    assert_eq!(rb.scenario_toml.as_deref(), Some(SCENARIO));
    // The same placeholder before any header is no recording at all.
    let mut b = MAGIC_BYTES.to_vec();
    b.push(mcap::records::op::CHUNK);
    b.extend_from_slice(&u64::MAX.to_le_bytes());
    b.extend_from_slice(&[0; 3]);
    assert!(!read_verified(&b).complete());
}

/// Every bit of a small recording flipped, one at a time: every one of them is found (corrupt).
/// The recording holds every kind of record the recorder writes (header, scenario attachment, run
/// metadata, schemas, channels, chunks with their message indexes, the digest record, the
/// summary with its indexes and statistics, the footer).
#[test]
fn every_bit_of_a_small_recording_flipped_is_corrupt() {
    let (bytes, _) = sample(20);
    let mut failures = Vec::new();
    for at in 0..bytes.len() {
        for bit in 0..8 {
            flip_is_corrupt(&bytes, at, bit, &mut failures);
        }
    }
    assert!(failures.is_empty(), "{} flips not found: {:#?}", failures.len(), &failures[..failures.len().min(20)]);
    eprintln!("{} bytes, {} flips, all corrupt", bytes.len(), bytes.len() * 8);
}

/// A fresh directory for a test's files.
fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("lander-recover-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every message of a chunked file, read through its summary's chunk indexes (what a seeking
/// reader does), or `None` without a summary.
fn indexed_messages(bytes: &[u8]) -> Option<usize> {
    let summary = mcap::Summary::read(bytes).ok()??;
    Some(summary.chunk_indexes.iter().map(|ci| summary.stream_chunk(bytes, ci).unwrap().count()).sum())
}

/// A recording cut inside a chunk, at a chunk's end and inside its summary (a killed recorder
/// leaves the first two) is rewritten as a file with a summary and a footer that holds exactly the
/// messages the reader proved in the cut file, with the same scenario and run metadata, and whose
/// digest the reader verifies; it reads as incomplete (the run is not all there), saying it was
/// recovered, and recovering it again gives the same messages.
#[test]
fn a_cut_recording_recovers_to_an_indexed_file_with_the_same_messages() {
    let (bytes, _) = standard();
    let dir = scratch("cut");
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let second = &summary.chunk_indexes[1];
    let mid_chunk = (second.chunk_start_offset + second.chunk_length / 2) as usize;
    let chunk_end = (second.chunk_start_offset + second.chunk_length) as usize;
    for (i, cut) in [mid_chunk, chunk_end, summary_start(bytes) + 20].into_iter().enumerate() {
        let input = dir.join(format!("cut-{i}.mcap"));
        let output = dir.join(format!("recovered-{i}.mcap"));
        std::fs::write(&input, &bytes[..cut]).unwrap();
        let before = read_verified(&bytes[..cut]);
        assert!(matches!(before.verdict, Verdict::Incomplete { .. }), "cut at {cut}: {}", before.verdict);
        assert!(indexed_messages(&bytes[..cut]).is_none(), "cut at {cut} still has a summary");
        let r = recover(&input, &output).unwrap();
        let out = std::fs::read(&output).unwrap();
        let after = read_verified(&out);
        match &after.verdict {
            Verdict::Incomplete { what, start, end } => {
                assert!(what.contains("recovered"), "{what}");
                assert_eq!((*start, *end), (out.len() as u64, out.len() as u64));
            }
            v => panic!("cut at {cut}: the recovered file is {v}"),
        }
        assert_eq!(after.messages, before.messages, "cut at {cut}");
        assert_eq!(after.scenario_toml.as_deref(), Some(SCENARIO));
        assert_eq!(after.metadata, run_metadata());
        assert_eq!(r.messages as usize, before.messages.len());
        assert_eq!(r.input_bytes_read + r.input_bytes_lost, cut as u64);
        assert_eq!(indexed_messages(&out), Some(before.messages.len()), "cut at {cut}");
        let again = dir.join(format!("again-{i}.mcap"));
        assert_eq!(recover(&output, &again).unwrap().digest, r.digest);
        assert_eq!(read_verified(&std::fs::read(&again).unwrap()).messages, before.messages);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `recover` writes nothing for a complete file (nothing to recover), a corrupt one (its
/// messages are not proven), a file that is not a recording, and an output that exists (which it
/// leaves as it was).
#[test]
fn recover_refuses_complete_corrupt_and_existing_outputs() {
    let (bytes, _) = standard();
    let dir = scratch("refuse");
    let out = dir.join("out.mcap");
    let mut flipped = bytes.clone();
    let at = first_chunk(bytes) + 200;
    flipped[at] ^= 0x10;
    let cut = {
        let summary = mcap::Summary::read(bytes).unwrap().unwrap();
        let ci = &summary.chunk_indexes[1];
        bytes[..(ci.chunk_start_offset + ci.chunk_length) as usize].to_vec()
    };
    for (name, data, expect) in [
        ("complete", bytes.clone(), "nothing to recover"),
        ("flipped", flipped, "not recovered"),
        ("not-a-recording", b"name = \"baseline\"\n".to_vec(), "not recovered"),
    ] {
        let input = dir.join(format!("{name}.mcap"));
        std::fs::write(&input, &data).unwrap();
        let e = format!("{:#}", recover(&input, &out).unwrap_err());
        assert!(e.contains(expect), "{name}: {e}");
        assert!(!out.exists(), "{name}: an output was written");
    }
    let input = dir.join("cut.mcap");
    std::fs::write(&input, &cut).unwrap();
    std::fs::write(&out, b"keep").unwrap();
    let e = format!("{:#}", recover(&input, &out).unwrap_err());
    assert!(e.contains("overwrites nothing"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), b"keep");
    let e = format!("{:#}", recover(&input, &input).unwrap_err());
    assert!(e.contains("overwrites nothing"), "{e}");
    assert_eq!(std::fs::read(&input).unwrap(), cut);
    let leftovers: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 5, "{leftovers:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}
