//! A recorded reference kept for replay ([`Tape`]), and which scenarios can share one.

use crate::engine::finish;
use crate::engine::noise::{kind_weights, noise_intensities};
use crate::engine::options::Options;
use crate::engine::recording::{Msg, Out, Recorded, Sink, record};
use crate::engine::records::LinCov;
use crate::engine::replay::{MapOp, Op, Replay};
use crate::sources::Sources;
use anyhow::{Result, bail};
use fsw::partition::PartitionConfig;
use interfaces::errspec::ErrorSpec;
use interfaces::scenario::{PdiTrigger, Scenario};
use sim::schedule::{AIDING, SensorSchedule};

/// Whether `a` and `b` differ at most in the aiding sensors' schedules (periods, phases,
/// altitude windows) and the PDI trigger (cases that [`Tape::replay_group`] replays together).
pub fn same_error_levels(a: &Scenario, b: &Scenario) -> bool {
    let mut n = a.clone();
    set_schedules(&mut n, b);
    n.pdi = b.pdi;
    n.name = b.name.clone();
    n == *b
}

/// Whether `a` and `b` have the same white-noise levels in the frame maps (a recording without
/// [`Numerics::split_noise`](crate::engine::Numerics::split_noise) serves only its own).
pub fn same_map_noise(a: &Scenario, b: &Scenario) -> bool {
    let dt = PartitionConfig::from_scenario(a).gnc.frame_ns as f64 * 1e-9;
    noise_intensities(&ErrorSpec::from_scenario(a), Sources::all(), dt)
        == noise_intensities(&ErrorSpec::from_scenario(b), Sources::all(), dt)
}

/// `s` with `from`'s schedules (period, phase, altitude window) of the altimeter, the TRN and the
/// velocimeter, and (both having one) the HDA imager's (period, slant-range window, scan limit).
fn set_schedules(s: &mut Scenario, from: &Scenario) {
    if let (Some(h), Some(f)) = (&mut s.sensors.hda, &from.sensors.hda) {
        (h.period_s, h.min_slant_range_m, h.max_slant_range_m, h.max_scans) =
            (f.period_s, f.min_slant_range_m, f.max_slant_range_m, f.max_scans);
    }
    let (a, f) = (&mut s.sensors, &from.sensors);
    (a.altimeter.period_s, a.altimeter.phase_s) = (f.altimeter.period_s, f.altimeter.phase_s);
    (a.trn.period_s, a.trn.phase_s) = (f.trn.period_s, f.trn.phase_s);
    (a.velocimeter.period_s, a.velocimeter.phase_s) = (f.velocimeter.period_s, f.velocimeter.phase_s);
    (a.altimeter.min_altitude_m, a.altimeter.max_altitude_m) = (f.altimeter.min_altitude_m, f.altimeter.max_altitude_m);
    (a.trn.min_altitude_km, a.trn.max_altitude_km) = (f.trn.min_altitude_km, f.trn.max_altitude_km);
    (a.velocimeter.min_altitude_m, a.velocimeter.max_altitude_m) =
        (f.velocimeter.min_altitude_m, f.velocimeter.max_altitude_m);
}

/// `s` with each of the altimeter's, the TRN's and the velocimeter's altitude windows (and the HDA
/// imager's slant-range window) widened to cover `other`'s where the two overlap and differ, that
/// sensor then sampling at every sampling epoch from its time grid's start (every schedule inside
/// the widened window samples a subset of those epochs: another window opens at another epoch),
/// the imager without a scan limit; disjoint windows are left (their union would sample the gap
/// between them too).
pub fn widen_windows(s: &mut Scenario, other: &Scenario) {
    let epoch_s = f64::from(s.navigation.covariance_divider.max(1)) / f64::from(s.time.minor_frame_hz.max(1));
    let (a, o) = (&mut s.sensors, &other.sensors);
    let widen = |lo: &mut f64, hi: &mut f64, period: &mut f64, phase: &mut Option<f64>, olo: f64, ohi: f64| {
        if olo <= *hi && ohi >= *lo && (olo, ohi) != (*lo, *hi) {
            *lo = lo.min(olo);
            *hi = hi.max(ohi);
            *period = epoch_s;
            *phase = None;
        }
    };
    let al = &mut a.altimeter;
    let oa = &o.altimeter;
    widen(
        &mut al.min_altitude_m,
        &mut al.max_altitude_m,
        &mut al.period_s,
        &mut al.phase_s,
        oa.min_altitude_m,
        oa.max_altitude_m,
    );
    let t = &mut a.trn;
    widen(
        &mut t.min_altitude_km,
        &mut t.max_altitude_km,
        &mut t.period_s,
        &mut t.phase_s,
        o.trn.min_altitude_km,
        o.trn.max_altitude_km,
    );
    let v = &mut a.velocimeter;
    let ov = &o.velocimeter;
    widen(
        &mut v.min_altitude_m,
        &mut v.max_altitude_m,
        &mut v.period_s,
        &mut v.phase_s,
        ov.min_altitude_m,
        ov.max_altitude_m,
    );
    if let (Some(h), Some(oh)) = (&mut a.hda, &o.hda) {
        let overlap = oh.min_slant_range_m <= h.max_slant_range_m && oh.max_slant_range_m >= h.min_slant_range_m;
        let differ = (oh.min_slant_range_m, oh.max_slant_range_m, oh.max_scans, oh.period_s)
            != (h.min_slant_range_m, h.max_slant_range_m, h.max_scans, h.period_s);
        if overlap && differ {
            h.min_slant_range_m = h.min_slant_range_m.min(oh.min_slant_range_m);
            h.max_slant_range_m = h.max_slant_range_m.max(oh.max_slant_range_m);
            h.period_s = epoch_s;
            h.max_scans = 0;
        }
    }
}

/// Why a recording of `base` cannot serve `s` (PDI timing and white-noise levels aside: a time
/// trigger must fire at the recorded PDI frame, which only the recording knows, and other noise
/// levels need maps that keep them apart: [`Tape::compatible`]), if it cannot: `s` may differ only
/// in the DSN quality, the gravity disturbance level, the main engine's, the altimeter's and the
/// velocimeter's error levels (σ's and white noise, not correlation times), the aiding sensors'
/// schedules where each
/// samples a subset of the base's sampling epochs ([`SensorSchedule::subset_of`]: a multiple of
/// the base's cycle from the same window opening or grid, or any schedule inside a window the base
/// samples at every epoch), and the PDI trigger. Error levels enter the
/// covariance arithmetic only in the replay (initial covariances, Markov variances, measurement
/// noise, gains); on the reference they change only how the flight filter's gains act on its
/// millimetre-level residuals.
pub fn shares_reference(base: &Scenario, s: &Scenario) -> std::result::Result<(), String> {
    let b = base;
    let mut n = s.clone();
    // The name only labels a scenario.
    n.name = b.name.clone();
    n.initial_conditions.dsn = b.initial_conditions.dsn.clone();
    n.environment.gravity_disturbance.sigma_mgal = b.environment.gravity_disturbance.sigma_mgal;
    set_schedules(&mut n, b);
    {
        let (e, f) = (&mut n.actuators.main_engine, &b.actuators.main_engine);
        e.scale_ppm.sigma = f.scale_ppm.sigma;
        e.alignment_mrad.sigma = f.alignment_mrad.sigma;
        e.bias_mm_s2.sigma = f.bias_mm_s2.sigma;
        e.noise_mm_s2 = f.noise_mm_s2;
        let (a, f) = (&mut n.sensors.altimeter, &b.sensors.altimeter);
        a.scale_pct.sigma = f.scale_pct.sigma;
        a.bias_m.sigma = f.bias_m.sigma;
        a.terrain_bias.sigma_m = f.terrain_bias.sigma_m;
        a.noise_above_20km_m = f.noise_above_20km_m;
        a.noise_2_to_20km_m = f.noise_2_to_20km_m;
        a.noise_below_2km_m = f.noise_below_2km_m;
        let (v, f) = (&mut n.sensors.velocimeter, &b.sensors.velocimeter);
        v.scale_pct.sigma = f.scale_pct.sigma;
        v.alignment_arcsec.sigma = f.alignment_arcsec.sigma;
        v.bias_mm_s.sigma = f.bias_mm_s.sigma;
        v.noise_mm_s = f.noise_mm_s;
    }
    n.pdi = b.pdi;
    if n != *b {
        return Err("it differs from the recorded scenario beyond the DSN quality, the gravity disturbance \
                    level, the main engine's, the altimeter's and the velocimeter's error levels, the \
                    sensors' schedules and the PDI trigger"
            .into());
    }
    let (sb, sc) = (sim::plant::schedules(b), sim::plant::schedules(s));
    for (k, (cb, cc)) in sb.sensors.iter().zip(sc.sensors.iter()).enumerate() {
        if !cc.subset_of(cb, sb.grid) {
            let w = |c: &SensorSchedule| {
                let phase = c.phase.map_or_else(|| "from its window's opening".to_owned(), |p| format!("phase {p}"));
                format!("every {} frames {phase}, {:.0}-{:.0} m", c.period, c.window.min_m, c.window.max_m)
            };
            return Err(format!(
                "its {:?} schedule ({}) does not sample a subset of the recorded one's epochs ({})",
                AIDING[k],
                w(cc),
                w(cb)
            ));
        }
    }
    Ok(())
}

/// The reference of a scenario and the covariance steps along it, recorded once and replayed
/// for any scenario that differs only in the error levels the replay takes from it (the initial
/// navigation quality, the gravity disturbance level), in a sensor cycle that is a multiple of
/// the recorded one or a sensor altitude window within the recorded one (each a subset of the
/// recorded measurements), or in a time trigger that fires at the recorded PDI frame; recorded
/// with [`Numerics::split_noise`](crate::engine::Numerics::split_noise), for any error sources. The multi-parameter study's 36 cases
/// share one reference, the TRN-altitude study's 18 another, the error budget's 10 a third.
pub struct Tape {
    pub(crate) scenario: Scenario,
    pub(crate) opts: Options,
    pub(crate) ops: Vec<Op>,
    pub(crate) rec: Recorded,
}

impl std::fmt::Debug for Tape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tape")
            .field("steps", &self.ops.len())
            .field("frames", &self.rec.frames)
            .field("t_pdi_s", &self.rec.t_pdi_s)
            .finish_non_exhaustive()
    }
}

impl Tape {
    /// Records the reference of `s` with `opts`.
    pub fn record(s: &Scenario, opts: &Options) -> Result<Tape> {
        let (tx, rx) = std::sync::mpsc::channel();
        let mut sink = Sink::new(Out::Tape { ops: Vec::new() }, Some(tx), &opts.numerics);
        let rec = rayon::scope(|sc| record(s, opts, &mut sink, sc))?;
        let Sink { out: Out::Tape { mut ops }, maps, tx, .. } = sink else { bail!("the tape's sink changed") };
        // The map tasks are done (the scope ended): the channel closes with this last sender.
        drop(tx);
        let mut done: Vec<Option<std::sync::Arc<MapOp>>> = (0..maps).map(|_| None).collect();
        for m in rx {
            if let Msg::Map(i, m) = m {
                done[i] = Some(m);
            }
        }
        for op in &mut ops {
            if let Op::MapSlot(i) = *op {
                let Some(m) = done[i].take() else { bail!("map {i} of the recording was never composed") };
                *op = Op::Map(m);
            }
        }
        Ok(Tape { scenario: s.clone(), opts: *opts, ops, rec })
    }

    /// Reference PDI time \[s\].
    pub fn t_pdi_s(&self) -> f64 {
        self.rec.t_pdi_s
    }

    /// The plant's sampling epochs along the recorded reference: (frame, truth altitude \[m\],
    /// slant range to the site \[m\]), on which any case's schedules decide its samples
    /// (`sim::schedule::Schedules::sample`).
    pub fn sampling_epochs(&self) -> Vec<(u64, f64, f64)> {
        self.ops
            .iter()
            .filter_map(|op| match op {
                Op::SampleEpoch { frame, plant_alt_m, plant_range_m } => Some((*frame, *plant_alt_m, *plant_range_m)),
                _ => None,
            })
            .collect()
    }

    /// Why `s` cannot be replayed on this tape, if it cannot.
    pub fn compatible(&self, s: &Scenario) -> std::result::Result<(), String> {
        shares_reference(&self.scenario, s)?;
        let b = &self.scenario;
        let dt = PartitionConfig::from_scenario(b).gnc.frame_ns as f64 * 1e-9;
        let (sb, sc) = (ErrorSpec::from_scenario(b), ErrorSpec::from_scenario(s));
        if self.opts.numerics.split_noise {
            if kind_weights(&sc, Sources::all(), &sb, dt).is_none() {
                return Err("it has white noise of a kind the recording has none of".into());
            }
        } else if !same_map_noise(b, s) {
            return Err(
                "its white-noise levels differ from those in the recorded maps (record with split_noise)".into()
            );
        }
        if s.pdi != b.pdi {
            let t = PartitionConfig::from_scenario(s).gnc.pdi_time_ns;
            let (at, before) = self.rec.pdi_ns;
            if s.pdi.trigger != PdiTrigger::Time || !(before < t && t <= at) {
                return Err("its PDI trigger does not fire at the recorded PDI frame".into());
            }
        }
        Ok(())
    }

    /// The LinCov run of `s` on this reference.
    pub fn replay(&self, s: &Scenario) -> Result<LinCov> {
        self.replay_sources(s, self.opts.sources)
    }

    /// The LinCov run of `s` on this reference with only `sources` on in the truth model. A
    /// recording made with [`Numerics::split_noise`](crate::engine::Numerics::split_noise) serves any sources (the maps are the same
    /// and everything else that depends on them is the replay's); another only its own.
    pub fn replay_sources(&self, s: &Scenario, sources: Sources) -> Result<LinCov> {
        if let Err(why) = self.compatible(s) {
            bail!("the scenario cannot be replayed on this reference: {why}");
        }
        if !self.opts.numerics.split_noise && sources != self.opts.sources {
            bail!("this reference's maps carry its own sources' noise: record it with split_noise for others");
        }
        let mut r = self.replayer(s, sources);
        for op in &self.ops {
            r.apply(op)?;
        }
        // The comparison with the flight software holds for the recorded filter configuration.
        let same_filter = s == &self.scenario;
        Ok(finish(r, &self.rec, same_filter))
    }

    /// A replay of `s` (compatible) with `sources` on, its noise weighted against the recorded maps'.
    fn replayer(&self, s: &Scenario, sources: Sources) -> Replay {
        let dt = PartitionConfig::from_scenario(s).gnc.frame_ns as f64 * 1e-9;
        let mut r = Replay::new(s, &Options { sources, ..self.opts }, dt);
        if self.opts.numerics.split_noise {
            let recorded = ErrorSpec::from_scenario(&self.scenario);
            if let Some(w) = kind_weights(&r.spec, sources, &recorded, dt) {
                r.q_weights = w;
            }
        }
        r
    }

    /// The runs of scenarios, each compatible with this tape, that differ from each other only in
    /// the sensors' schedules and the PDI trigger. Their steps coincide up to the first measurement one of
    /// them uses and another does not, or the PDI if their shaping differs (on the baseline: the
    /// PDI, after five sixths of the steps), so they are replayed together to there and each on its
    /// own from there. Each result equals [`Tape::replay`] of its scenario bit for bit.
    pub fn replay_group(&self, group: &[&Scenario]) -> Result<Vec<LinCov>> {
        let Some(first) = group.first() else { return Ok(Vec::new()) };
        for s in group {
            if let Err(why) = self.compatible(s) {
                bail!("the scenario cannot be replayed on this reference: {why}");
            }
            if !same_error_levels(s, first) {
                bail!("a group replays scenarios that differ only in the sensors' schedules and the PDI trigger");
            }
        }
        let mut own: Vec<Replay> = group.iter().map(|s| self.replayer(s, self.opts.sources)).collect();
        // The first step at which their runs part: a PDI they shape differently, or a sample one
        // of them makes and another does not (each one's schedules advanced to there).
        let mut split = self.ops.len();
        for (i, op) in self.ops.iter().enumerate() {
            let parts = match op {
                Op::Pdi { .. } => own.iter().any(|r| r.shape != own[0].shape),
                Op::SampleEpoch { frame, plant_alt_m, plant_range_m } => {
                    for r in &mut own {
                        r.sample_epoch(*frame, *plant_alt_m, *plant_range_m);
                    }
                    false
                }
                Op::Update(u) => own.iter().any(|r| u.sampled_by(&r.due_at) != u.sampled_by(&own[0].due_at)),
                _ => false,
            };
            if parts {
                split = i;
                break;
            }
        }
        // The lead's schedules from the start again: the shared replay advances them itself.
        let mut shared = self.replayer(first, self.opts.sources);
        for op in &self.ops[..split] {
            shared.apply(op)?;
        }
        group
            .iter()
            .zip(own)
            .map(|(s, o)| {
                let mut r = shared.clone();
                r.spec = o.spec;
                r.filter_spec = o.filter_spec;
                r.schedules = o.schedules;
                r.due_at = o.due_at;
                r.shape = o.shape;
                r.q_weights = o.q_weights;
                for op in &self.ops[split..] {
                    r.apply(op)?;
                }
                Ok(finish(r, &self.rec, *s == &self.scenario))
            })
            .collect()
    }
}
