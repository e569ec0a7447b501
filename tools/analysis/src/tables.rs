//! A campaign's data as tables anyone can open: one row per run ([`runs_table`]) and the ensemble
//! statistics in tidy form, one row per epoch, quantity and axis, beside LinCov's σ of the same
//! quantity ([`statistics_table`]); both written as Parquet ([`write_parquet`]).
//!
//! Names follow one convention: snake_case, the quantity, then its axis, then its unit
//! (`_m`, `_m_s`, `_rad`, `_s`, `_deg`, `_arcsec`); counts and NEES/NIS, which have no unit,
//! have no suffix. Axes of position and velocity are downrange, crossrange, up (the LVLH of the
//! truth for navigation errors, of the reference for dispersions; the landing frame at the true
//! site for `contact_*`); attitude errors are about the body's x, y, z. A value a run does not
//! have (an event it never reached) is null.

use crate::mc::{CampaignRun, Point, ShardIdentity};
use anyhow::{Context, Result, bail};
use covariance::{Event, LinCov};
use std::path::Path;
use std::sync::Arc;

/// A column's values.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    /// 64-bit floating point, nullable.
    F64(Vec<Option<f64>>),
    /// 64-bit signed integer.
    I64(Vec<i64>),
    /// Boolean.
    Bool(Vec<bool>),
    /// UTF-8 text, nullable.
    Str(Vec<Option<String>>),
}

impl Values {
    fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::I64(v) => v.len(),
            Values::Bool(v) => v.len(),
            Values::Str(v) => v.len(),
        }
    }

    /// The Parquet physical type, annotation and repetition of the column.
    fn parquet_type(&self) -> &'static str {
        match self {
            Values::F64(_) => "OPTIONAL DOUBLE",
            Values::I64(_) => "REQUIRED INT64",
            Values::Bool(_) => "REQUIRED BOOLEAN",
            Values::Str(_) => "OPTIONAL BYTE_ARRAY",
        }
    }

    /// The type as the README documents it (Arrow's names, as pyarrow reports them).
    pub fn arrow_type(&self) -> &'static str {
        match self {
            Values::F64(_) => "double",
            Values::I64(_) => "int64",
            Values::Bool(_) => "bool",
            Values::Str(_) => "string",
        }
    }
}

/// A named column.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    /// Name (the module's convention).
    pub name: String,
    /// Values, one per row.
    pub values: Values,
}

/// A table: columns of equal length, and key-value metadata for the file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Columns in order.
    pub columns: Vec<Column>,
    /// File metadata (`lander.*` keys: the campaign's identity).
    pub metadata: Vec<(String, String)>,
}

impl Table {
    /// Rows (the first column's length).
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.values.len())
    }

    /// The column named `name`.
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|c| c.name == name)
    }

    fn push(&mut self, name: impl Into<String>, values: Values) {
        self.columns.push(Column { name: name.into(), values });
    }
}

/// Axis names of a position or velocity in LVLH or the landing frame.
const AXES: [&str; 3] = ["downrange", "crossrange", "up"];
/// Axis names of an attitude error.
const BODY: [&str; 3] = ["x", "y", "z"];
/// Sensors as the flight software counts them.
const SENSORS: [&str; 6] = ["imu", "star_tracker", "altimeter", "trn", "velocimeter", "hda"];
/// The 95 % two-sided interval of one 3-degree-of-freedom NEES, χ²₃(0.025) and χ²₃(0.975).
pub const NEES3_95: [f64; 2] = [0.215_795, 9.348_404];

/// The per-run events as the tables name them, in flight order, with the LinCov event of each.
const EVENTS: [(&str, Event); 4] = [
    ("pdi", Event::Pdi),
    ("final_descent_3km", Event::FinalDescent3Km),
    ("terminal_descent", Event::TerminalDescent),
    ("touchdown", Event::Touchdown),
];

/// Run `r`'s point at event `k` of [`EVENTS`].
fn event_point(r: &CampaignRun, k: usize) -> Option<Point> {
    match k {
        0 => r.events[0],
        1 => r.final_descent_3km,
        2 => r.events[1],
        _ => r.events[2],
    }
}

/// The campaign's identity as file metadata.
fn identity_metadata(id: &ShardIdentity) -> Vec<(String, String)> {
    vec![
        ("lander.scenario".into(), id.scenario.clone()),
        ("lander.scenario_hash".into(), id.scenario_hash.clone()),
        ("lander.seed".into(), id.seed.to_string()),
        ("lander.runs".into(), id.runs.to_string()),
        ("lander.commit".into(), id.commit.clone()),
        ("lander.shard_format".into(), id.format.to_string()),
    ]
}

fn f64s(runs: &[CampaignRun], f: impl Fn(&CampaignRun) -> Option<f64>) -> Values {
    Values::F64(runs.iter().map(f).collect())
}

fn i64s(runs: &[CampaignRun], f: impl Fn(&CampaignRun) -> u64) -> Values {
    Values::I64(runs.iter().map(|r| i64::try_from(f(r)).unwrap_or(i64::MAX)).collect())
}

/// One row per run, in run order, of a complete campaign with identity `id`.
pub fn runs_table(runs: &[CampaignRun], id: &ShardIdentity) -> Table {
    let mut t = Table { columns: Vec::new(), metadata: identity_metadata(id) };
    t.push("run", i64s(runs, |r| r.run));
    t.push("seed", i64s(runs, |r| r.summary.seed));
    t.push("landed", Values::Bool(runs.iter().map(|r| r.summary.landed).collect()));
    t.push("verdict_pass", Values::Bool(runs.iter().map(|r| r.summary.verdict.pass).collect()));
    t.push("all_finite", Values::Bool(runs.iter().map(|r| r.summary.all_finite).collect()));
    t.push("end_reason", Values::Str(runs.iter().map(|r| Some(r.summary.end.clone())).collect()));
    t.push("end_phase", Values::Str(runs.iter().map(|r| Some(r.summary.end_phase.clone())).collect()));
    t.push("end_time_s", f64s(runs, |r| Some(r.summary.end_time_s)));
    t.push("pdi_time_s", f64s(runs, |r| Some(r.summary.pdi_time_s).filter(|v| v.is_finite())));
    contact_columns(&mut t, runs);
    t.push("dv_true_m_s", f64s(runs, |r| Some(r.summary.dv_true_m_s)));
    t.push("dv_estimated_m_s", f64s(runs, |r| Some(r.summary.dv_estimated_m_s)));
    for (k, (name, _)) in EVENTS.iter().enumerate() {
        event_columns(&mut t, runs, name, &|r: &CampaignRun| event_point(r, k));
    }
    nees_columns(&mut t, runs);
    sensor_columns(&mut t, runs);
    let health = ["frames_rejected_time", "frames_missed", "covariance_faults", "guidance_rejects"];
    for (k, name) in health.iter().enumerate() {
        t.push(*name, i64s(runs, |r| u64::from(r.summary.frame_health[k])));
    }
    t.push("time_resyncs", i64s(runs, |r| u64::from(r.summary.time_resyncs)));
    t
}

/// Contact (the summary: interpolated to zero height, landing frame at the true site); null for
/// a run that did not land.
fn contact_columns(t: &mut Table, runs: &[CampaignRun]) {
    let landed = |r: &CampaignRun, v: f64| Some(v).filter(|_| r.summary.landed);
    t.push("contact_time_s", f64s(runs, |r| landed(r, r.summary.touchdown_time_s)));
    for (i, a) in AXES.iter().enumerate() {
        t.push(format!("contact_pos_{a}_m"), f64s(runs, |r| landed(r, r.summary.touchdown_position_lf_m[i])));
    }
    for (i, a) in AXES.iter().enumerate() {
        t.push(format!("contact_vel_{a}_m_s"), f64s(runs, |r| landed(r, r.summary.touchdown_velocity_lf_m_s[i])));
    }
    t.push("contact_miss_m", f64s(runs, |r| landed(r, r.summary.touchdown_miss_m)));
    t.push("contact_horizontal_speed_m_s", f64s(runs, |r| landed(r, r.summary.touchdown_horizontal_speed_m_s)));
    t.push("contact_tilt_deg", f64s(runs, |r| landed(r, r.summary.touchdown_tilt_deg)));
    for (i, a) in AXES.iter().enumerate() {
        t.push(
            format!("contact_rel_nav_error_pos_{a}_m"),
            f64s(runs, |r| landed(r, r.summary.nav_error_relative_position_lf_m[i])),
        );
    }
    for (i, a) in AXES.iter().enumerate() {
        t.push(
            format!("contact_nav_error_vel_{a}_m_s"),
            f64s(runs, |r| landed(r, r.summary.nav_error_velocity_lf_m_s[i])),
        );
    }
    t.push("contact_nav_error_att_arcsec", f64s(runs, |r| landed(r, r.summary.nav_error_attitude_arcsec)));
}

/// The three-axis quantities of a [`Point`]: name, unit, axes.
const QUANTITIES: [(&str, &str, &[&str; 3]); 6] = [
    ("dispersion_pos", "m", &AXES),
    ("dispersion_vel", "m_s", &AXES),
    ("nav_error_pos", "m", &AXES),
    ("nav_error_vel", "m_s", &AXES),
    ("nav_error_att", "rad", &BODY),
    ("rel_nav_error_pos", "m", &AXES),
];

/// Quantity `q` of [`QUANTITIES`] of `p`.
fn quantity(p: &Point, q: usize) -> [f64; 3] {
    let (d, e) = (&p.dispersion, &p.nav_error);
    match q {
        0 => [d[0], d[1], d[2]],
        1 => [d[3], d[4], d[5]],
        2 => [e[0], e[1], e[2]],
        3 => [e[3], e[4], e[5]],
        4 => [e[6], e[7], e[8]],
        _ => p.relative_nav_error,
    }
}

/// The columns of one event: its time, every quantity of its [`Point`], the NEES and the ΔV
/// dispersion.
fn event_columns(t: &mut Table, runs: &[CampaignRun], event: &str, at: &dyn Fn(&CampaignRun) -> Option<Point>) {
    t.push(format!("{event}_t_s"), f64s(runs, |r| at(r).map(|p| p.t_s)));
    for (q, (name, unit, axes)) in QUANTITIES.iter().enumerate() {
        for (i, a) in axes.iter().enumerate() {
            t.push(format!("{event}_{name}_{a}_{unit}"), f64s(runs, |r| at(r).map(|p| quantity(&p, q)[i])));
        }
    }
    for (i, b) in ["pos", "vel", "att"].iter().enumerate() {
        t.push(format!("{event}_nees_{b}"), f64s(runs, |r| at(r).map(|p| p.nees[i])));
    }
    t.push(format!("{event}_dv_dispersion_m_s"), f64s(runs, |r| at(r).map(|p| p.dv_dispersion)));
}

/// Per-run NEES over its grid epochs: mean, largest, and the fraction inside [`NEES3_95`].
fn nees_columns(t: &mut Table, runs: &[CampaignRun]) {
    for (b, name) in ["pos", "vel", "att"].iter().enumerate() {
        let values = |r: &CampaignRun| r.grid.iter().flatten().map(|p| p.nees[b]).collect::<Vec<f64>>();
        t.push(format!("nees_{name}_mean"), f64s(runs, |r| r.nees_mean(b)));
        t.push(
            format!("nees_{name}_max"),
            f64s(runs, |r| values(r).into_iter().fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))),
        );
        t.push(
            format!("nees_{name}_fraction_inside_95"),
            f64s(runs, |r| {
                let v = values(r);
                let inside = v.iter().filter(|x| **x >= NEES3_95[0] && **x <= NEES3_95[1]).count();
                Some(inside as f64 / v.len() as f64).filter(|_| !v.is_empty())
            }),
        );
    }
}

/// Per-sensor counters of the flight software at the run's end, and each aiding sensor's NIS.
fn sensor_columns(t: &mut Table, runs: &[CampaignRun]) {
    type Counter = fn(&interfaces::msgs::SensorCounters) -> u32;
    let counters: [(&str, Counter); 6] = [
        ("accepted", |c| c.accepted),
        ("rejected_invalid", |c| c.rejected_invalid),
        ("rejected_time", |c| c.rejected_time),
        ("rejected_gate", |c| c.rejected_gate),
        ("silences", |c| c.silences),
        ("unused_ambiguous", |c| c.unused_ambiguous),
    ];
    for s in SENSORS {
        for (what, get) in counters {
            let count =
                |r: &CampaignRun| r.summary.counters.iter().find(|(n, _)| n == s).map_or(0, |(_, c)| u64::from(get(c)));
            t.push(format!("{s}_{what}"), i64s(runs, count));
        }
    }
    for (k, s) in SENSORS[1..].iter().enumerate() {
        t.push(format!("{s}_nis_samples"), i64s(runs, |r| r.nis[k].len() as u64));
        t.push(format!("{s}_nis_mean_per_dof"), f64s(runs, |r| r.nis_per_dof(k)));
    }
}

/// Sample mean and standard deviation (n − 1), as the campaign statistics compute them; σ is
/// NaN below two values.
fn mean_sigma(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() < 2 { f64::NAN } else { (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() };
    (m, s)
}

/// Rows of the tidy statistics table, built column by column.
#[derive(Default)]
struct Tidy {
    epoch: Vec<Option<String>>,
    t_s: Vec<Option<f64>>,
    quantity: Vec<Option<String>>,
    axis: Vec<Option<String>>,
    unit: Vec<Option<String>>,
    n: Vec<i64>,
    mean: Vec<Option<f64>>,
    sigma: Vec<Option<f64>>,
    lincov_sigma: Vec<Option<f64>>,
}

impl Tidy {
    #[allow(clippy::too_many_arguments)] // One row's nine cells.
    fn row(
        &mut self,
        epoch: &str,
        t_s: f64,
        q: &str,
        axis: Option<&str>,
        unit: &str,
        v: &[f64],
        lincov_var: Option<f64>,
    ) {
        let (m, s) = mean_sigma(v);
        self.epoch.push(Some(epoch.to_owned()));
        self.t_s.push(Some(t_s));
        self.quantity.push(Some(q.to_owned()));
        self.axis.push(axis.map(str::to_owned));
        self.unit.push(Some(unit.to_owned()));
        self.n.push(v.len() as i64);
        self.mean.push(Some(m));
        self.sigma.push(Some(s));
        self.lincov_sigma.push(lincov_var.map(|v| v.max(0.0).sqrt()));
    }

    /// Every quantity of a set of [`Point`]s (one per run) at one epoch, beside `lin`'s.
    fn points(&mut self, epoch: &str, pts: &[Point], lin: Option<&covariance::Record>) {
        let (t, _) = mean_sigma(&pts.iter().map(|p| p.t_s).collect::<Vec<_>>());
        let lin_blocks =
            lin.map(|r| [r.d_true_pos, r.d_true_vel, r.p_true_pos, r.p_true_vel, r.p_true_att, r.p_true_rel]);
        for (q, (name, unit, axes)) in QUANTITIES.iter().enumerate() {
            for (i, a) in axes.iter().enumerate() {
                let v: Vec<f64> = pts.iter().map(|p| quantity(p, q)[i]).collect();
                self.row(epoch, t, name, Some(a), unit, &v, lin_blocks.map(|b| b[q][i][i]));
            }
        }
        let dv: Vec<f64> = pts.iter().map(|p| p.dv_dispersion).collect();
        self.row(epoch, t, "dv_dispersion", None, "m_s", &dv, lin.map(|r| r.dv_true_var));
    }

    fn table(self, metadata: Vec<(String, String)>) -> Table {
        let mut t = Table { columns: Vec::new(), metadata };
        t.push("epoch", Values::Str(self.epoch));
        t.push("t_s", Values::F64(self.t_s));
        t.push("quantity", Values::Str(self.quantity));
        t.push("axis", Values::Str(self.axis));
        t.push("unit", Values::Str(self.unit));
        t.push("n", Values::I64(self.n));
        t.push("mean", Values::F64(self.mean));
        t.push("sigma", Values::F64(self.sigma));
        t.push("lincov_sigma", Values::F64(self.lincov_sigma));
        t
    }
}

/// The ensemble statistics in tidy form: for every epoch (`pdi`, `final_descent_3km`, `terminal_descent`,
/// `touchdown`, `contact`, then `grid` every 10 s), quantity and axis, the runs contributing, the
/// mean and the sample σ, and LinCov's σ of the same quantity (`l`'s record at the same event or
/// grid time; null without one). Grid epochs are those at least two runs reached, as in
/// [`crate::mc::statistics`], whose σ these equal.
pub fn statistics_table(runs: &[CampaignRun], id: &ShardIdentity, l: Option<&LinCov>) -> Table {
    let mut tidy = Tidy::default();
    let lin_event = |e: Event| l.and_then(|l| l.event(e));
    for (k, &(name, event)) in EVENTS.iter().enumerate() {
        let pts: Vec<Point> = runs.iter().filter_map(|r| event_point(r, k)).collect();
        if !pts.is_empty() {
            tidy.points(name, &pts, lin_event(event));
        }
        if k == 0 && !pts.is_empty() {
            let t: Vec<f64> = pts.iter().map(|p| p.t_s).collect();
            let lin = l.filter(|l| l.shaped && l.event(Event::Pdi).is_some()).map(|l| l.pdi_time_sigma_s.powi(2));
            tidy.row(name, mean_sigma(&t).0, "time", None, "s", &t, lin);
        }
    }
    contact_rows(&mut tidy, runs, lin_event(Event::Touchdown));
    let n_grid = runs.iter().map(|r| r.grid.len()).max().unwrap_or(0);
    for g in 0..n_grid {
        let pts: Vec<Point> = runs.iter().filter_map(|r| r.grid.get(g).copied().flatten()).collect();
        if pts.len() < 2 {
            continue;
        }
        let t = pts[0].t_s;
        let rec = l.and_then(|l| l.records.iter().find(|r| r.event.is_none() && (r.t_s - t).abs() < 1e-6));
        tidy.points("grid", &pts, rec);
    }
    tidy.table(identity_metadata(id))
}

/// Contact rows: position, velocity and relative navigation error in the landing frame, and ΔV,
/// of the runs that landed, beside LinCov's touchdown landing-frame covariance.
fn contact_rows(tidy: &mut Tidy, runs: &[CampaignRun], lin: Option<&covariance::Record>) {
    let landed: Vec<&CampaignRun> = runs.iter().filter(|r| r.summary.landed).collect();
    if landed.is_empty() {
        return;
    }
    let t = mean_sigma(&landed.iter().map(|r| r.summary.touchdown_time_s).collect::<Vec<_>>()).0;
    let lf = lin.and_then(|r| r.landing_frame.as_ref());
    type Get = fn(&harness::run::RunSummary) -> [f64; 3];
    let sets: [(&str, &str, Get, Option<covariance::engine::Cov3>); 3] = [
        ("pos", "m", |s| s.touchdown_position_lf_m, lf.map(|f| f.position)),
        ("vel", "m_s", |s| s.touchdown_velocity_lf_m_s, lf.map(|f| f.velocity)),
        ("rel_nav_error_pos", "m", |s| s.nav_error_relative_position_lf_m, lf.map(|f| f.relative_nav_error)),
    ];
    for (name, unit, get, cov) in sets {
        for (i, a) in AXES.iter().enumerate() {
            let v: Vec<f64> = landed.iter().map(|r| get(&r.summary)[i]).collect();
            tidy.row("contact", t, name, Some(a), unit, &v, cov.map(|c| c[i][i]));
        }
    }
    let dv: Vec<f64> = landed.iter().map(|r| r.summary.dv_true_m_s).collect();
    tidy.row("contact", t, "dv", None, "m_s", &dv, lin.map(|r| r.dv_true_var));
}

/// Writes `t` as a Parquet file at `path` (one row group, Snappy-compressed), atomically: to a
/// temporary name, then renamed.
pub fn write_parquet(path: &Path, t: &Table) -> Result<()> {
    use parquet::basic::Compression;
    use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
    use parquet::file::metadata::KeyValue;
    use parquet::file::properties::WriterProperties;
    use parquet::file::writer::SerializedFileWriter;

    let rows = t.rows();
    if let Some(c) = t.columns.iter().find(|c| c.values.len() != rows) {
        bail!("column {} has {} rows, the table {rows}", c.name, c.values.len());
    }
    let mut schema = String::from("message lander {\n");
    for c in &t.columns {
        let annotation = if matches!(c.values, Values::Str(_)) { " (STRING)" } else { "" };
        schema.push_str(&format!("  {} {}{annotation};\n", c.values.parquet_type(), c.name));
    }
    schema.push('}');
    let schema = Arc::new(parquet::schema::parser::parse_message_type(&schema).context("the table's schema")?);
    let kv = t.metadata.iter().map(|(k, v)| KeyValue::new(k.clone(), v.clone())).collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(kv))
        .set_created_by(format!("lander {} ({})", env!("CARGO_PKG_VERSION"), crate::mc::COMMIT))
        .build();
    let tmp = path.with_extension("parquet.tmp");
    let file = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut w = SerializedFileWriter::new(file, schema, Arc::new(props))?;
    let mut rg = w.next_row_group()?;
    for c in &t.columns {
        let Some(mut cw) = rg.next_column()? else { bail!("the writer has no column for {}", c.name) };
        let defs = |present: &mut dyn Iterator<Item = bool>| present.map(i16::from).collect::<Vec<i16>>();
        match &c.values {
            Values::F64(v) => {
                let vals: Vec<f64> = v.iter().flatten().copied().collect();
                cw.typed::<DoubleType>().write_batch(&vals, Some(&defs(&mut v.iter().map(Option::is_some))), None)?;
            }
            Values::I64(v) => {
                cw.typed::<Int64Type>().write_batch(v, None, None)?;
            }
            Values::Bool(v) => {
                cw.typed::<BoolType>().write_batch(v, None, None)?;
            }
            Values::Str(v) => {
                let vals: Vec<ByteArray> = v.iter().flatten().map(|s| ByteArray::from(s.as_str())).collect();
                cw.typed::<ByteArrayType>().write_batch(
                    &vals,
                    Some(&defs(&mut v.iter().map(Option::is_some))),
                    None,
                )?;
            }
        }
        cw.close()?;
    }
    rg.close()?;
    w.close()?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Writes `runs.parquet` and `statistics.parquet` of a complete campaign into `dir`; their paths.
pub fn write_campaign_tables(
    dir: &Path,
    runs: &[CampaignRun],
    id: &ShardIdentity,
    l: Option<&LinCov>,
) -> Result<[std::path::PathBuf; 2]> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut sorted: Vec<CampaignRun> = runs.to_vec();
    sorted.sort_by_key(|r| r.run);
    let paths = [dir.join("runs.parquet"), dir.join("statistics.parquet")];
    write_parquet(&paths[0], &runs_table(&sorted, id))?;
    write_parquet(&paths[1], &statistics_table(&sorted, id, l))?;
    Ok(paths)
}
