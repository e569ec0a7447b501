//! Decoder fuzzing: every decoder the tools run on bytes from outside, fed seeded mutants of
//! valid inputs, each read inside `catch_unwind` so that a panic is counted, not fatal.
//!
//! The targets ([`Target`]) are the paths bytes take into the tools: a sensor frame and an
//! actuator command as the recorder writes them and `lander replay` decodes them (protobuf,
//! then the wire check, then the frame stepped through a live partition: the decoded frame goes
//! where a recorded one would), a Monte Carlo shard (postcard, then the merge's statistics), a
//! recording (the verifying reader), and a scenario (the parser with its checks, then the
//! partition and plant built from what it accepts).
//!
//! The mutator ([`mutate`]) makes one to eight edits, each drawn from: flip a bit, set a byte
//! to 0, 0xff or a random value, write a boundary u32 or u64 (0, 1, 2^31, 2^63, 2^64 - 1, the
//! input's length) at a random offset, truncate, insert random bytes, repeat a slice, cut a
//! slice out. CI runs a fixed budget per target ([`run`] in this module's tests); `lander bench
//! --fuzz N` runs a longer one and reports inputs per second.

use crate::recording::{self as rec, RecordingWriter};
use analysis::mc::Shard;
use interfaces::msgs::ActuatorCmd;
use interfaces::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// What a fuzzed decoder is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Target {
    /// A recorded sensor frame: protobuf, the wire check, a partition step.
    SensorFrame,
    /// A recorded actuator command: protobuf, the wire check.
    ActuatorCmd,
    /// A Monte Carlo shard: its magic, format and identity, then the campaign statistics of its
    /// runs.
    Shard,
    /// An MCAP recording: the verifying reader.
    Recording,
    /// A scenario file: parse and check, then the partition and the plant it configures.
    Scenario,
}

impl Target {
    /// Every target.
    pub const ALL: [Target; 5] =
        [Target::SensorFrame, Target::ActuatorCmd, Target::Shard, Target::Recording, Target::Scenario];

    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            Target::SensorFrame => "sensor-frame",
            Target::ActuatorCmd => "actuator-cmd",
            Target::Shard => "shard",
            Target::Recording => "recording",
            Target::Scenario => "scenario",
        }
    }
}

/// splitmix64.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A stream seeded `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x0066_757a_7a00_0000)
    }

    /// The next value.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// One to eight seeded edits of `input` (module docs).
pub fn mutate(input: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = input.to_vec();
    for _ in 0..1 + rng.below(8) {
        let len = b.len();
        let at = rng.below(len.max(1));
        match rng.below(8) {
            0 if len > 0 => b[at] ^= 1 << rng.below(8),
            1 if len > 0 => b[at] = [0, 0xff, rng.next_u64() as u8][rng.below(3)],
            2 => {
                let len64 = len as u64;
                let v = [0, 1, 1 << 31, 1 << 63, u64::MAX, len64, len64.wrapping_mul(2)][rng.below(7)];
                let bytes = v.to_le_bytes();
                let n = if rng.below(2) == 0 { 4 } else { 8 };
                for (i, x) in bytes.iter().take(n).enumerate() {
                    if let Some(slot) = b.get_mut(at + i) {
                        *slot = *x;
                    }
                }
            }
            3 => b.truncate(at),
            4 => {
                let n = 1 + rng.below(16);
                let ins: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                b.splice(at..at, ins);
            }
            5 if len > 0 => {
                let n = 1 + rng.below(64.min(len - at));
                let slice = b[at..at + n].to_vec();
                let to = rng.below(len + 1);
                b.splice(to..to, slice);
            }
            6 if len > 0 => {
                let n = 1 + rng.below(64.min(len - at));
                b.drain(at..at + n);
            }
            _ if len > 0 => b[at] = rng.next_u64() as u8,
            _ => b.push(rng.next_u64() as u8),
        }
    }
    b
}

/// What a target made of an input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reading {
    /// Decoded and accepted.
    Accepted,
    /// Refused with an error (the decoder's answer to bad input).
    Refused,
}

/// The valid inputs a target's mutants start from, and what its decoder needs.
pub struct Corpus {
    target: Target,
    seeds: Vec<Vec<u8>>,
    partition: Option<fsw::partition::Partition<'static>>,
}

impl std::fmt::Debug for Corpus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Corpus").field("target", &self.target).field("seeds", &self.seeds.len()).finish()
    }
}

/// A small but complete recording: the scenario, the run metadata, and frames, commands and a
/// JSON message in several chunks.
fn sample_recording(s: &Scenario) -> anyhow::Result<Vec<u8>> {
    let mut cursor = std::io::Cursor::new(Vec::new());
    {
        let meta = BTreeMap::from([("seed".to_owned(), "1".to_owned()), ("run".to_owned(), "0".to_owned())]);
        let toml = sim::scenario::preset_text("baseline").unwrap_or_default();
        let mut w = RecordingWriter::new(&mut cursor, toml, meta)?;
        let mut plant = harness::run::PlantLoop::new(s, 1, 0, None);
        for k in 0..40u64 {
            let Some((sf, _)) = plant.next_frame() else { break };
            w.write_bytes(&rec::SENSOR_FRAME, k, sf.time.0, &rec::proto::encode_sensor_frame(&sf))?;
            w.write_bytes(&rec::ACTUATOR_CMD, k, sf.time.0, &rec::proto::encode_actuator_cmd(&ActuatorCmd::default()))?;
            let log = foxglove::messages::Log { message: "frame".to_owned(), level: 2, ..Default::default() };
            w.write_bytes(&rec::LOG, k, sf.time.0, &prost::Message::encode_to_vec(&log))?;
            if k % 10 == 9 {
                w.flush()?;
            }
        }
        w.finish()?;
    }
    Ok(cursor.into_inner())
}

impl Corpus {
    /// The corpus of `target`: its valid seed inputs (a few real ones, made here) and, for the
    /// sensor frame, the partition the decoded frames are stepped through.
    pub fn new(target: Target) -> anyhow::Result<Corpus> {
        let s = sim::scenario::baseline();
        let mut partition = None;
        let seeds = match target {
            Target::SensorFrame => {
                let mut plant = harness::run::PlantLoop::new(&s, 1, 0, None);
                let mut out = Vec::new();
                while let Some((sf, _)) = plant.next_frame() {
                    out.push(rec::proto::encode_sensor_frame(&sf));
                    if out.len() == 60 {
                        break;
                    }
                }
                partition = Some(harness::flight_software(&s)?);
                out
            }
            Target::ActuatorCmd => {
                let mut fsw = harness::flight_software(&s)?;
                let mut plant = harness::run::PlantLoop::new(&s, 1, 0, None);
                let mut out = Vec::new();
                while let Some((sf, _)) = plant.next_frame() {
                    out.push(rec::proto::encode_actuator_cmd(&fsw.step(&sf).cmd));
                    if out.len() == 10 {
                        break;
                    }
                }
                out
            }
            Target::Shard => {
                let runs: Vec<_> = (0..2).map(|i| small_campaign_run(&s, i)).collect::<anyhow::Result<_>>()?;
                let identity = analysis::mc::ShardIdentity {
                    format: analysis::mc::SHARD_FORMAT,
                    scenario: s.name.to_string(),
                    scenario_hash: analysis::mc::scenario_hash(&s),
                    seed: 1,
                    runs: 2,
                    shard: 0,
                    shards: 1,
                    commit: analysis::mc::COMMIT.to_owned(),
                };
                vec![analysis::mc::encode_shard(&Shard { identity, members: runs })?]
            }
            Target::Recording => vec![sample_recording(&s)?],
            Target::Scenario => vec![sim::scenario::preset_text("baseline").unwrap_or_default().as_bytes().to_vec()],
        };
        Ok(Corpus { target, seeds, partition })
    }

    /// The valid inputs.
    pub fn seeds(&self) -> &[Vec<u8>] {
        &self.seeds
    }

    /// Reads `bytes` with the target's decoder; `Err` with the panic's message if it panicked.
    pub fn read(&mut self, bytes: &[u8]) -> Result<Reading, String> {
        let target = self.target;
        let partition = &mut self.partition;
        catch_unwind(AssertUnwindSafe(|| read(target, bytes, partition))).map_err(|p| {
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "a panic without a message".to_owned())
        })
    }
}

/// A campaign run of the baseline's dispersions, cut short: what a shard holds, small enough to
/// make in a test (the first 400 frames: the run's structure, not its landing).
fn small_campaign_run(s: &Scenario, run: u64) -> anyhow::Result<analysis::mc::CampaignRun> {
    let mut short = s.clone();
    short.time.max_flight_time_s = 8.0;
    let reference = harness::closed_loop::fly_reference(s)?;
    analysis::mc::campaign_run(&short, &reference, 1, run)
}

fn read(target: Target, bytes: &[u8], partition: &mut Option<fsw::partition::Partition<'static>>) -> Reading {
    let accepted = |ok: bool| if ok { Reading::Accepted } else { Reading::Refused };
    match target {
        Target::SensorFrame => match rec::proto::decode_sensor_frame(bytes) {
            Ok(f) if f.check().is_ok() => {
                if let Some(p) = partition {
                    let out = p.step(&f);
                    assert!(out.cmd.check().is_ok(), "the partition answered a decoded frame with a bad command");
                }
                Reading::Accepted
            }
            _ => Reading::Refused,
        },
        Target::ActuatorCmd => {
            accepted(rec::proto::decode_actuator_cmd(bytes).is_ok_and(|c: ActuatorCmd| c.check().is_ok()))
        }
        Target::Shard => {
            // Behind the checksum too: the same mutant re-sealed, so that the decoder and the
            // statistics see the damage the checksum refuses (a panic there counts as any other).
            let _ = read_shard(&analysis::mc::resealed_shard(bytes));
            read_shard(bytes)
        }
        Target::Recording => accepted(rec::read_verified(bytes).complete()),
        Target::Scenario => {
            let Ok(text) = std::str::from_utf8(bytes) else { return Reading::Refused };
            match sim::scenario::parse("fuzz.toml", text) {
                Ok(s) => {
                    let _ = harness::flight_software(&s);
                    let _ = sim::plant::Plant::new(&s, 1, 0, true);
                    Reading::Accepted
                }
                Err(_) => Reading::Refused,
            }
        }
    }
}

/// A shard file's bytes decoded, then its runs' campaign statistics.
fn read_shard(bytes: &[u8]) -> Reading {
    match analysis::mc::decode_shard(bytes) {
        Ok(shard) => {
            let id = shard.identity;
            if analysis::mc::statistics(shard.members, id.seed, id.runs).is_ok() {
                Reading::Accepted
            } else {
                Reading::Refused
            }
        }
        Err(_) => Reading::Refused,
    }
}

/// What a fuzzing run found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The target.
    pub target: Target,
    /// Inputs read (mutants, after the seeds themselves).
    pub inputs: u64,
    /// Accepted by the decoder.
    pub accepted: u64,
    /// Of those, mutants that differ from their seed input (for a recording, which proves its
    /// every byte, this must be 0: an edit that reads as complete is an edit not caught).
    pub accepted_changed: u64,
    /// Refused with an error.
    pub refused: u64,
    /// Panicked.
    pub panics: u64,
    /// The first panic: the mutant's seed (`mutate` of seed input `seed_input` with `Rng::new`
    /// of it reproduces the input) and the message.
    pub first_panic: Option<(u64, usize, String)>,
    /// Seeds of the corpus that were not accepted themselves (a broken corpus: should be 0).
    pub seeds_refused: u64,
}

/// Reads every seed input of `target`, then `inputs` mutants, the i-th made by [`mutate`] of
/// seed input i mod seeds with `Rng::new(seed + i)`.
pub fn run(target: Target, inputs: u64, seed: u64) -> anyhow::Result<Report> {
    let mut corpus = Corpus::new(target)?;
    Ok(run_corpus(&mut corpus, inputs, seed))
}

fn run_corpus(corpus: &mut Corpus, inputs: u64, seed: u64) -> Report {
    let mut r = Report {
        target: corpus.target,
        inputs,
        accepted: 0,
        accepted_changed: 0,
        refused: 0,
        panics: 0,
        first_panic: None,
        seeds_refused: 0,
    };
    for i in 0..corpus.seeds.len() {
        let s = corpus.seeds[i].clone();
        if corpus.read(&s) != Ok(Reading::Accepted) {
            r.seeds_refused += 1;
        }
    }
    for i in 0..inputs {
        let which = (i % corpus.seeds.len() as u64) as usize;
        let m = mutate(&corpus.seeds[which], &mut Rng::new(seed.wrapping_add(i)));
        match corpus.read(&m) {
            Ok(Reading::Accepted) => {
                r.accepted += 1;
                r.accepted_changed += u64::from(m != corpus.seeds[which]);
            }
            Ok(Reading::Refused) => r.refused += 1,
            Err(msg) => {
                r.panics += 1;
                r.first_panic.get_or_insert((seed.wrapping_add(i), which, msg));
            }
        }
    }
    r
}

/// One target of `lander bench --fuzz`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchRow {
    /// What the mutants found.
    pub report: Report,
    /// Wall time of the mutants \[s\].
    pub wall_s: f64,
    /// Mutants read per second.
    pub inputs_per_s: f64,
    /// The baseline, measured in the same run: the valid seed inputs read per second.
    pub seeds_per_s: f64,
}

/// Fuzzes every target with `inputs` mutants each, timing them against reads of the valid seed
/// inputs (the same decoders on inputs they accept whole).
pub fn bench(inputs: u64, seed: u64) -> anyhow::Result<Vec<BenchRow>> {
    let mut rows = Vec::new();
    for target in Target::ALL {
        let mut corpus = Corpus::new(target)?;
        let reads = (inputs / 10).clamp(10, 2000);
        let t0 = std::time::Instant::now();
        for i in 0..reads {
            let s = corpus.seeds[(i % corpus.seeds.len() as u64) as usize].clone();
            let _ = corpus.read(&s);
        }
        let seeds_per_s = reads as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let mut corpus = Corpus::new(target)?;
        let t0 = std::time::Instant::now();
        let report = run_corpus(&mut corpus, inputs, seed);
        let wall_s = t0.elapsed().as_secs_f64();
        rows.push(BenchRow { report, wall_s, inputs_per_s: inputs as f64 / wall_s.max(1e-9), seeds_per_s });
    }
    Ok(rows)
}

/// The bench as a table.
pub fn bench_text(rows: &[BenchRow]) -> String {
    let mut out = format!(
        "{:<14} {:>9} {:>9} {:>9} {:>9} {:>6} {:>8} {:>12} {:>12} {:>7}\n",
        "target", "inputs", "accepted", "(edited)", "refused", "panics", "wall s", "inputs/s", "seeds/s", "ratio"
    );
    for r in rows {
        out.push_str(&format!(
            "{:<14} {:>9} {:>9} {:>9} {:>9} {:>6} {:>8.1} {:>12.0} {:>12.0} {:>7.2}\n",
            r.report.target.name(),
            r.report.inputs,
            r.report.accepted,
            r.report.accepted_changed,
            r.report.refused,
            r.report.panics,
            r.wall_s,
            r.inputs_per_s,
            r.seeds_per_s,
            r.inputs_per_s / r.seeds_per_s.max(1e-9)
        ));
        if let Some((seed, which, msg)) = &r.report.first_panic {
            out.push_str(&format!("  first panic: mutant seed {seed} of seed input {which}: {msg}\n"));
        }
    }
    out.push_str(
        "(edited: accepted mutants that differ from their valid input; ratio: mutants read per second over valid \
         inputs read per second, same decoder, same run)\n",
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CI budget: every decoder, its seeds accepted, its mutants read without a panic. The
    /// budgets keep the whole to a few seconds (`lander bench --fuzz` measures the rates: about
    /// 25,000 shards, 50,000 recordings and 25,000 scenarios a second, the frames and commands
    /// faster); the benchmark runs a million of each.
    #[test]
    fn every_decoder_reads_its_mutants_without_a_panic() {
        for (target, inputs) in [
            (Target::SensorFrame, 200_000),
            (Target::ActuatorCmd, 200_000),
            (Target::Shard, 20_000),
            (Target::Recording, 20_000),
            (Target::Scenario, 10_000),
        ] {
            let r = run(target, inputs, 2027).unwrap();
            assert_eq!(r.seeds_refused, 0, "{}: its valid inputs are refused", target.name());
            assert_eq!(r.panics, 0, "{}: {:?}", target.name(), r.first_panic);
            assert_eq!(r.accepted + r.refused, inputs);
            // Mutants reach both answers: the mutator makes inputs the decoder accepts and ones
            // it refuses (a fuzzer whose every input fails at the first byte tests nothing).
            assert!(r.refused > 0, "{}: no mutant refused", target.name());
            if target == Target::Recording {
                assert_eq!(r.accepted_changed, 0, "an edited recording read as complete");
            } else if target == Target::Shard {
                assert_eq!(r.accepted_changed, 0, "an edited shard passed its checksum");
            } else {
                assert!(r.accepted > 0, "{}: no mutant accepted", target.name());
            }
        }
    }

    /// A recording mutant is never complete unless it is the recording itself: every edit is
    /// caught by a CRC, a length check or the digest.
    #[test]
    fn no_recording_mutant_is_complete() {
        let corpus = Corpus::new(Target::Recording).unwrap();
        let original = &corpus.seeds()[0];
        for i in 0..10_000 {
            let m = mutate(original, &mut Rng::new(i));
            if &m != original {
                assert!(!rec::read_verified(&m).complete(), "mutant {i} reads as complete");
            }
        }
    }

    /// Behind its checksum a shard's decoder still meets damage: re-sealed mutants (the damage
    /// taken into the checksum) reach both answers, none panics, and not one of the same mutants
    /// unsealed reads.
    #[test]
    fn resealed_shard_mutants_reach_the_decoder_and_unsealed_ones_never_read() {
        let corpus = Corpus::new(Target::Shard).unwrap();
        let original = &corpus.seeds()[0];
        let (mut accepted, mut refused) = (0, 0);
        for i in 0..2_000 {
            let m = mutate(original, &mut Rng::new(i));
            let resealed = analysis::mc::resealed_shard(&m);
            match catch_unwind(|| read_shard(&resealed)) {
                Ok(Reading::Accepted) => accepted += 1,
                Ok(Reading::Refused) => refused += 1,
                Err(_) => panic!("re-sealed mutant {i} panicked the decoder"),
            }
            if &m != original {
                assert!(analysis::mc::decode_shard(&m).is_err(), "mutant {i} passed the checksum");
            }
        }
        assert!(accepted > 0 && refused > 0, "re-sealed mutants: {accepted} accepted, {refused} refused");
    }

    /// The mutator is a function of its seed, and edits.
    #[test]
    fn the_mutator_is_seeded() {
        let input: Vec<u8> = (0..200u8).collect();
        assert_eq!(mutate(&input, &mut Rng::new(5)), mutate(&input, &mut Rng::new(5)));
        let changed = (0..100).filter(|i| mutate(&input, &mut Rng::new(*i)) != input).count();
        assert!(changed >= 95, "{changed}");
    }
}
