//! Software in the loop, end to end, through the built binaries (`lander sil` starts
//! `lander-plant`, `lander-fsw` and `lander-recorder` from beside itself; cargo builds all four
//! for this test). These tests live in `tools/tests/` rather than the workspace `tests/` crate
//! because only a package's own integration tests get its binaries built and their paths
//! (`CARGO_BIN_EXE_*`).
//!
//! What is checked: a SIL run lands and reproduces the in-process run of the same seed bit for
//! bit (summary, every command, final truth); two runs at once do not interfere; the recording
//! decodes with the `mcap` crate's own reader (every channel, schema and message); `lander
//! replay` reproduces every command; each fault (plant, host or recorder killed; malformed or
//! non-finite messages) is noticed, reported and handled. Every child run has a watchdog.
//!
//! A SIL run that several tests read is started once per test binary (a `OnceLock` helper beside
//! its tests); each test checks one property of it.

use harness::run::{DIGEST_START, RunSummary, digest_command, run_dispersed, run_dispersed_observed};
use interfaces::msgs::ActuatorCmd;
use serde_json::Value;
use sil::recording as rec;
use sil::supervisor::truth_bits;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const LANDER: &str = env!("CARGO_BIN_EXE_lander");

/// Longest any one `lander` invocation may take before the test kills it and fails: a hang
/// guard, not a speed requirement (a full recorded run takes a small fraction of it).
const WATCHDOG: Duration = Duration::from_secs(300);

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lander-sil-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs `lander ARGS`; returns the exit code and stdout.
fn lander(args: &[&str]) -> (i32, String) {
    let mut child = Command::new(LANDER)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("starting lander");
    let mut out = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut out, &mut s).unwrap();
        s
    });
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > WATCHDOG {
            let _ = child.kill();
            panic!("lander {args:?} did not finish within {WATCHDOG:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status.code().unwrap_or(-1), reader.join().unwrap())
}

/// Every `lander sil` removes stale domains of dead runs at start-up; the test that plants one
/// must not have it removed by a parallel test's run before it looks. It takes this lock for
/// writing, every other run for reading.
static STALE: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// Runs `lander sil --json ARGS`; returns the exit code and the summary.
fn sil(args: &[&str]) -> (i32, Value) {
    let _shared = STALE.read().unwrap_or_else(|e| e.into_inner());
    sil_unlocked(args)
}

/// Runs without the pre-flight LinCov (a whole LinCov run each) unless `args` holds the marker `+lincov` (or
/// supplies an envelope file).
fn sil_unlocked(args: &[&str]) -> (i32, Value) {
    let mut all = vec!["sil", "--json"];
    let with_lincov = args.contains(&"+lincov");
    if !with_lincov && !args.contains(&"--envelope") {
        all.push("--no-lincov");
    }
    all.extend(args.iter().filter(|a| **a != "+lincov"));
    let (code, out) = lander(&all);
    let v: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("summary of sil {args:?}: {e}\n{out}"));
    assert_eq!(v["exit_code"].as_i64(), Some(i64::from(code)), "exit code and summary disagree");
    (code, v)
}

fn process<'a>(v: &'a Value, role: &str) -> &'a Value {
    v["processes"].as_array().unwrap().iter().find(|p| p["role"] == role).unwrap_or_else(|| panic!("no {role} in {v}"))
}

fn cmd_bits(c: &ActuatorCmd) -> (u64, Vec<u64>, u32) {
    let v = c.thrust_accel_body_m_s2.iter().chain(&c.torque_body_n_m).map(|x| x.to_bits()).collect();
    (c.time.0, v, c.phase.0)
}

/// The independent read of a finished recording: the `mcap` crate's summary and message stream.
struct Decoded {
    counts: BTreeMap<String, u64>,
    schemas: BTreeMap<String, (String, String, String)>,
    commands: Vec<(u32, ActuatorCmd)>,
    frames: u64,
    /// JSON channels as read; Foxglove's protobuf channels decoded with the SDK's types and
    /// written out with their protobuf field names.
    json: BTreeMap<String, Vec<Value>>,
    /// Encoded size of each `/scene` message.
    scene_bytes: Vec<usize>,
}

/// A Foxglove SDK message, decoded, as JSON with its fields' protobuf names.
fn foxglove_json(topic: &str, data: &[u8]) -> Value {
    use foxglove::messages::{FrameTransform, Log, SceneUpdate};
    use prost::Message;
    let stamp = |t: Option<foxglove::messages::Timestamp>| {
        t.map_or(Value::Null, |t| serde_json::json!({"sec": t.sec(), "nsec": t.nsec()}))
    };
    let xyz = |x: f64, y: f64, z: f64| serde_json::json!({"x": x, "y": y, "z": z});
    match topic {
        "/tf" => {
            let m = FrameTransform::decode(data).unwrap();
            let (t, q) = (m.translation.unwrap(), m.rotation.unwrap());
            serde_json::json!({"timestamp": stamp(m.timestamp), "parent_frame_id": m.parent_frame_id,
                "child_frame_id": m.child_frame_id, "translation": xyz(t.x, t.y, t.z),
                "rotation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w}})
        }
        "/scene" => {
            let m = SceneUpdate::decode(data).unwrap();
            let entities: Vec<Value> = m
                .entities
                .iter()
                .map(|e| {
                    let lines: Vec<Value> = e
                        .lines
                        .iter()
                        .map(|l| serde_json::json!({"points": l.points.iter().map(|p| xyz(p.x, p.y, p.z)).collect::<Vec<_>>()}))
                        .collect();
                    serde_json::json!({"id": e.id, "frame_id": e.frame_id, "timestamp": stamp(e.timestamp), "lines": lines})
                })
                .collect();
            serde_json::json!({"entities": entities, "deletions": m.deletions.len()})
        }
        "/log" => {
            let m = Log::decode(data).unwrap();
            serde_json::json!({"timestamp": stamp(m.timestamp), "level": m.level, "message": m.message, "name": m.name})
        }
        other => panic!("no Foxglove SDK message on {other}"),
    }
}

fn decode_recording(path: &Path) -> Decoded {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished recording has a summary section");
    let stats = summary.stats.clone().expect("statistics record");
    let mut d = Decoded {
        counts: BTreeMap::new(),
        schemas: BTreeMap::new(),
        commands: Vec::new(),
        frames: 0,
        json: BTreeMap::new(),
        scene_bytes: Vec::new(),
    };
    for c in summary.channels.values() {
        let (name, enc) =
            c.schema.as_ref().map_or((String::new(), String::new()), |s| (s.name.clone(), s.encoding.clone()));
        d.schemas.insert(c.topic.clone(), (name, enc, c.message_encoding.clone()));
        d.counts.insert(c.topic.clone(), 0);
    }
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *d.counts.get_mut(&m.channel.topic).unwrap() += 1;
        match m.channel.message_encoding.as_str() {
            "json" => {
                let v: Value = serde_json::from_slice(&m.data).unwrap();
                d.json.entry(m.channel.topic.clone()).or_default().push(v);
            }
            "protobuf" if m.channel.topic == rec::ACTUATOR_CMD.topic => {
                d.commands.push((m.sequence, rec::proto::decode_actuator_cmd(&m.data).unwrap()));
            }
            "protobuf" if ["/tf", "/scene", "/log"].contains(&m.channel.topic.as_str()) => {
                if m.channel.topic == "/scene" {
                    d.scene_bytes.push(m.data.len());
                }
                d.json.entry(m.channel.topic.clone()).or_default().push(foxglove_json(&m.channel.topic, &m.data));
            }
            "protobuf" => {
                assert_eq!(m.channel.topic, rec::SENSOR_FRAME.topic);
                let f = rec::proto::decode_sensor_frame(&m.data).unwrap();
                // Log and publish times are real instants: the baseline's epoch
                // (2028-01-01T00:00:00Z) plus the frame's flight time.
                let epoch_ns = sim::scenario::baseline().time.epoch_utc.unix_ns();
                assert_eq!(epoch_ns, 1_830_297_600_000_000_000);
                assert_eq!((m.log_time, m.publish_time), (epoch_ns + f.time.0, epoch_ns + f.time.0));
                d.frames += 1;
            }
            other => panic!("unexpected message encoding {other}"),
        }
    }
    let total: u64 = d.counts.values().sum();
    assert_eq!(stats.message_count, total, "statistics record and messages disagree");
    for (id, n) in &stats.channel_message_counts {
        let topic = &summary.channels[id].topic;
        assert_eq!(d.counts[topic], *n, "message count of {topic}");
    }
    d
}

/// The recording has every channel with the schemas Foxglove recognizes, each at its rate, with
/// Foxglove's fields where Foxglove looks for them.
fn check_recording(d: &Decoded, frames: u64) {
    // Every channel has a schema: the names Foxglove recognizes, JSON Schema for JSON, the
    // embedded descriptor set for protobuf.
    for c in rec::channels() {
        let (schema, schema_enc, enc) = d.schemas.get(c.topic).unwrap_or_else(|| panic!("channel {} missing", c.topic));
        assert_eq!((schema.as_str(), enc.as_str()), (c.schema, c.encoding), "{}", c.topic);
        let expected = if c.encoding == "protobuf" { "protobuf" } else { "jsonschema" };
        assert_eq!(schema_enc, expected, "{}", c.topic);
    }
    assert_eq!(d.schemas["/tf"].0, "foxglove.FrameTransform");
    assert_eq!(d.schemas["/scene"].0, "foxglove.SceneUpdate");
    assert_eq!(d.schemas["/log"].0, "foxglove.Log");
    // Raw channels: every frame; plots at 5 Hz (frames 0, 10, 20, ...): ceil(frames / 10).
    let plots = frames.div_ceil(10);
    assert_eq!(d.counts[rec::SENSOR_FRAME.topic], frames);
    assert_eq!(d.frames, frames);
    assert_eq!(d.counts[rec::ACTUATOR_CMD.topic], frames);
    assert_eq!(d.counts["/tf"], 2 * plots);
    for t in ["/nav/error", "/gnc/dispersion", "/gnc/dv", "/gnc/thrust"] {
        assert_eq!(d.counts[t], plots, "{t}");
    }
    assert_eq!(d.counts["/sil/summary"], 1);
    assert_eq!(d.counts["/sil/held"], 0);
    // One scene every 10 s of flight plus the final one.
    assert_eq!(d.counts["/scene"], frames.div_ceil(500) + 1);
    for s in rec::RESIDUALS {
        assert!(d.counts[s.topic] > 0 || s.topic.ends_with("trn") || s.topic.ends_with("hda"), "{} empty", s.topic);
    }
    // Counters at 1 Hz (frames 0, 50, 100, ...), every sensor by name.
    assert_eq!(d.counts[rec::SENSORS.topic], frames.div_ceil(sil::recorder::SENSORS_EVERY));
    let last = d.json[rec::SENSORS.topic].last().unwrap();
    for s in interfaces::msgs::Sensor::ALL {
        assert!(last["sensors"][s.name()]["accepted"].is_u64(), "{}", s.name());
    }
    assert!(last["sensors"]["star_tracker"]["accepted"].as_u64().unwrap() > 0);
    // Foxglove's fields are where Foxglove looks for them.
    for tf in &d.json["/tf"] {
        assert_eq!(tf["parent_frame_id"], "site");
        assert!(tf["child_frame_id"] == "lander" || tf["child_frame_id"] == "lander_estimate");
        for k in ["x", "y", "z"] {
            assert!(tf["translation"][k].is_f64() && tf["rotation"][k].is_f64());
        }
        let q = &tf["rotation"];
        let n: f64 = ["x", "y", "z", "w"].iter().map(|k| q[k].as_f64().unwrap().powi(2)).sum();
        assert!((n - 1.0).abs() < 1e-9, "rotation not a unit quaternion: {q}");
        assert!(
            tf["timestamp"]["sec"].as_u64().is_some_and(|t| t >= 1_830_297_600) && tf["timestamp"]["nsec"].is_u64()
        );
    }
    // The trajectory goes out incrementally: the segments, one per message while the vehicle
    // flies, overlap by one point and together hold the whole track (a point per second); every
    // message also replaces the coarse overview. Each message is bounded whatever the flight's
    // length: 2 × 128 overview points and 2 × 11 segment points of 29 bytes of protobuf each
    // (three doubles and their tags, the point's own tag and length) are 8.1 kB; the bound leaves
    // room for the fixed entities.
    let mut track: Vec<Value> = Vec::new();
    for (n, u) in d.json["/scene"].iter().enumerate() {
        let ids: Vec<&str> = u["entities"].as_array().unwrap().iter().map(|e| e["id"].as_str().unwrap()).collect();
        assert_eq!(ids[..4], ["site", "moon", "trajectory", "vehicle"]);
        if let Some(seg) = u["entities"].get(4) {
            assert_eq!(ids[4], format!("trajectory/{n:05}"), "segments numbered in order");
            let points = seg["lines"][0]["points"].as_array().unwrap();
            if let Some(last) = track.last() {
                assert_eq!(&points[0], last, "segment {n} starts where the previous one ended");
            }
            track.extend(points.iter().skip(usize::from(!track.is_empty())).cloned());
        }
        assert!(ids.len() <= 5);
        let bytes = d.scene_bytes[n];
        assert!(bytes < 12 << 10, "scene message {n}: {bytes} bytes");
    }
    assert_eq!(track.len() as u64, frames.div_ceil(50));
    let last_scene = d.json["/scene"].last().unwrap();
    let overview = last_scene["entities"][2]["lines"][0]["points"].as_array().unwrap();
    assert!(overview.len() <= sil::recorder::SCENE_OVERVIEW_POINTS && overview.len() >= 2);
    assert_eq!((overview.first(), overview.last()), (track.first(), track.last()));
    // The true trajectory ends at the site: the dispersed-landing limit is 50 m from the true site
    // (dispersed.rs), and the last point is at most 1 s of terminal descent (< 1.3 m/s) above it.
    let p = track.last().unwrap();
    let dist = ["x", "y", "z"].iter().map(|k| p[k].as_f64().unwrap().powi(2)).sum::<f64>().sqrt();
    assert!(dist < 50.0 + 1.3, "last trajectory point {dist} m from the site");
    let logs = &d.json["/log"];
    for l in logs {
        assert!(l["level"].as_u64().is_some_and(|x| (1..=5).contains(&x)) && l["message"].is_string());
    }
    let texts: Vec<&str> = logs.iter().map(|l| l["message"].as_str().unwrap()).collect();
    assert!(texts.iter().any(|t| t.starts_with("PDI")), "{texts:?}");
    assert!(texts.iter().any(|t| t.starts_with("touchdown")), "{texts:?}");
    for t in ["approach", "terminal"] {
        assert!(texts.iter().any(|x| x.contains(&format!("-> {t}"))), "no phase change to {t}: {texts:?}");
    }
    let nav = &d.json["/nav/error"][0];
    for k in ["error", "filter_plus_3sigma", "filter_minus_3sigma"] {
        assert!(nav[k]["pos_m"]["up"].is_f64(), "{k}: {nav}");
    }
}

/// Two SIL runs at once (seed 1 recorded, with the pre-flight LinCov envelope; seed 2) and the
/// same seeds run in process (seed 1's commands kept).
struct TwoRuns {
    record: PathBuf,
    a: (i32, Value),
    b: (i32, Value),
    cmds1: Vec<ActuatorCmd>,
    r1: harness::run::RunResult,
    r2: harness::run::RunResult,
}

fn two_runs() -> &'static TwoRuns {
    static RUNS: OnceLock<TwoRuns> = OnceLock::new();
    RUNS.get_or_init(|| {
        let s = sim::scenario::baseline();
        let record = tmp("seed1.mcap");
        let record_s = record.to_str().unwrap().to_owned();
        let a = std::thread::spawn(move || sil(&["--seed", "1", "--record", &record_s, "+lincov"]));
        let b = std::thread::spawn(|| sil(&["--seed", "2"]));
        let mut cmds1 = Vec::new();
        let r1 = run_dispersed_observed(&s, 1, 0, &mut |_| {}, &mut |_, c| cmds1.push(*c)).unwrap();
        let r2 = run_dispersed(&s, 2, 0, &mut |_| {}).unwrap();
        let (a, b) = (a.join().unwrap(), b.join().unwrap());
        for (_, v) in [&a, &b] {
            println!(
                "seed {}: {:.2} s wall for {:.1} s flight ({:.0}x), IPC round trip median {} us p99 {} us",
                v["seed"],
                v["wall_s"].as_f64().unwrap(),
                v["flight_s"].as_f64().unwrap(),
                v["speedup"].as_f64().unwrap(),
                v["ipc_round_trip"]["median_us"],
                v["ipc_round_trip"]["p99_us"]
            );
        }
        TwoRuns { record, a, b, cmds1, r1, r2 }
    })
}

impl TwoRuns {
    /// Each SIL run with its exit code and the in-process run of its seed.
    fn each(&self) -> [(i32, &Value, &harness::run::RunResult); 2] {
        [(self.a.0, &self.a.1, &self.r1), (self.b.0, &self.b.1, &self.r2)]
    }
}

/// Two SIL runs at once do not interfere: each has its own domain.
#[test]
fn two_sil_runs_at_once_have_their_own_domains() {
    let t = two_runs();
    assert_ne!(t.a.1["domain"], t.b.1["domain"], "two runs shared a domain");
}

/// The truth topic is read by the checker and the recorder, never by the host.
#[test]
fn the_truth_topic_is_read_by_the_checker_and_the_recorder_only() {
    let t = two_runs();
    assert_eq!(t.a.1["truth_readers"], serde_json::json!(["checker", "recorder"]));
    assert_eq!(t.b.1["truth_readers"], serde_json::json!(["checker"]));
}

/// A SIL run lands and reproduces the in-process run of the same seed bit for bit: summary,
/// every command (their digest), final truth, frames.
#[test]
fn sil_runs_land_bit_identical_to_in_process() {
    for (code, v, r) in two_runs().each() {
        assert_eq!(code, 0, "{v}");
        assert_eq!(v["end"], "touchdown");
        let mut summary: RunSummary = serde_json::from_value(v["summary"].clone()).unwrap();
        assert!(summary.landed);
        // JSON objects are unordered: the counters come back keyed by sensor, in key order.
        let mut want = r.summary.clone();
        want.counters.sort_by(|a, b| a.0.cmp(&b.0));
        summary.counters.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(summary, want, "SIL and in-process summaries differ");
        assert_eq!(v["commands_digest"].as_str().unwrap(), format!("{:016x}", r.commands_digest));
        let bits: Vec<u64> = serde_json::from_value(v["final_truth_bits"].clone()).unwrap();
        assert_eq!(bits, truth_bits(&r.final_truth), "final truth differs");
        assert_eq!(v["frames_checked"].as_u64().unwrap(), r.frames);
    }
}

/// The baseline filter is consistent: the live check passes, against the filter's own 3σ and
/// (seed 1) against the envelope LinCov computed before the flight.
#[test]
fn the_live_check_passes_on_the_baseline() {
    for (_, v, _) in two_runs().each() {
        assert_eq!(v["check"]["pass"], true, "{}", v["check"]);
        if v["seed"] == 1 {
            assert_eq!(v["check"]["lincov"]["pass"], true, "{}", v["check"]);
        } else {
            assert!(v["check"]["lincov"].is_null());
        }
    }
}

/// No frame of a SIL run is out of sequence or refused, and every frame's IPC round trip is
/// measured.
#[test]
fn sil_runs_lose_and_refuse_no_frame() {
    for (_, v, r) in two_runs().each() {
        assert_eq!(v["plant"]["out_of_sequence"], 0);
        assert_eq!(v["fsw"]["frames_refused"], 0);
        assert!(v["ipc_round_trip"]["samples"].as_u64().unwrap() == r.frames);
    }
}

/// The recorder takes every frame and closes a complete file that the `mcap` crate's own reader
/// decodes: every channel, schema and message (`check_recording`).
#[test]
fn the_recording_is_complete_and_decodes_with_the_mcap_reader() {
    let t = two_runs();
    assert_eq!(t.a.1["recorder"]["frames"].as_u64().unwrap(), t.r1.frames);
    assert_eq!(t.a.1["recorder"]["incomplete"], 0);
    check_recording(&decode_recording(&t.record), t.r1.frames);
}

/// Every recorded command equals the in-process command of that frame, bit for bit, in order.
#[test]
fn the_recording_holds_every_command_bit_identical_to_in_process() {
    let t = two_runs();
    // The commands kept in process are the ones the in-process run digested.
    assert_eq!(t.cmds1.iter().fold(DIGEST_START, digest_command), t.r1.commands_digest);
    let d = decode_recording(&t.record);
    assert_eq!(d.commands.len(), t.cmds1.len());
    for ((k, c), want) in d.commands.iter().zip(&t.cmds1) {
        assert_eq!(cmd_bits(c), cmd_bits(want), "command of frame {k}");
    }
    assert!(d.commands.iter().enumerate().all(|(i, (k, _))| *k as usize == i), "commands out of order");
}

/// `lander replay` reproduces every recorded command.
#[test]
fn replay_reproduces_every_recorded_command() {
    let t = two_runs();
    let (code, out) = lander(&["replay", t.record.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{out}");
    let rp: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rp["commands"].as_u64().unwrap() as usize, t.cmds1.len());
    assert_eq!(rp["identical"], rp["commands"]);
    assert!(rp["first_mismatch"].is_null());
    assert_eq!(rp["commands_digest"].as_str().unwrap(), format!("{:016x}", t.r1.commands_digest));
}

/// `lander report` reads the recording whole and plots its curves.
#[test]
fn report_reads_the_recording_and_plots_its_curves() {
    let t = two_runs();
    let plots = tmp("plots");
    let (code, out) = lander(&["report", t.record.to_str().unwrap(), "--plots", plots.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0);
    let rr: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rr["complete"], true);
    assert_eq!(rr["verdict"]["status"], "complete");
    assert_eq!(rr["summary"]["landed"], true);
    assert_eq!(rr["messages"]["/sil/sensor_frame"].as_u64().unwrap() as usize, t.cmds1.len());
    for f in ["nav_error_position_up.svg", "nav_error_attitude_z.svg", "delta_v.svg", "thrust.svg"] {
        let text = std::fs::read_to_string(plots.join(f)).unwrap();
        assert!(text.contains("<svg") && text.contains("polyline"), "{f} has no curve");
    }
}

#[test]
fn an_envelope_that_is_too_tight_fails_the_check_and_the_exit_code() {
    // A LinCov-shaped envelope of 1 mm, 1 mm/s, 1 µrad: every frame of a real run is outside it.
    let env = tmp("tight.json");
    let grid: Vec<f64> = (0..=40).map(|i| f64::from(i) * 10.0).collect();
    let n = grid.len();
    let e = sil::check::Envelope {
        source: "too tight".into(),
        t_s: grid,
        pos_3sigma_lvlh_m: vec![[1e-3; 3]; n],
        vel_3sigma_lvlh_m_s: vec![[1e-3; 3]; n],
        att_3sigma_body_rad: vec![[1e-6; 3]; n],
    };
    std::fs::write(&env, serde_json::to_string(&e).unwrap()).unwrap();
    // 25 000 frames = 500 s: the envelope's grid ends at 400 s, so 5 000 frames are off the grid.
    let (code, v) = sil(&["--seed", "3", "--frames", "25000", "--envelope", env.to_str().unwrap()]);
    assert_eq!(code, 1, "{v}");
    assert_eq!(v["check"]["filter"]["pass"], true);
    let l = &v["check"]["lincov"];
    assert_eq!(l["pass"], false);
    assert_eq!(l["envelope"], "too tight");
    assert_eq!(l["frames_checked"], 20001);
    assert_eq!(v["check"]["lincov_frames_off_grid"], 4999);
    assert!(l["min_fraction_inside"].as_f64().unwrap() < 0.01, "{l}");
}

/// Seed 4, recorded, the plant killed when the checker has seen frame 3000.
fn plant_killed() -> &'static (PathBuf, i32, Value) {
    static RUN: OnceLock<(PathBuf, i32, Value)> = OnceLock::new();
    RUN.get_or_init(|| {
        let record = tmp("kill-plant.mcap");
        let (code, v) = sil(&[
            "--seed",
            "4",
            "--frames",
            "40000",
            "--fault",
            "kill-plant@3000",
            "--record",
            record.to_str().unwrap(),
        ]);
        (record, code, v)
    })
}

/// The host's every wait is bounded (100 ms, then it asks iceoryx2 about the plant's node): it
/// notices the dead plant by itself and exits, instead of waiting for frames that never come (the
/// test's watchdog would stop a host that hung). How long it took is printed, not bounded.
#[test]
fn killing_the_plant_is_noticed_by_the_host_which_exits() {
    let (_, code, v) = plant_killed();
    assert_eq!(*code, 2, "{v}");
    assert!(v["end"].is_null() && v["summary"].is_null());
    let plant = process(v, "plant");
    assert_eq!(plant["signal"], 9);
    assert_eq!(plant["killed_by_fault"], true);
    // The host exits by itself (code 3: plant lost).
    let fsw = process(v, "fsw");
    assert_eq!(fsw["exit_code"], 3, "{fsw}");
    let after = v["fsw"]["plant_lost_after_ms"].as_f64().expect("the host reports when it noticed");
    eprintln!("host noticed after {after} ms");
    assert!(v["fsw"]["end"].as_str().unwrap().contains("plant process died"));
}

/// When the plant is killed the recorder closes the file; it is complete and ends where the run
/// stopped. The kill came when the checker had seen frame 3000; the plant is never more than a
/// window ahead of any consumer, so the recorder had taken at least 3000 - WINDOW frames, and at
/// most what the plant had flown, 3000 + WINDOW.
#[test]
fn killing_the_plant_leaves_a_complete_recording_ending_where_the_run_stopped() {
    let (record, _, v) = plant_killed();
    assert_eq!(process(v, "recorder")["exit_code"], 3);
    let d = decode_recording(record);
    let n = d.counts[rec::SENSOR_FRAME.topic];
    let w = sil::WINDOW;
    eprintln!("{n} frames recorded");
    assert!((3000 - w..=3000 + w).contains(&n), "{n} frames recorded");
    assert_eq!(d.counts[rec::ACTUATOR_CMD.topic], n);
    assert_eq!(d.json["/sil/summary"][0]["end"], "plant_lost");
}

#[test]
fn killing_the_host_is_noticed_by_the_plant_which_ends_the_run() {
    let (code, v) = sil(&["--seed", "5", "--frames", "40000", "--fault", "kill-fsw@3000"]);
    assert_eq!(code, 2, "{v}");
    assert_eq!(v["end"], "fsw_lost");
    assert_eq!(process(&v, "fsw")["signal"], 9);
    assert_eq!(process(&v, "plant")["exit_code"], 3);
    let after = v["plant"]["fsw_lost_after_ms"].as_f64().expect("the plant reports when it noticed");
    eprintln!("plant noticed after {after} ms");
    assert!(v["plant"]["frames"].as_u64().unwrap() < 3000 + sil::WINDOW + 1);
}

/// Seed 6, 30,000 frames, recorded, the recorder killed at frame 20,000.
const RECORDER_KILLED_FRAMES: u64 = 30000;

fn recorder_killed() -> &'static (PathBuf, i32, Value) {
    static RUN: OnceLock<(PathBuf, i32, Value)> = OnceLock::new();
    RUN.get_or_init(|| {
        let record = tmp("kill-recorder.mcap");
        let (code, v) = sil(&[
            "--seed",
            "6",
            "--frames",
            &RECORDER_KILLED_FRAMES.to_string(),
            "--fault",
            "kill-recorder@20000",
            "--record",
            record.to_str().unwrap(),
        ]);
        (record, code, v)
    })
}

/// Killing the recorder leaves the run going: it completes; only the recorder failed.
#[test]
fn killing_the_recorder_leaves_the_run_going() {
    let (_, code, v) = recorder_killed();
    assert_eq!(*code, 3, "{v}");
    assert_eq!(v["end"], "frame_limit");
    assert_eq!(v["plant"]["frames"], RECORDER_KILLED_FRAMES);
    assert_eq!(v["frames_checked"], RECORDER_KILLED_FRAMES);
    assert_eq!(v["plant"]["consumers_lost"], serde_json::json!(["recorder"]));
    assert_eq!(process(v, "recorder")["signal"], 9);
    assert_eq!(process(v, "plant")["exit_code"], 0);
    assert_eq!(process(v, "fsw")["exit_code"], 0);
}

/// The sensor frames a killed recorder's file holds (read with the mcap crate's IgnoreEndMagic up
/// to the first damaged record: there is no footer), in order, and the file's bytes.
fn frames_readable_after_the_recorders_kill() -> (Vec<u32>, Vec<u8>) {
    let bytes = std::fs::read(&recorder_killed().0).unwrap();
    let mut seqs = Vec::new();
    let opts = enumset::enum_set!(mcap::read::Options::IgnoreEndMagic);
    for m in mcap::MessageStream::new_with_options(&bytes, opts).unwrap() {
        let Ok(m) = m else { break };
        if m.channel.topic == rec::SENSOR_FRAME.topic {
            rec::proto::decode_sensor_frame(&m.data).unwrap();
            seqs.push(m.sequence);
        }
    }
    (seqs, bytes)
}

/// A killed recorder leaves no footer, and the file readable: frames 0..n, none missing, and at
/// least what was flushed before the kill. The recorder flushes every 250 ms and took frames
/// 0..20,000 before it was killed: at least 400 s of flight, which at the slowest SIL speed yet
/// seen (230 times real time) is over 1.7 s of wall time, several flushes; a hundred frames is
/// far below the least a readable file can hold.
#[test]
fn killing_the_recorder_leaves_the_recording_readable() {
    let (seqs, bytes) = frames_readable_after_the_recorders_kill();
    assert!(mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none());
    eprintln!("{} frames readable", seqs.len());
    assert!(seqs.len() > 100, "{} frames readable", seqs.len());
    assert!(seqs.iter().enumerate().all(|(i, k)| *k as usize == i), "recorded frames not contiguous");
    assert!(seqs.len() <= 20000 + sil::WINDOW as usize);
}

/// The reader behind `lander report` and `lander replay` finds a killed recorder's file
/// incomplete (not corrupt), with its scenario and the frames the mcap crate reads.
#[test]
fn the_verifying_reader_agrees_on_a_killed_recorders_file() {
    let (seqs, bytes) = frames_readable_after_the_recorders_kill();
    let rb = rec::read_verified(&bytes);
    assert!(matches!(rb.verdict, rec::Verdict::Incomplete { .. }), "{}", rb.verdict);
    assert!(rb.scenario_toml.is_some());
    assert_eq!(rb.messages.iter().filter(|m| m.topic == rec::SENSOR_FRAME.topic).count(), seqs.len());
}

/// `lander report` and `lander replay` review a killed recorder's file up to its last complete
/// record, every command reproduced, and exit 3: incomplete.
#[test]
fn report_and_replay_of_a_killed_recorders_file_exit_3() {
    let (seqs, _) = frames_readable_after_the_recorders_kill();
    let file = recorder_killed().0.to_str().unwrap();
    let (code, out) = lander(&["report", file, "--json"]);
    assert_eq!(code, 3, "{out}");
    let rr: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rr["complete"], false);
    assert_eq!(rr["verdict"]["status"], "incomplete");
    assert_eq!(rr["messages"][rec::SENSOR_FRAME.topic].as_u64().unwrap() as usize, seqs.len());
    let (code, out) = lander(&["replay", file, "--json"]);
    assert_eq!(code, 3, "{out}");
    let rp: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rp["identical"], rp["commands"]);
    assert_eq!(rp["recording_complete"], false);
}

/// `lander recover` rewrites a killed recorder's file as one the mcap crate's indexed (summary)
/// reader opens, which it could not before: every message the verifying reader proved in the
/// killed file, in the same order; `lander replay` reproduces every command of it.
#[test]
fn a_killed_recorders_file_recovers_to_an_indexed_file() {
    let (seqs, bytes) = frames_readable_after_the_recorders_kill();
    let out = tmp("kill-recorder-recovered.mcap");
    let _ = std::fs::remove_file(&out);
    let (code, text) = lander(&["recover", recorder_killed().0.to_str().unwrap(), out.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{text}");
    let r: Value = serde_json::from_str(&text).unwrap();
    let recovered = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&recovered).unwrap().expect("a recovered file has a summary");
    let indexed: Vec<_> = summary
        .chunk_indexes
        .iter()
        .flat_map(|ci| summary.stream_chunk(&recovered, ci).unwrap().map(|m| m.unwrap()))
        .collect();
    let proven = rec::read_verified(&bytes).messages;
    assert_eq!(indexed.len(), proven.len());
    assert_eq!(r["messages"].as_u64().unwrap() as usize, proven.len());
    for (m, p) in indexed.iter().zip(&proven) {
        assert!(
            m.channel.topic == p.topic && m.sequence == p.sequence && m.log_time == p.log_time && *m.data == p.data[..]
        );
    }
    let frames = indexed.iter().filter(|m| m.channel.topic == rec::SENSOR_FRAME.topic).count();
    assert_eq!(frames, seqs.len());
    let (code, text) = lander(&["replay", out.to_str().unwrap(), "--json"]);
    assert_eq!(code, 3, "{text}");
    let rp: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(rp["identical"], rp["commands"]);
    // The recorder writes each frame's command after its sensor frame: the last chunk the killed
    // writer completed may end between the two.
    let commands = rp["commands"].as_u64().unwrap() as usize;
    assert!(commands == frames || commands + 1 == frames, "{commands} commands, {frames} frames");
}

#[test]
fn a_non_finite_sensor_value_is_counted_by_the_partition_exactly_as_in_process() {
    let frames = 8000u64;
    let (code, v) = sil(&["--seed", "7", "--frames", &frames.to_string(), "--fault", "nonfinite-frame@2000"]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["summary"]["counters"]["imu"]["rejected_invalid"], 1);
    // The in-process loop with the same NaN injected issues the same first 8000 commands.
    let s = sim::scenario::baseline();
    let mut digest = DIGEST_START;
    let mut n = 0u64;
    let mut k = 0u64;
    let _ = run_dispersed_observed(
        &s,
        7,
        0,
        &mut |f| {
            if k == 2000 {
                f.imu.value.delta_v_body_m_s[0] = f64::NAN;
            }
            k += 1;
        },
        &mut |_, c| {
            if n < frames {
                digest = digest_command(digest, c);
            }
            n += 1;
        },
    )
    .unwrap();
    assert_eq!(v["commands_digest"].as_str().unwrap(), format!("{digest:016x}"));
}

/// Seed 8, 8000 frames, recorded: frame 1000 malformed, the command of frame 3000 made
/// non-finite by the host after the partition computed it.
fn data_faults() -> &'static (PathBuf, i32, Value) {
    static RUN: OnceLock<(PathBuf, i32, Value)> = OnceLock::new();
    RUN.get_or_init(|| {
        let record = tmp("data-faults.mcap");
        let (code, v) = sil(&[
            "--seed",
            "8",
            "--frames",
            "8000",
            "--fault",
            "malformed-frame@1000",
            "--fault",
            "nonfinite-cmd@3000",
            "--record",
            record.to_str().unwrap(),
        ]);
        (record, code, v)
    })
}

/// The host refuses a malformed frame and holds its command; the partition sees one frame
/// missing; the recorder counts the malformed frame and records the hold.
#[test]
fn a_malformed_frame_is_refused_held_and_counted() {
    let (record, code, v) = data_faults();
    assert_eq!(*code, 0, "{v}");
    assert_eq!(v["fsw"]["frames_refused"], 1);
    assert_eq!(v["fsw"]["frames_stepped"], 7999);
    assert_eq!(v["summary"]["frame_health"]["frames_missed"], 1, "frames missed");
    assert_eq!(v["recorder"]["frames_malformed"], 1);
    let d = decode_recording(record);
    assert_eq!(d.counts[rec::SENSOR_FRAME.topic], 7999);
    assert_eq!(d.counts[rec::HELD.topic], 1);
    assert_eq!(d.json[rec::HELD.topic][0]["frame"], 1000);
}

/// The plant refuses a non-finite command and holds the previous one.
#[test]
fn a_non_finite_command_is_refused_by_the_plant() {
    let (_, code, v) = data_faults();
    assert_eq!(*code, 0, "{v}");
    assert_eq!(v["plant"]["commands_refused"], 1);
}

/// Both refusals are logged in the recording.
#[test]
fn the_refused_frame_and_command_are_logged() {
    let d = decode_recording(&data_faults().0);
    let logs: Vec<&str> = d.json["/log"].iter().map(|l| l["message"].as_str().unwrap()).collect();
    assert!(logs.iter().any(|l| l.contains("malformed sensor frame refused")), "{logs:?}");
    assert!(logs.iter().any(|l| l.contains("command not finite")), "{logs:?}");
}

/// Replay holds at the refused frame, and finds the command the host corrupted after the
/// partition computed it: exactly frame 3000 differs.
#[test]
fn replay_holds_at_a_refused_frame_and_finds_the_corrupted_command() {
    let (code, out) = lander(&["replay", data_faults().0.to_str().unwrap(), "--json"]);
    assert_ne!(code, 0);
    let rp: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rp["held"], 1);
    assert_eq!(rp["first_mismatch"], 3000);
    assert_eq!(rp["identical"], 7999);
}

/// Paced, the plant publishes no frame before its wall-clock time (the run's start plus k frames
/// of 20 ms); unpaced, it runs ahead of the clock. Neither depends on how fast the machine is:
/// the paced plant sleeps until each frame's time, and an unpaced one publishes frame 1 as soon
/// as frame 0 is answered, long before 20 ms have passed.
#[test]
fn realtime_paces_the_plant_to_the_wall_clock() {
    let (code, v) = sil(&["--seed", "9", "--frames", "100", "--realtime"]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["plant"]["frames"].as_u64(), Some(100));
    assert_eq!(v["plant"]["frames_before_due"].as_u64(), Some(0), "a paced frame went out early");
    let (code, fast) = sil(&["--seed", "9", "--frames", "100"]);
    assert_eq!(code, 0, "{fast}");
    assert!(fast["plant"]["frames_before_due"].as_u64().unwrap() > 0, "the unpaced plant waited for the clock");
}

#[test]
fn stale_resources_of_a_dead_run_are_removed_by_the_next_run() {
    // A host started by hand in a domain whose owner pid (4000000000) cannot exist, then killed:
    // its node and shared memory are left behind.
    let _exclusive = STALE.write().unwrap_or_else(|e| e.into_inner());
    let domain = sil::Domain::named("ldr4000000000s0n1_").unwrap();
    let _ = std::fs::remove_dir_all(domain.root());
    let mut host = Command::new(env!("CARGO_BIN_EXE_lander-fsw"))
        .args(["--domain", domain.name()])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(host.stdout.take().unwrap()), &mut line).unwrap();
    assert_eq!(line.trim(), "ready");
    host.kill().unwrap();
    host.wait().unwrap();
    let cfg = domain.config().unwrap();
    assert_eq!(sil::liveness(&cfg, "fsw"), sil::Liveness::Dead);
    let shm_of = |prefix: &str| {
        std::fs::read_dir("/dev/shm")
            .map(|d| d.flatten().filter(|e| e.file_name().to_string_lossy().starts_with(prefix)).count())
            .unwrap_or(0)
    };
    assert!(shm_of(domain.name()) > 0, "the killed host left no shared memory to clean up");
    let (code, _) = sil_unlocked(&["--seed", "10", "--frames", "10"]);
    assert_eq!(code, 0);
    assert!(!domain.root().exists(), "stale domain directory still there");
    assert_eq!(shm_of(domain.name()), 0, "stale shared memory still there");
}

/// SIL judges a run as `lander run` does: a contact far outside the limits (every gate at 1)
/// exits with the verdict's code, and the summary names the limits.
#[test]
fn sil_exits_with_the_verdict_of_a_run_outside_the_contact_limits() {
    let base = sim::scenario::preset_text("baseline").unwrap().to_owned();
    let text = ["gate_star_tracker = 21.11", "gate_altimeter = 15.13", "gate_trn = 40.0", "gate_velocimeter = 21.11"]
        .iter()
        .fold(base, |t, g| t.replacen(g, &format!("{} = 1.0", g.split(' ').next().unwrap()), 1));
    let dir = std::env::temp_dir().join(format!("lander-sil-verdict-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gates-1.toml");
    std::fs::write(&path, text).unwrap();
    let (code, v) = sil(&["--seed", "1", "--scenario", path.to_str().unwrap()]);
    assert_eq!(code, 10, "{v}");
    let failures = v["summary"]["verdict"]["failures"].as_array().unwrap();
    assert!(failures.iter().any(|f| f["limit"] == "verdict.max_miss_m"), "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The future-dated frame of issue 22 in SIL: frame 100,000 (2,000 s, in the coast) dated
/// 1,000 s ahead of its index. The host checks the frame's time against its index, refuses it
/// and holds its last command; the partition bridges the one missing frame; the run lands within
/// its verdict, 2 cm from where it lands without the fault.
#[test]
fn a_frame_from_the_future_costs_one_frame() {
    let (code, v) = sil(&["--seed", "1", "--fault", "future-frame@100000"]);
    assert_eq!(code, 0, "{v}");
    assert_eq!(v["plant"]["faults"][0], "future-frame@100000", "the plant was given the fault");
    assert_eq!(v["fsw"]["frames_refused"], 1);
    assert_eq!(v["summary"]["frame_health"]["frames_missed"], 1, "one frame bridged");
    assert_eq!(v["summary"]["time_resyncs"], 0);
    assert_eq!(v["summary"]["verdict"]["pass"], true);
    // Against the in-process run without the fault: one frame of IMU coasting in the coast moves
    // the touchdown by centimetres (0.1 m bound: a tenth of the run-to-run miss spread's
    // smallest scale, far above the 2 cm measured).
    let clean = run_dispersed(&sim::scenario::baseline(), 1, 0, &mut |_| {}).unwrap().summary;
    let miss = v["summary"]["touchdown_miss_m"].as_f64().unwrap();
    assert!((miss - clean.touchdown_miss_m).abs() < 0.1, "{miss} vs {}", clean.touchdown_miss_m);
}
