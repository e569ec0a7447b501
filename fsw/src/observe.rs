//! What the partition reports as it steps: an [`Observer`] that [`Partition::step_observed`]
//! calls at each thing it does that an analysis of the flight software needs to see: the IMU
//! data the filter propagates on, the covariance epochs, the measurement-model switches, every
//! aiding sample's measurement (its Jacobian, noise, gain and what became of it), the guidance
//! cycles, PDI with the trigger's range and partials as the flight computed them, and the phase
//! changes (engine cut-off at touchdown among them).
//!
//! Every method has a no-op default; the flight build steps with [`NoObserver`], whose calls
//! compile to nothing, so the partition stays allocation-free and its cost unchanged. The
//! events borrow the partition's own state (the filter as it stood at that point, the
//! guidance-and-control partition): an observer reads what the flight software did, never
//! re-derives it.
//!
//! [`Partition::step_observed`]: crate::partition::Partition::step_observed

use crate::Vec3;
use crate::gnc::Gnc;
use crate::guidance::GuidanceCmd;
use crate::nav::{Estimate, Filter, ImuData, IntervalState};
use crate::trigger::Range;
use interfaces::conventions::TimeNs;
use interfaces::msgs::{Phase, Sensor};

/// A switch of the filter's measurement models, latched once on the estimated range to the site.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelSwitch {
    /// The altimeter becomes site-relative: the terrain-bias estimate restarts
    /// (`Filter::enter_near_site_terrain`).
    NearSiteTerrain,
    /// The near map takes over: the map-error estimate restarts (`Filter::enter_near_map`).
    NearMap,
}

/// What became of an aiding sample whose measurement model was evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// The gate accepted it and the filter was updated.
    Used,
    /// The chi-square gate refused it (or its innovation covariance was singular: NIS infinite);
    /// the filter is unchanged.
    Gated,
    /// Valid, but its model was ambiguous (the altimeter near the terrain switch range,
    /// `partition::altimeter_model_ambiguous`); not used, the filter is unchanged.
    Ambiguous,
}

/// One aiding measurement as the filter processed it. The observer is called before the
/// update: the filter it is handed is the one the update started from.
#[derive(Clone, Copy, Debug)]
pub struct Measurement<'a> {
    /// The sensor.
    pub sensor: Sensor,
    /// Time the sample was taken.
    pub time: TimeNs,
    /// Dimension (1 or 3).
    pub dim: usize,
    /// Measurement Jacobian `H`, `dim × N`, column-major (`SMatrix::as_slice`).
    pub h: &'a [f64],
    /// The white measurement noise's variance on each axis (`R = r_var I`).
    pub r_var: f64,
    /// The estimate's altitude when the sample was processed \[m\] (the altimeter's noise level
    /// depends on it).
    pub altitude_m: f64,
    /// What the residual is formed against: the predicted tracker attitude `q_tracker_to_mci`,
    /// thesis order `[x y z s]` (star tracker), or the predicted measurement, zero-padded.
    pub predicted: [f64; 4],
    /// Residual, zero-padded (zero for an ambiguous sample: not formed).
    pub residual: [f64; 3],
    /// Normalized innovation squared (NaN for an ambiguous sample).
    pub nis: f64,
    /// What became of it.
    pub decision: Decision,
}

/// A run of the guidance law (its rate group, or a phase change).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuidanceCycle {
    /// Frame time.
    pub time: TimeNs,
    /// Phase the law ran in (after the frame's transitions).
    pub phase: Phase,
    /// The thrust acceleration commanded in the previous frame, body \[m/s²\]: the estimated
    /// acceleration guidance used was built from it (`Gnc::guidance_at`).
    pub last_thrust_body: Vec3,
    /// The command it produced.
    pub command: GuidanceCmd,
}

/// Powered descent initiation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pdi {
    /// The frame at which the trigger fired.
    pub time: TimeNs,
    /// The trigger's range and its partials with respect to the estimated vehicle and site
    /// positions, as the flight computed them (`None` for the time trigger).
    pub range: Option<Range>,
}

/// What an observer of the partition is told. Every method has a no-op default.
pub trait Observer {
    /// A frame was accepted (its time advanced); `filter` is as it stands before the frame's
    /// propagation and `gnc` before its step.
    fn frame_start(&mut self, _time: TimeNs, _filter: &Filter, _gnc: &Gnc<'_>) {}

    /// One step of the frame's propagation (one per frame; more only to bridge a gap; none for
    /// the first frame), after the gyro correction and before the state is propagated: the IMU
    /// data the filter propagates on (after the input checks: the last good sample when this
    /// one was refused), the estimate it propagates from (its body rate the corrected gyro) and
    /// the step \[ns\].
    fn propagation_step(&mut self, _imu: &ImuData, _from: &Estimate, _step_ns: u64) {}

    /// The propagation step just reported ran `held_ns` on held IMU data (a refused or missing
    /// sample, or bridged frames) and the filter took the held-IMU noise for it
    /// ([`crate::nav::Filter::add_unmeasured_motion`]).
    fn imu_held(&mut self, _held_ns: u64) {}

    /// A covariance epoch: `filter` carries the interval's accumulated transition and noise,
    /// just before `P ← Φ P Φᵀ + Q`.
    fn covariance_epoch(&mut self, _filter: &Filter) {}

    /// The frame's propagation is done, before the model switches and measurements.
    fn propagated(&mut self, _filter: &Filter) {}

    /// A measurement-model switch, with the filter just before it.
    fn model_switch(&mut self, _switch: ModelSwitch, _filter: &Filter) {}

    /// A measurement whose model was evaluated, once the filter has processed it: the Kalman
    /// gain it applied (`N × dim`, column-major; empty unless [`Decision::Used`]) and the
    /// filter's interval state (estimate, accumulators, pending gyro-correction rows) as it
    /// stood just before ([`Filter::restore_interval_state`] replays the update from there).
    fn measurement(&mut self, _m: &Measurement<'_>, _gain: &[f64], _before: &IntervalState) {}

    /// An aiding sample refused before its model was evaluated (missing, stale, repeated,
    /// non-finite or implausible): the counter it went to is in the telemetry.
    fn sample_refused(&mut self, _sensor: Sensor, _time: TimeNs) {}

    /// The guidance law ran; `gnc` is the partition after the frame's step.
    fn guidance(&mut self, _cycle: &GuidanceCycle, _gnc: &Gnc<'_>) {}

    /// PDI fired.
    fn pdi(&mut self, _pdi: &Pdi) {}

    /// The phase changed this frame (PDI, the targeted phases' ends, engine cut-off at
    /// touchdown).
    fn phase_change(&mut self, _time: TimeNs, _from: Phase, _to: Phase) {}

    /// A frame was refused for time (not after the last one): nothing was stepped.
    fn frame_refused(&mut self, _time: TimeNs) {}
}

/// The flight build's observer: nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoObserver;

impl Observer for NoObserver {}
