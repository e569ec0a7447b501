//! The partition's observer reports what the partition did: over one dispersed descent, every
//! event it is told agrees with the partition's own telemetry (counters, PDI time, phases) and
//! with the functions the flight computed it with. The descent is flown once per test binary
//! (`observed`); each test checks one kind of event.

use fsw::nav::{Filter, ImuData, IntervalState, N};
use fsw::observe::{Decision, GuidanceCycle, Measurement, ModelSwitch, Observer, Pdi};
use harness::run::PlantLoop;
use interfaces::conventions::TimeNs;
use interfaces::msgs::{NavState, Phase, Sensor, Telemetry};
use std::sync::OnceLock;

#[derive(Default)]
struct Counts {
    frames: u64,
    refused_frames: u64,
    propagations: u64,
    epochs: u64,
    propagated: u64,
    switches: Vec<ModelSwitch>,
    /// Per sensor: used, gated, ambiguous, refused before the model.
    decisions: [[u32; 4]; 5],
    /// Used measurements whose gain was not `N × dim` finite values, or other decisions with one.
    bad_gains: u32,
    /// Measurements whose Jacobian was not `dim × N` or whose noise was not positive.
    bad_models: u32,
    guidance: Vec<GuidanceCycle>,
    pdi: Vec<Pdi>,
    phases: Vec<(TimeNs, Phase, Phase)>,
}

impl Observer for Counts {
    fn frame_start(&mut self, _time: TimeNs, _filter: &Filter, _gnc: &fsw::gnc::Gnc<'_>) {
        self.frames += 1;
    }
    fn propagation_step(&mut self, _imu: &ImuData, _from: &fsw::nav::Estimate, _step_ns: u64) {
        self.propagations += 1;
    }
    fn covariance_epoch(&mut self, _filter: &Filter) {
        self.epochs += 1;
    }
    fn propagated(&mut self, _filter: &Filter) {
        self.propagated += 1;
    }
    fn model_switch(&mut self, switch: ModelSwitch, _filter: &Filter) {
        self.switches.push(switch);
    }
    fn measurement(&mut self, m: &Measurement<'_>, gain: &[f64], _before: &IntervalState) {
        let slot = match m.decision {
            Decision::Used => 0,
            Decision::Gated => 1,
            Decision::Ambiguous => 2,
        };
        self.decisions[m.sensor as usize][slot] += 1;
        let gain_ok = match m.decision {
            Decision::Used => gain.len() == N * m.dim && gain.iter().all(|k| k.is_finite()),
            _ => gain.is_empty(),
        };
        self.bad_gains += u32::from(!gain_ok);
        self.bad_models +=
            u32::from(m.h.len() != m.dim * N || m.r_var.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater));
    }
    fn sample_refused(&mut self, sensor: Sensor, _time: TimeNs) {
        self.decisions[sensor as usize][3] += 1;
    }
    fn guidance(&mut self, cycle: &GuidanceCycle, _gnc: &fsw::gnc::Gnc<'_>) {
        self.guidance.push(*cycle);
    }
    fn pdi(&mut self, pdi: &Pdi) {
        self.pdi.push(*pdi);
    }
    fn phase_change(&mut self, time: TimeNs, from: Phase, to: Phase) {
        self.phases.push((time, from, to));
    }
    fn frame_refused(&mut self, _time: TimeNs) {
        self.refused_frames += 1;
    }
}

/// One observed dispersed descent (seed 3), every 3000th frame repeating the previous frame's time
/// (refused, and told so): what the observer was told, the last telemetry and the navigation
/// state guidance used at PDI.
struct Observed {
    obs: Counts,
    tel: Telemetry,
    pdi_nav: NavState,
}

fn observed() -> &'static Observed {
    static RUN: OnceLock<Observed> = OnceLock::new();
    RUN.get_or_init(|| {
        let s = tests::baseline();
        let mut fsw = harness::flight_software(&s).unwrap();
        let mut plant = PlantLoop::new(&s, 3, 0, None);
        let mut obs = Counts::default();
        let mut last = None;
        let mut pdi_nav = None;
        while let Some((mut sf, truth)) = plant.next_frame() {
            if truth.k > 0 && truth.k.is_multiple_of(3000) {
                sf.time = TimeNs(sf.time.0 - 20_000_000);
            }
            let out = fsw.step_observed(&sf, &mut obs);
            if pdi_nav.is_none() && out.telemetry.phase != Phase::Coast {
                pdi_nav = Some(out.telemetry.nav);
            }
            last = Some(out.telemetry);
            if plant.apply(&truth, &out.cmd, &out.telemetry).is_some() {
                break;
            }
        }
        Observed { obs, tel: last.expect("frames flown"), pdi_nav: pdi_nav.expect("PDI") }
    })
}

/// Frames: each refused one is told and counted; each accepted one started and reported its
/// propagation; every accepted frame but the first propagates one frame, and a refused frame's
/// successor bridges the two frames' time in two steps.
#[test]
fn the_observer_is_told_every_frame_and_propagation() {
    let Observed { obs, tel, .. } = observed();
    eprintln!(
        "{} frames, {} refused, {} propagations, {} propagated",
        obs.frames, obs.refused_frames, obs.propagations, obs.propagated
    );
    assert_eq!(obs.refused_frames, u64::from(tel.frames_rejected_time));
    assert!(obs.refused_frames >= 1);
    assert_eq!(obs.propagated, obs.frames);
    assert_eq!(obs.propagations, obs.frames - 1 + obs.refused_frames);
}

/// One covariance epoch per covariance interval propagated.
#[test]
fn the_observer_is_told_every_covariance_epoch() {
    let obs = &observed().obs;
    let divider = u64::from(fsw::partition::PartitionConfig::from_scenario(&tests::baseline()).covariance_divider);
    eprintln!("{} epochs for {} propagations (divider {divider})", obs.epochs, obs.propagations);
    assert_eq!(obs.epochs, (obs.propagations) / divider, "one epoch per covariance interval propagated");
}

/// Measurements: each decision (used, gated, ambiguous, refused before the model) counted where
/// the telemetry counts it, and every aiding sensor used.
#[test]
fn the_observer_is_told_every_measurement_decision() {
    let Observed { obs, tel, .. } = observed();
    for sensor in [Sensor::StarTracker, Sensor::Altimeter, Sensor::Trn, Sensor::Velocimeter] {
        let c = tel.counters[sensor as usize];
        let [used, gated, ambiguous, refused] = obs.decisions[sensor as usize];
        eprintln!("{sensor:?}: used {used}, gated {gated}, ambiguous {ambiguous}, refused {refused}");
        assert_eq!(used, c.accepted, "{sensor:?} used");
        assert_eq!(gated, c.rejected_gate, "{sensor:?} gated");
        assert_eq!(ambiguous, c.unused_ambiguous, "{sensor:?} ambiguous");
        assert_eq!(refused, c.rejected_invalid + c.rejected_time, "{sensor:?} refused");
        assert!(used > 0, "{sensor:?} was used");
    }
}

/// Every measurement the observer is told has a well-formed model (a `dim × N` Jacobian, a
/// positive noise) and, if used, an `N × dim` finite gain (none otherwise).
#[test]
fn every_measurement_the_observer_is_told_has_a_well_formed_model_and_gain() {
    let obs = &observed().obs;
    assert_eq!(obs.bad_gains, 0);
    assert_eq!(obs.bad_models, 0);
}

/// Both model switches, once each, the one of the larger range first.
#[test]
fn the_observer_is_told_both_model_switches_in_range_order() {
    let spec = interfaces::errspec::ErrorSpec::from_scenario(&tests::baseline());
    let expect = if spec.map_switch_range_m > spec.altimeter_near_site_range_m {
        [ModelSwitch::NearMap, ModelSwitch::NearSiteTerrain]
    } else {
        [ModelSwitch::NearSiteTerrain, ModelSwitch::NearMap]
    };
    assert_eq!(observed().obs.switches, expect);
}

/// PDI: once, at the telemetry's PDI time, with the trigger's range and partials as the
/// great-circle trigger computes them on the estimate guidance used at that frame.
#[test]
fn the_observer_is_told_pdi_with_the_triggers_range() {
    let Observed { obs, tel, pdi_nav } = observed();
    assert_eq!(obs.pdi.len(), 1);
    let pdi = obs.pdi[0];
    assert_eq!(pdi.time, tel.t_pdi);
    let cfg = fsw::config::GncConfig::from_scenario(&tests::baseline(), false);
    let r = interfaces::Vec3::from(pdi_nav.r_mci_m);
    let site = interfaces::Vec3::from(pdi_nav.r_site_mci_m);
    let expect = fsw::trigger::range(cfg.pdi_trigger, &r, &site, cfg.range_radius_m).expect("a range trigger");
    eprintln!("PDI range {:.3} m (trigger at {:.3} m)", expect.rho_m, cfg.pdi_range_m);
    assert_eq!(pdi.range, Some(expect));
    assert!(expect.rho_m <= cfg.pdi_range_m);
}

/// Phases in flight order, the first at PDI; a guidance cycle at every phase change and on the
/// rate group in between.
#[test]
fn the_observer_is_told_the_phases_in_order_and_every_guidance_cycle() {
    let obs = &observed().obs;
    let order: Vec<Phase> = obs.phases.iter().map(|p| p.2).collect();
    assert_eq!(&order[..4], &[Phase::Braking, Phase::PitchUp, Phase::Approach, Phase::TerminalDescent]);
    assert_eq!(Some(obs.phases[0].0), obs.pdi.first().map(|p| p.time));
    for (t, _, to) in &obs.phases {
        assert!(
            obs.guidance.iter().any(|g| g.time == *t && g.phase == *to),
            "no guidance cycle at the change to {to:?}"
        );
    }
    let cfg = fsw::config::GncConfig::from_scenario(&tests::baseline(), false);
    let expected_cycles = obs.frames.div_ceil(u64::from(cfg.guidance_divider));
    eprintln!("{} guidance cycles for {} frames", obs.guidance.len(), obs.frames);
    assert!(obs.guidance.len() as u64 >= expected_cycles, "{} cycles for {} frames", obs.guidance.len(), obs.frames);
}
