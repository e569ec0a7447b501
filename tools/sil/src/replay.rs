//! Review of a recording: `lander replay` (the flight software again on the recorded sensor
//! frames, every command checked bit for bit) and `lander report` (summary and plots). Both read
//! the file with [`rec::read_verified`]: a corrupt file is an error (the file, the byte range, what
//! failed); an incomplete one is reviewed up to its last complete record and says so in its
//! verdict.

use super::recording::{self as rec, ReadBack, Verdict, read_verified};
use anyhow::{Context, Result, bail};
use harness::flight_software;
use harness::run::{DIGEST_START, digest_command};
use interfaces::msgs::{ActuatorCmd, SensorFrame};
use report::plots::{Series, line_plot};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Reads and proves a recording file: complete or incomplete, or an error naming the file, the
/// damaged byte range and what failed.
pub fn read_file(path: &Path) -> Result<ReadBack> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let rb = read_verified(&bytes);
    if rb.verdict.is_corrupt() {
        bail!("{}: {}", path.display(), rb.verdict);
    }
    Ok(rb)
}

/// The scenario a recording was made with.
pub fn scenario_of(rb: &ReadBack) -> Result<interfaces::scenario::Scenario> {
    let Some(toml) = &rb.scenario_toml else { bail!("the recording has no {} attachment", rec::SCENARIO_ATTACHMENT) };
    Ok(sim::scenario::parse(rec::SCENARIO_ATTACHMENT, toml)?)
}

/// What a replay found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayReport {
    /// Commands in the recording.
    pub commands: u64,
    /// Commands reproduced bit for bit.
    pub identical: u64,
    /// Frames the host had refused (no recorded sensor frame; the held command is expected).
    pub held: u64,
    /// The first frame whose command differed, if any.
    pub first_mismatch: Option<u64>,
    /// Digest of the replayed commands (`harness::run::digest_command`), hex.
    pub commands_digest: String,
    /// Whether the recording was complete (and valid).
    pub recording_complete: bool,
    /// The reader's verdict on the recording (complete or incomplete: a corrupt one is an error).
    pub verdict: Verdict,
}

fn same(a: &ActuatorCmd, b: &ActuatorCmd) -> bool {
    digest_command(DIGEST_START, a) == digest_command(DIGEST_START, b)
        && a.time == b.time
        && a.phase == b.phase
        && a.thrust_accel_body_m_s2.iter().zip(&b.thrust_accel_body_m_s2).all(|(x, y)| x.to_bits() == y.to_bits())
        && a.torque_body_n_m.iter().zip(&b.torque_body_n_m).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Foxglove's log levels by name (`debug`, `info`, `warning`, `error`, `fatal`; another number as
/// `level_N`).
fn log_levels_by_name<S: serde::Serializer>(m: &BTreeMap<u8, u64>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let names = ["unknown", "debug", "info", "warning", "error", "fatal"];
    let mut out = s.serialize_map(Some(m.len()))?;
    for (level, n) in m {
        match names.get(usize::from(*level)) {
            Some(name) => out.serialize_entry(name, n)?,
            None => out.serialize_entry(&format!("level_{level}"), n)?,
        }
    }
    out.end()
}

/// Runs the flight software on the recorded sensor frames and compares every command.
pub fn replay(path: &Path) -> Result<ReplayReport> {
    let rb = read_file(path)?;
    let s = scenario_of(&rb)?;
    let mut frames: BTreeMap<u32, SensorFrame> = BTreeMap::new();
    let mut cmds: Vec<(u32, ActuatorCmd)> = Vec::new();
    let mut held_marked = BTreeSet::new();
    for m in &rb.messages {
        if m.topic == rec::SENSOR_FRAME.topic {
            frames.insert(
                m.sequence,
                rec::proto::decode_sensor_frame(&m.data).context("decoding a recorded sensor frame")?,
            );
        } else if m.topic == rec::ACTUATOR_CMD.topic {
            cmds.push((m.sequence, rec::proto::decode_actuator_cmd(&m.data).context("decoding a recorded command")?));
        } else if m.topic == rec::HELD.topic {
            held_marked.insert(m.sequence);
        }
    }
    cmds.sort_by_key(|(k, _)| *k);
    let mut fsw = flight_software(&s)?;
    let mut out = ReplayReport {
        commands: cmds.len() as u64,
        identical: 0,
        held: 0,
        first_mismatch: None,
        commands_digest: String::new(),
        recording_complete: rb.complete(),
        verdict: rb.verdict.clone(),
    };
    let mut digest = DIGEST_START;
    let mut last: Option<ActuatorCmd> = None;
    for (k, recorded) in &cmds {
        let expected = match frames.get(k) {
            Some(sf) => Some(fsw.step(sf).cmd),
            None => {
                // The host refused this frame and repeated its previous command.
                out.held += 1;
                if !held_marked.contains(k) {
                    eprintln!("frame {k}: no sensor frame and no held marker in the recording");
                }
                last
            }
        };
        match expected {
            Some(c) if same(&c, recorded) => out.identical += 1,
            _ => {
                if out.first_mismatch.is_none() {
                    out.first_mismatch = Some(u64::from(*k));
                }
            }
        }
        if let Some(c) = expected {
            digest = digest_command(digest, &c);
            last = Some(c);
        }
    }
    out.commands_digest = format!("{digest:016x}");
    Ok(out)
}

/// What `lander report` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingReport {
    /// The file.
    pub path: String,
    /// Run metadata (seed, run, scenario, ...).
    pub metadata: BTreeMap<String, String>,
    /// Whether the file is complete and valid.
    pub complete: bool,
    /// Why reading stopped, for an incomplete file.
    pub truncated: Option<String>,
    /// The reader's verdict (complete or incomplete: a corrupt file is an error), with the byte
    /// range after the last complete record of an incomplete one.
    pub verdict: Verdict,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// Log messages per level (2 info, 3 warning, 4 error).
    #[serde(serialize_with = "log_levels_by_name")]
    pub log_levels: BTreeMap<u8, u64>,
    /// The first log messages of warning level or above (at most 20).
    pub first_warnings: Vec<String>,
    /// The run summary written at the end (absent in an incomplete recording).
    pub summary: Option<Value>,
    /// Plots written.
    pub plots: Vec<String>,
}

fn json_of(m: &rec::Message) -> Option<Value> {
    serde_json::from_slice(&m.data).ok()
}

fn num(v: &Value, path: &[&str]) -> Option<f64> {
    let mut x = v;
    for p in path {
        x = x.get(p)?;
    }
    x.as_f64()
}

/// Summarizes a recording and, with `plots`, writes SVG figures there.
pub fn report(path: &Path, plots: Option<&Path>) -> Result<RecordingReport> {
    let rb = read_file(path)?;
    let mut out = RecordingReport {
        path: path.display().to_string(),
        metadata: rb.metadata.clone(),
        complete: rb.complete(),
        truncated: match &rb.verdict {
            Verdict::Incomplete { what, .. } => Some(what.clone()),
            _ => None,
        },
        verdict: rb.verdict.clone(),
        messages: BTreeMap::new(),
        log_levels: BTreeMap::new(),
        first_warnings: Vec::new(),
        summary: None,
        plots: Vec::new(),
    };
    for c in rec::channels() {
        out.messages.insert(c.topic.to_owned(), 0);
    }
    let epoch_ns = scenario_of(&rb).map_or(0, |s| s.time.epoch_utc.unix_ns());
    for m in &rb.messages {
        *out.messages.entry(m.topic.clone()).or_insert(0) += 1;
        if m.topic == rec::LOG.topic
            && let Ok(v) = <foxglove::messages::Log as prost::Message>::decode(m.data.as_slice())
        {
            let level = u8::try_from(v.level).unwrap_or(0);
            *out.log_levels.entry(level).or_insert(0) += 1;
            if level >= 3 && out.first_warnings.len() < 20 {
                let t = rec::flight_ns(m.log_time, epoch_ns) as f64 * 1e-9;
                out.first_warnings.push(format!("t = {t:.2} s: {}", v.message));
            }
        }
        if m.topic == rec::SUMMARY.topic {
            out.summary = json_of(m);
        }
    }
    if let Some(dir) = plots {
        out.plots = write_plots(&rb, dir)?.iter().map(|p| p.display().to_string()).collect();
    }
    Ok(out)
}

/// Every figure of `rb` as SVG and as PNG.
fn write_plots(rb: &ReadBack, dir: &Path) -> Result<Vec<PathBuf>> {
    report::plots::svg_and_png(|ext| write_plots_as(rb, dir, ext))
}

fn write_plots_as(rb: &ReadBack, dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let nav: Vec<Value> = rb.messages.iter().filter(|m| m.topic == rec::NAV_ERROR.topic).filter_map(json_of).collect();
    let mut written = Vec::new();
    let groups = [
        ("pos_m", "position", "m", ["downrange", "crossrange", "up"]),
        ("vel_m_s", "velocity", "m/s", ["downrange", "crossrange", "up"]),
        ("att_arcsec", "attitude", "arcsec", ["x", "y", "z"]),
    ];
    use report::plots::palette::{BLUE, GREEN, VERMILLION};
    for (key, what, unit, axes) in groups {
        for axis in axes {
            let series_of = |field: &str| -> Vec<(f64, f64)> {
                nav.iter()
                    .filter_map(|v| Some((num(v, &["t_s"])?, num(v, &[field, key, axis])?)))
                    .filter(|(_, y)| y.is_finite())
                    .collect()
            };
            // The error first, LinCov's bounds solid, the filter's own dashed over them: where the
            // two coincide (a consistent filter) both stay visible.
            let mut series =
                vec![Series {
                    name: "truth − estimate", points: series_of("error"), color: VERMILLION, dashed: false
                }];
            let lp = series_of("lincov_plus_3sigma");
            if !lp.is_empty() {
                series.push(Series { name: "LinCov ±3σ", points: lp, color: GREEN, dashed: false });
                series.push(Series { name: "", points: series_of("lincov_minus_3sigma"), color: GREEN, dashed: false });
            }
            series.push(Series {
                name: "filter ±3σ",
                points: series_of("filter_plus_3sigma"),
                color: BLUE,
                dashed: true,
            });
            series.push(Series { name: "", points: series_of("filter_minus_3sigma"), color: BLUE, dashed: true });
            if series[0].points.is_empty() {
                continue;
            }
            let p = dir.join(format!("nav_error_{what}_{axis}.{ext}"));
            line_plot(
                &p,
                &format!("Navigation error, {what} {axis}"),
                "flight time [s]",
                &format!("{what} error, {axis} [{unit}]"),
                &series,
                &[],
            )?;
            written.push(p);
        }
    }
    let pick = |topic: &str, field: &str| -> Vec<(f64, f64)> {
        rb.messages
            .iter()
            .filter(|m| m.topic == topic)
            .filter_map(json_of)
            .filter_map(|v| Some((num(&v, &["t_s"])?, num(&v, &[field])?)))
            .collect()
    };
    let dv = [
        Series { name: "true", points: pick(rec::DV.topic, "true_m_s"), color: VERMILLION, dashed: false },
        Series { name: "estimated", points: pick(rec::DV.topic, "estimate_m_s"), color: BLUE, dashed: true },
    ];
    if !dv[0].points.is_empty() {
        let p = dir.join(format!("delta_v.{ext}"));
        line_plot(&p, "ΔV spent", "flight time [s]", "ΔV [m/s]", &dv, &[])?;
        written.push(p);
    }
    let th = [
        Series { name: "true", points: pick(rec::THRUST.topic, "true_m_s2"), color: VERMILLION, dashed: false },
        Series { name: "commanded", points: pick(rec::THRUST.topic, "commanded_m_s2"), color: BLUE, dashed: true },
    ];
    if !th[0].points.is_empty() {
        let p = dir.join(format!("thrust.{ext}"));
        line_plot(&p, "Thrust acceleration", "flight time [s]", "thrust acceleration [m/s²]", &th, &[])?;
        written.push(p);
    }
    Ok(written)
}

/// A recording report as text.
pub fn report_text(r: &RecordingReport) -> String {
    let mut out = match &r.verdict {
        Verdict::Incomplete { start, end, what } => format!(
            "recording {}: INCOMPLETE: read up to the last complete record, byte {start} of {end} ({what})\n",
            r.path
        ),
        v => format!("recording {}: {v}\n", r.path),
    };
    for (k, v) in &r.metadata {
        out.push_str(&format!("  {k}: {v}\n"));
    }
    out.push_str("messages per channel:\n");
    for (k, v) in &r.messages {
        out.push_str(&format!("  {k:<28} {v:>8}\n"));
    }
    out.push_str(&format!("log: {:?} (level: count)\n", r.log_levels));
    for w in &r.first_warnings {
        out.push_str(&format!("  {w}\n"));
    }
    match &r.summary {
        Some(s) => {
            out.push_str(&format!(
                "end: {}; landed: {}\n",
                s.get("end").and_then(Value::as_str).unwrap_or("?"),
                s.get("landed").and_then(Value::as_bool).unwrap_or(false)
            ));
            if let Some(c) =
                s.get("check").and_then(|c| serde_json::from_value::<super::check::CheckSummary>(c.clone()).ok())
            {
                out.push_str(&super::check::summary_text(&c));
            }
        }
        None => out.push_str("no summary (the recorder did not finish)\n"),
    }
    for p in &r.plots {
        out.push_str(&format!("wrote {p}\n"));
    }
    out
}
