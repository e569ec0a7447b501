//! The partition's observer reports what the partition did: over one dispersed descent, every
//! event it is told agrees with the partition's own telemetry (counters, PDI time, phases) and
//! with the functions the flight computed it with.

use fsw::nav::{Filter, ImuData, IntervalState, N};
use fsw::observe::{Decision, GuidanceCycle, Measurement, ModelSwitch, Observer, Pdi};
use harness::run::PlantLoop;
use interfaces::conventions::TimeNs;
use interfaces::msgs::{Phase, Sensor};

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

#[test]
fn the_observer_is_told_what_the_partition_did() {
    let s = sim::scenario::baseline();
    let mut fsw = harness::flight_software(&s).unwrap();
    let mut plant = PlantLoop::new(&s, 3, 0, None);
    let mut obs = Counts::default();
    let mut last = None;
    let mut pdi_nav = None;
    while let Some((mut sf, truth)) = plant.next_frame() {
        // Every 3000th frame repeats the previous frame's time: refused, and told so.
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
    let tel = last.expect("frames flown");
    // Frames: each accepted one started, propagated after the first, reported its propagation.
    assert_eq!(obs.refused_frames, u64::from(tel.frames_rejected_time));
    assert!(obs.refused_frames >= 1);
    assert_eq!(obs.propagated, obs.frames);
    // Every accepted frame but the first propagates one frame; a refused frame's successor
    // bridges the two frames' time in two steps.
    assert_eq!(obs.propagations, obs.frames - 1 + obs.refused_frames);
    let divider = u64::from(fsw::partition::PartitionConfig::from_scenario(&s).covariance_divider);
    assert_eq!(obs.epochs, (obs.propagations) / divider, "one epoch per covariance interval propagated");
    // Measurements: each decision counted where the telemetry counts it.
    for sensor in [Sensor::StarTracker, Sensor::Altimeter, Sensor::Trn, Sensor::Velocimeter] {
        let c = tel.counters[sensor as usize];
        let [used, gated, ambiguous, refused] = obs.decisions[sensor as usize];
        assert_eq!(used, c.accepted, "{sensor:?} used");
        assert_eq!(gated, c.rejected_gate, "{sensor:?} gated");
        assert_eq!(ambiguous, c.unused_ambiguous, "{sensor:?} ambiguous");
        assert_eq!(refused, c.rejected_invalid + c.rejected_time, "{sensor:?} refused");
        assert!(used > 0, "{sensor:?} was used");
    }
    assert_eq!(obs.bad_gains, 0);
    assert_eq!(obs.bad_models, 0);
    // Both model switches, once each, the one of the larger range first.
    let spec = interfaces::errspec::ErrorSpec::from_scenario(&s);
    let expect = if spec.map_switch_range_m > spec.altimeter_near_site_range_m {
        [ModelSwitch::NearMap, ModelSwitch::NearSiteTerrain]
    } else {
        [ModelSwitch::NearSiteTerrain, ModelSwitch::NearMap]
    };
    assert_eq!(obs.switches, expect);
    // PDI: once, at the telemetry's PDI time, with the trigger's range and partials as the
    // great-circle trigger computes them on the estimate guidance used at that frame.
    assert_eq!(obs.pdi.len(), 1);
    let pdi = obs.pdi[0];
    assert_eq!(pdi.time, tel.t_pdi);
    let nav = pdi_nav.expect("PDI");
    let cfg = fsw::config::GncConfig::from_scenario(&s, false);
    let r = interfaces::Vec3::from(nav.r_mci_m);
    let site = interfaces::Vec3::from(nav.r_site_mci_m);
    let expect = fsw::trigger::range(cfg.pdi_trigger, &r, &site, cfg.range_radius_m).expect("a range trigger");
    assert_eq!(pdi.range, Some(expect));
    assert!(expect.rho_m <= cfg.pdi_range_m);
    // Phases in flight order, the first at PDI; a guidance cycle at every phase change and on
    // the rate group in between.
    let order: Vec<Phase> = obs.phases.iter().map(|p| p.2).collect();
    assert_eq!(&order[..4], &[Phase::Braking, Phase::PitchUp, Phase::Approach, Phase::TerminalDescent]);
    assert_eq!(obs.phases[0].0, pdi.time);
    for (t, _, to) in &obs.phases {
        assert!(
            obs.guidance.iter().any(|g| g.time == *t && g.phase == *to),
            "no guidance cycle at the change to {to:?}"
        );
    }
    let expected_cycles = obs.frames.div_ceil(u64::from(cfg.guidance_divider));
    assert!(obs.guidance.len() as u64 >= expected_cycles, "{} cycles for {} frames", obs.guidance.len(), obs.frames);
}
