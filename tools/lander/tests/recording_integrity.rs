//! Recordings under attack: a seeded mutator over a small recording (bit flips, byte overwrites
//! with 0x00 and 0xFF, random length fields, truncations, duplicated and deleted ranges), every
//! mutant read inside `catch_unwind` with the largest allocation it asks for measured; and the
//! exit status of `lander report` and `lander replay` on a complete, an incomplete and a corrupt
//! recording, and on files that are not recordings.
#![allow(unsafe_code)]

use serde_json::{Value, json};
use sil::recording::{self as rec, CHUNK_LIMIT, RecordingWriter, Verdict, read_verified};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::rc::Rc;
use std::sync::OnceLock;

/// Counts, on the measuring thread only, the largest single allocation asked for and the peak of
/// the bytes held.
struct Measuring;

thread_local! {
    static ON: Cell<bool> = const { Cell::new(false) };
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static HELD: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

fn note(size: usize, grow: isize) {
    // `try_with`: the thread-locals may be gone while a thread shuts down.
    let _ = ON.try_with(|on| {
        if on.get() {
            let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
            let _ = HELD.try_with(|h| {
                h.set(h.get() + grow);
                let _ = PEAK.try_with(|p| p.set(p.get().max(h.get())));
            });
        }
    });
}

// SAFETY: forwards to the system allocator; the counters are const-initialized thread-locals,
// which do not allocate.
unsafe impl GlobalAlloc for Measuring {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size(), layout.size() as isize);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(0, -(layout.size() as isize));
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size(), layout.size() as isize);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size, new_size as isize - layout.size() as isize);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Measuring = Measuring;

/// Reads `bytes` with the allocations measured: the verdict (None: it panicked), the largest
/// single allocation and the peak of the bytes held during the read.
fn measured_read(bytes: &[u8]) -> (Option<Verdict>, usize, isize) {
    LARGEST.with(|l| l.set(0));
    HELD.with(|h| h.set(0));
    PEAK.with(|p| p.set(0));
    ON.with(|on| on.set(true));
    let verdict = std::panic::catch_unwind(|| read_verified(bytes).verdict).ok();
    ON.with(|on| on.set(false));
    (verdict, LARGEST.with(Cell::get), PEAK.with(Cell::get))
}

/// splitmix64: the seeded stream.
fn next(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn below(state: &mut u64, n: usize) -> usize {
    (next(state) % n.max(1) as u64) as usize
}

/// A `Write + Seek` over a shared buffer.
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

/// A small finished recording written in process, several chunks (flushed every 50 frames as
/// the recorder flushes every 250 ms), with every kind of record the recorder writes.
fn sample() -> Vec<u8> {
    let buf = Shared::default();
    let meta = BTreeMap::from([("seed".to_owned(), "12".to_owned()), ("run".to_owned(), "0".to_owned())]);
    let mut w = RecordingWriter::new(buf.clone(), "name = \"mutants\"\n", meta).unwrap();
    let mut rng = 5;
    for k in 0..200u64 {
        let t = k * 20_000_000;
        let mut raw: Vec<u8> = k.to_le_bytes().to_vec();
        raw.extend((0..24).map(|_| (next(&mut rng) % 5) as u8));
        w.write_bytes(&rec::SENSOR_FRAME, k, t, &raw).unwrap();
        w.write_bytes(&rec::ACTUATOR_CMD, k, t, &raw[..16]).unwrap();
        if k % 10 == 0 {
            w.write_json(&rec::NAV_ERROR, k, t, &json!({"t_s": t as f64 * 1e-9, "up": k as f64 * 0.01})).unwrap();
        }
        if (k + 1) % 50 == 0 {
            w.flush().unwrap();
        }
    }
    w.write_json(&rec::SUMMARY, 200, 4_000_000_000, &json!({"end": "frame_limit", "landed": true})).unwrap();
    w.finish().unwrap();
    buf.0.borrow().get_ref().clone()
}

/// The top-level records' offsets (opcode and length walked from the start magic).
fn record_starts(bytes: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut at = 8usize;
    while at + 9 <= bytes.len() {
        out.push(at);
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        match usize::try_from(len).ok().and_then(|l| (at + 9).checked_add(l)) {
            Some(end) if end <= bytes.len() => at = end,
            _ => break,
        }
    }
    out
}

/// What one mutation did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    BitFlips,
    Overwrite00,
    OverwriteFF,
    LengthField,
    StringLength,
    Truncation,
    Duplication,
    Deletion,
}

fn mutate(bytes: &[u8], starts: &[usize], rng: &mut u64) -> (Kind, Vec<u8>) {
    let mut b = bytes.to_vec();
    let len = b.len();
    let kind = match below(rng, 8) {
        0 => Kind::BitFlips,
        1 => Kind::Overwrite00,
        2 => Kind::OverwriteFF,
        3 => Kind::LengthField,
        4 => Kind::StringLength,
        5 => Kind::Truncation,
        6 => Kind::Duplication,
        _ => Kind::Deletion,
    };
    match kind {
        Kind::BitFlips => {
            for _ in 0..1 + below(rng, 4) {
                let at = below(rng, len);
                b[at] ^= 1 << below(rng, 8);
            }
        }
        Kind::Overwrite00 | Kind::OverwriteFF => {
            let at = below(rng, len);
            let n = (1 + below(rng, 16)).min(len - at);
            b[at..at + n].fill(if kind == Kind::Overwrite00 { 0x00 } else { 0xff });
        }
        Kind::LengthField => {
            // A top-level record's u64 length: anything, small, near the truth, or 2^64 - 1.
            let at = starts[below(rng, starts.len())] + 1;
            let old = u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
            let new = match below(rng, 4) {
                0 => next(rng),
                1 => next(rng) % 100_000,
                2 => old.wrapping_add(next(rng) % 64).wrapping_sub(32),
                _ => u64::MAX,
            };
            b[at..at + 8].copy_from_slice(&new.to_le_bytes());
        }
        Kind::StringLength => {
            // A u32 anywhere (the length of a string, a map, a schema's data inside a record).
            let at = below(rng, len - 4);
            let new = if below(rng, 2) == 0 { next(rng) as u32 } else { u32::MAX - below(rng, 16) as u32 };
            b[at..at + 4].copy_from_slice(&new.to_le_bytes());
        }
        Kind::Truncation => b.truncate(below(rng, len)),
        Kind::Duplication => {
            let at = below(rng, len);
            let n = (1 + below(rng, 4096)).min(len - at);
            let copy = b[at..at + n].to_vec();
            let to = below(rng, len + 1);
            b.splice(to..to, copy);
        }
        Kind::Deletion => {
            let at = below(rng, len);
            let n = (1 + below(rng, 4096)).min(len - at);
            b.drain(at..at + n);
        }
    }
    (kind, b)
}

/// 5,000 seeded mutants of a recording: no read panics, none asks for a single allocation over
/// the reader's record length limit (the structural bound: every buffer mcap's reader or parser
/// sizes from a length field is checked against it, or against the record it is in, first), and
/// every mutant gets a verdict; none that differs from the original is complete.
#[test]
fn five_thousand_mutants_are_classified_without_a_panic_or_an_unbounded_allocation() {
    let original = sample();
    let starts = record_starts(&original);
    assert!(starts.len() > 20, "{} records", starts.len());
    let (v, largest_clean, peak_clean) = measured_read(&original);
    assert_eq!(v, Some(Verdict::Complete));
    let bound = CHUNK_LIMIT.max(original.len());
    let mut rng = 2026;
    let mut counts: BTreeMap<(Kind, &str), u64> = BTreeMap::new();
    let (mut panics, mut over, mut unchanged, mut complete_changed) = (0, 0, 0, Vec::new());
    let (mut largest, mut peak) = (0usize, 0isize);
    for i in 0..5000 {
        let (kind, m) = mutate(&original, &starts, &mut rng);
        let (verdict, l, p) = measured_read(&m);
        largest = largest.max(l);
        peak = peak.max(p);
        if l > bound {
            over += 1;
        }
        let class = match &verdict {
            None => {
                panics += 1;
                "panic"
            }
            Some(Verdict::Complete) if m == original => {
                unchanged += 1;
                "complete (unchanged)"
            }
            Some(Verdict::Complete) => {
                complete_changed.push((i, kind));
                "complete"
            }
            Some(Verdict::Incomplete { .. }) => "incomplete",
            Some(Verdict::Corrupt { .. }) => "corrupt",
        };
        *counts.entry((kind, class)).or_insert(0) += 1;
    }
    let mut by_class: BTreeMap<&str, u64> = BTreeMap::new();
    for ((_, class), n) in &counts {
        *by_class.entry(class).or_insert(0) += n;
    }
    eprintln!("recording of {} bytes, {} records; 5000 mutants: {by_class:?}", original.len(), starts.len());
    for ((kind, class), n) in &counts {
        eprintln!("  {kind:?} {class}: {n}");
    }
    eprintln!(
        "largest single allocation: {largest} bytes (the original's read: {largest_clean}), peak held {peak} \
         (the original's read: {peak_clean}); bound {bound}"
    );
    assert_eq!(panics, 0, "reads panicked");
    assert_eq!(over, 0, "reads asked for more than {bound} bytes at once");
    assert!(complete_changed.is_empty(), "changed mutants read as complete: {complete_changed:?}");
    assert_eq!(by_class.values().sum::<u64>(), 5000);
    assert!(unchanged < 50, "{unchanged} mutants were no change");
}

const LANDER: &str = env!("CARGO_BIN_EXE_lander");

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lander-integrity-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs `lander ARGS`: exit code, stdout, stderr.
fn lander(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(LANDER).args(args).stdin(Stdio::null()).output().expect("starting lander");
    let text = |b: Vec<u8>| String::from_utf8_lossy(&b).into_owned();
    (out.status.code().unwrap_or(-1), text(out.stdout), text(out.stderr))
}

/// A short real SIL run, recorded: complete.
fn recorded() -> &'static PathBuf {
    static R: OnceLock<PathBuf> = OnceLock::new();
    R.get_or_init(|| {
        let path = tmp("short.mcap");
        let (code, out, err) =
            lander(&["sil", "--seed", "2", "--frames", "300", "--no-lincov", "--record", path.to_str().unwrap()]);
        assert_eq!(code, 0, "{out}\n{err}");
        path
    })
}

fn with_bytes(name: &str, edit: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut b = std::fs::read(recorded()).unwrap();
    edit(&mut b);
    let p = tmp(name);
    std::fs::write(&p, b).unwrap();
    p
}

fn verdict_of(json: &str) -> Value {
    serde_json::from_str::<Value>(json).unwrap()["verdict"].clone()
}

#[test]
fn report_and_replay_exit_0_on_a_complete_recording() {
    let f = recorded().to_str().unwrap();
    let (code, out, err) = lander(&["report", f, "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["complete"], true);
    assert!(r["truncated"].is_null());
    assert_eq!(r["verdict"], json!({"status": "complete"}));
    assert_eq!(r["summary"]["landed"], false, "300 frames do not land");
    let (code, out, err) = lander(&["replay", f, "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["identical"], r["commands"]);
    assert_eq!(r["recording_complete"], true);
    assert_eq!(r["verdict"]["status"], "complete");
}

/// A file whose end (the footer, part of the summary) is missing: reviewed whole, exit 3.
#[test]
fn report_and_replay_exit_3_on_an_incomplete_recording() {
    let p = with_bytes("cut.mcap", |b| b.truncate(b.len() - 30));
    let f = p.to_str().unwrap();
    let (code, out, err) = lander(&["report", f, "--json"]);
    assert_eq!(code, 3, "{err}");
    let r: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["complete"], false);
    assert!(r["truncated"].as_str().unwrap().contains("without a footer"), "{r}");
    assert_eq!(r["verdict"]["status"], "incomplete");
    assert_eq!(r["messages"]["/sil/sensor_frame"], 300);
    assert!(err.contains(f) && err.contains("incomplete"), "{err}");
    let (code, out, err) = lander(&["replay", f, "--json"]);
    assert_eq!(code, 3, "{err}");
    let r: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["commands"], 300);
    assert_eq!(r["identical"], 300);
    assert_eq!(r["recording_complete"], false);
    assert_eq!(verdict_of(&out)["status"], "incomplete");
    // The text forms say so too.
    let (code, out, _) = lander(&["report", f]);
    assert_eq!(code, 3);
    assert!(out.contains("INCOMPLETE"), "{out}");
}

/// A flipped bit in the middle: an error naming the file, the byte range and what failed.
#[test]
fn report_and_replay_refuse_a_corrupt_recording_with_exit_2() {
    let p = with_bytes("flipped.mcap", |b| {
        let at = b.len() / 2;
        b[at] ^= 0x04;
    });
    let f = p.to_str().unwrap();
    for cmd in ["report", "replay"] {
        let (code, out, err) = lander(&[cmd, f, "--json"]);
        assert_eq!(code, 2, "{cmd}: {out}{err}");
        assert!(out.is_empty(), "{cmd}: {out}");
        assert!(err.contains(f) && err.contains("corrupt in bytes"), "{cmd}: {err}");
    }
}

fn corrupt_at_byte_0(p: &Path) {
    for cmd in ["report", "replay"] {
        let (code, _, err) = lander(&[cmd, p.to_str().unwrap()]);
        assert_eq!(code, 2, "{cmd} {}: {err}", p.display());
        assert!(err.contains("corrupt") && err.contains("byte") && err.contains("not an MCAP file"), "{err}");
    }
}

#[test]
fn report_and_replay_refuse_files_that_are_not_recordings() {
    let empty = tmp("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    corrupt_at_byte_0(&empty);
    let toml = tmp("scenario.mcap");
    std::fs::write(&toml, sim::scenario::preset_text("baseline").unwrap()).unwrap();
    corrupt_at_byte_0(&toml);
    let mut rng = 9;
    let random: Vec<u8> = (0..1 << 20).map(|_| next(&mut rng) as u8).collect();
    let noise = tmp("random.mcap");
    std::fs::write(&noise, random).unwrap();
    corrupt_at_byte_0(&noise);
    // Magic and a record of length 2^64 - 1: refused, no panic.
    let mut b = mcap::MAGIC.to_vec();
    b.push(0x05);
    b.extend(u64::MAX.to_le_bytes());
    b.extend([0; 3]);
    let huge = tmp("huge.mcap");
    std::fs::write(&huge, b).unwrap();
    for cmd in ["report", "replay"] {
        let (code, _, err) = lander(&[cmd, huge.to_str().unwrap()]);
        assert_eq!(code, 2, "{cmd}: {err}");
        assert!(err.contains("corrupt") && err.contains("over the limit") && !err.contains("panicked"), "{err}");
    }
}
