//! The onboard filter: its estimate, covariance and the accumulators of the current covariance
//! interval, the invariant checks, the gyro correction and the resets of the map and terrain
//! states. The time update and the measurement update are its submodules.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
mod measurement_update;
mod time_update;

pub use measurement_update::UpdateOutcome;

use super::covariance_check::{CovarianceFault, Scratch, check_covariance_in, variances_ok};
use super::markov::MarkovModel;
use super::state::{Cov, Estimate, N, NC, NP, idx};
use super::transition::IntervalTransition;
use crate::Vec3;
use core::sync::atomic::{AtomicBool, Ordering};
use interfaces::Mat3;
use interfaces::errmodel::{remove_errors, remove_errors_xi};
use interfaces::errspec::ErrorSpec;
use nalgebra::{SMatrix, SVector};

/// The onboard filter: estimate, covariance and the accumulators of the current covariance
/// interval.
#[derive(Clone, Debug)]
pub struct Filter {
    /// The estimate.
    pub x: Estimate,
    /// Error covariance.
    pub p: Cov,
    model: MarkovModel,
    spec: ErrorSpec,
    /// Stationary covariance of the map error the TRN currently sees (MCI): the far map's until
    /// [`Filter::enter_near_map`], the near map's from then on.
    map_cov: Mat3,
    acc: IntervalTransition,
    acc_d: SVector<f64, NP>,
    /// Variance of the white part of the corrected body rate (gyro noise over one frame).
    rate_noise_var: f64,
    /// ∂e⁻¹/∂ξ̂_gyro of the latest correction whose covariance rows are not yet written.
    pending_rate: Option<SMatrix<f64, 3, 9>>,
    /// Continuous core white-noise intensity accumulated over the interval (diagonal, × Δt).
    acc_qc: SVector<f64, NC>,
    /// Covariance checks that failed (symmetry, finiteness, positive definiteness).
    pub covariance_faults: u32,
    /// Whether the covariance changed (propagation, update, reset) since the last full check.
    changed: bool,
    /// The covariance's diagonal as of the last full check (kept current by the rate-row
    /// writes); read per frame instead of the strided diagonal of `p` while `p` is unchanged.
    diag: [f64; N],
    /// Whether every entry of `diag` is finite and positive, evaluated whenever `diag` is
    /// written (the per-frame check reads it: between writes the answer cannot change).
    diag_ok: bool,
    /// The position, velocity and attitude block of the covariance as of the last full check
    /// (the rate-row writes do not reach it); read per frame by the telemetry while `p` is
    /// unchanged.
    block: [[f64; 9]; 9],
    /// The full check's factorization storage.
    scratch: Scratch,
}

/// What the filter has accumulated over the current covariance interval (the frames' transition,
/// decay and noise, the pending gyro-correction rows) and its estimate: everything its covariance
/// arithmetic reads besides the covariance. An analysis that replays that arithmetic with another
/// covariance and other noise levels on a recorded reference restores it before each propagation,
/// update and reset ([`Filter::interval_state`], [`Filter::restore_interval_state`]).
#[derive(Clone, Copy, Debug)]
pub struct IntervalState {
    x: Estimate,
    acc: IntervalTransition,
    acc_d: SVector<f64, NP>,
    acc_qc: SVector<f64, NC>,
    pending_rate: Option<SMatrix<f64, 3, 9>>,
}

/// `(m + mᵀ) / 2`: exactly symmetric.
fn symmetric(m: &Mat3) -> Mat3 {
    (m + m.transpose()) * 0.5
}

/// Whether a violated navigation invariant panics instead of being counted. Off in every binary;
/// a test process turns it on at run time to stop at a defect where it happens. A run-time switch
/// rather than a cargo feature, so that no build of a binary (not even one made by
/// `cargo test`, which unifies the tests' features into it) behaves differently from another.
static STRICT_INVARIANTS: AtomicBool = AtomicBool::new(false);

/// Makes a violated navigation invariant panic (`true`) or only be counted (`false`, the default)
/// for this whole process. For tests.
pub fn set_strict_invariants(on: bool) {
    STRICT_INVARIANTS.store(on, Ordering::Relaxed);
}

/// Whether [`set_strict_invariants`] is on.
pub fn strict_invariants() -> bool {
    STRICT_INVARIANTS.load(Ordering::Relaxed)
}

impl Filter {
    /// A filter at estimate `x0` with covariance `p0`; `frame_s` is the minor frame.
    pub fn new(x0: Estimate, p0: Cov, spec: &ErrorSpec, frame_s: f64) -> Filter {
        let mut f = Filter {
            x: x0,
            p: p0,
            model: MarkovModel::new(spec).with_frame(frame_s),
            spec: *spec,
            map_cov: symmetric(&spec.far_map_covariance(&interfaces::conventions::enu_axes(&x0.r_site))),
            acc: IntervalTransition::IDENTITY,
            acc_d: SVector::<f64, NP>::repeat(1.0),
            rate_noise_var: spec.gyro.noise * spec.gyro.noise / frame_s,
            pending_rate: None,
            acc_qc: SVector::<f64, NC>::zeros(),
            covariance_faults: 0,
            changed: true,
            diag: [0.0; N],
            diag_ok: false,
            block: [[0.0; 9]; 9],
            scratch: Scratch::new(),
        };
        f.symmetrize();
        f
    }

    /// The Markov model.
    pub fn model(&self) -> &MarkovModel {
        &self.model
    }

    /// Stationary covariance of the map error the TRN currently sees (MCI; the far map's in the
    /// estimated site's local axes at the start, the near map's after [`Filter::enter_near_map`]):
    /// over a covariance interval whose decay factor is `d` the map states take the noise
    /// `(1 − d²) C_map`, the exact discrete noise of a Markov process with that covariance.
    pub fn map_covariance(&self) -> &Mat3 {
        &self.map_cov
    }

    fn symmetrize(&mut self) {
        for i in 0..N {
            for j in 0..i {
                let m = 0.5 * (self.p[(i, j)] + self.p[(j, i)]);
                self.p[(i, j)] = m;
                self.p[(j, i)] = m;
            }
        }
    }

    /// Checks the covariance invariants; a failure is counted (and, in a process that turned
    /// [`set_strict_invariants`] on, panics: it is a defect, not bad data).
    #[allow(clippy::panic)] // Only where strict invariants were asked for: a defect, not bad input.
    pub fn assert_invariants(&mut self) -> Result<(), CovarianceFault> {
        let r = check_covariance_in(&self.p, &mut self.scratch);
        if r.is_err() || !self.x.is_valid() {
            self.covariance_faults = self.covariance_faults.saturating_add(1);
            // A violated invariant is a defect, not bad input: stop loudly where asked to.
            if strict_invariants() {
                panic!("navigation invariant violated: {r:?}, estimate valid: {}", self.x.is_valid());
            }
        }
        r
    }

    /// End-of-frame invariant check: the full check (finite, symmetric, Cholesky) if the
    /// covariance changed this frame, the cheap one otherwise. The covariance is thus verified
    /// symmetric positive definite as it stands at the end of every frame; the per-frame gyro
    /// correction writes the rate rows as a linear function of the gyro rows plus independent
    /// white noise, which preserves positive definiteness by construction.
    pub fn end_of_frame_check(&mut self) -> Result<(), CovarianceFault> {
        if self.changed {
            self.changed = false;
            self.flush_rate_rows();
            for (i, d) in self.diag.iter_mut().enumerate() {
                *d = self.p[(i, i)];
            }
            self.diag_ok = variances_ok(&self.diag);
            self.block = self.read_block();
            self.assert_invariants()
        } else {
            self.assert_invariants_cheap()
        }
    }

    /// The per-frame part of the invariant check (finite estimate and diagonal, unit quaternion;
    /// O(n)). The full check, with the Cholesky factorization, runs after every covariance
    /// propagation and measurement update; between them the covariance is unchanged except for
    /// the rate rows, and the diagonal checked is the one kept since the full check.
    #[allow(clippy::panic)] // Only where strict invariants were asked for: a defect, not bad input.
    pub fn assert_invariants_cheap(&mut self) -> Result<(), CovarianceFault> {
        // The diagonal kept since the full check, as evaluated when it was last written.
        let diag_ok = self.diag_ok;
        if !diag_ok || !self.x.is_valid() {
            self.covariance_faults = self.covariance_faults.saturating_add(1);
            if strict_invariants() {
                panic!(
                    "navigation invariant violated at a frame: diagonal ok {diag_ok}, estimate valid {}",
                    self.x.is_valid()
                );
            }
            return Err(CovarianceFault::NonFinite);
        }
        Ok(())
    }

    /// The interval's accumulators and the estimate, as they stand.
    pub fn interval_state(&self) -> IntervalState {
        IntervalState {
            x: self.x,
            acc: self.acc,
            acc_d: self.acc_d,
            acc_qc: self.acc_qc,
            pending_rate: self.pending_rate,
        }
    }

    /// Replaces the interval's accumulators and the estimate by `s` (the covariance is kept).
    pub fn restore_interval_state(&mut self, s: &IntervalState) {
        self.x = s.x;
        self.acc = s.acc;
        self.acc_d = s.acc_d;
        self.acc_qc = s.acc_qc;
        self.pending_rate = s.pending_rate;
    }

    /// Gyro correction (Eqs. 3.68-3.73): the body-rate estimate becomes the compensated gyro
    /// (every frame), and its error `δω = −E_ξ(ω̂) δξ_gyro + η` is written into the covariance
    /// rows of the rate before the covariance is next used (propagation, update, reset: between
    /// uses the gyro rows do not change, so writing the latest correction then is the same as
    /// writing every one).
    pub fn gyro_correction(&mut self, omega_raw: &Vec3) {
        self.pending_rate = Some(remove_errors_xi(omega_raw, &self.x.gyro));
        self.x.omega = remove_errors(omega_raw, &self.x.gyro);
    }

    /// The covariance, with any pending rate rows written.
    pub fn covariance(&mut self) -> &Cov {
        self.flush_rate_rows();
        &self.p
    }

    /// Diagonal of the covariance as it stands, with any pending rate rows taken into account
    /// (what [`Filter::covariance`] would show, without writing them).
    pub fn diagonal(&self) -> [f64; N] {
        let mut d = [0.0; N];
        self.diagonal_into(&mut d);
        d
    }

    /// [`Filter::diagonal`] written into `d` (the telemetry's own array: no copy per frame).
    pub fn diagonal_into(&self, d: &mut [f64; N]) {
        if self.changed {
            for (i, v) in d.iter_mut().enumerate() {
                *v = self.p[(i, i)];
            }
        } else {
            *d = self.diag;
        }
        if let Some(e) = self.pending_rate {
            // Only the diagonal of e P_gg eᵀ: row i of (e P_gg) against row i of e, summed in the
            // order the full product would sum it.
            let ep = e * self.p.fixed_view::<9, 9>(idx::GYRO, idx::GYRO);
            for i in 0..3 {
                let mut w = ep[(i, 0)] * e[(i, 0)];
                for k in 1..9 {
                    w += ep[(i, k)] * e[(i, k)];
                }
                d[idx::RATE + i] = w + self.rate_noise_var;
            }
        }
    }

    /// The position, velocity and attitude block of the covariance as it stands (`[i][j]` is
    /// the entry of states `POS + i`, `POS + j`).
    pub fn pos_vel_att_block(&self) -> [[f64; 9]; 9] {
        if self.changed { self.read_block() } else { self.block }
    }

    fn read_block(&self) -> [[f64; 9]; 9] {
        let mut block = [[0.0; 9]; 9];
        for (i, row) in block.iter_mut().enumerate() {
            for (j, c) in row.iter_mut().enumerate() {
                *c = self.p[(idx::POS + i, idx::POS + j)];
            }
        }
        block
    }

    fn flush_rate_rows(&mut self) {
        let Some(e) = self.pending_rate.take() else { return };
        let rows = e * self.p.fixed_view::<9, N>(idx::GYRO, 0);
        for j in 0..N {
            for i in 0..3 {
                self.p[(idx::RATE + i, j)] = rows[(i, j)];
                self.p[(j, idx::RATE + i)] = rows[(i, j)];
            }
        }
        let ww = rows.fixed_view::<3, 9>(0, idx::GYRO) * e.transpose();
        for i in 0..3 {
            for j in 0..3 {
                let n = if i == j { self.rate_noise_var } else { 0.0 };
                self.p[(idx::RATE + i, idx::RATE + j)] = 0.5 * (ww[(i, j)] + ww[(j, i)]) + n;
            }
            self.diag[idx::RATE + i] = self.p[(idx::RATE + i, idx::RATE + i)];
        }
        self.diag_ok = variances_ok(&self.diag);
    }

    fn clear_rows(&mut self, first: usize, k: usize) {
        self.flush_rate_rows();
        for i in first..first + k {
            for j in 0..N {
                self.p[(i, j)] = 0.0;
                self.p[(j, i)] = 0.0;
            }
        }
    }

    /// The altimeter becomes site-relative ([`ErrorSpec::altimeter_site_relative`]): the
    /// terrain-bias estimate restarts with the near-site terrain's variance
    /// ([`ErrorSpec::near_terrain_variance`]).
    pub fn enter_near_site_terrain(&mut self) {
        self.reset_terrain(self.spec.near_terrain_variance());
    }

    /// The near map takes over ([`ErrorSpec::near_map`]): the map-error estimate restarts with
    /// the near map's covariance in the estimated site's local axes
    /// ([`ErrorSpec::near_map_covariance`]).
    pub fn enter_near_map(&mut self) {
        let cov = self.spec.near_map_covariance(&interfaces::conventions::enu_axes(&self.x.r_site));
        self.reset_map(&cov);
    }

    /// The near map takes over: the map-error estimate restarts at zero with covariance `cov`
    /// (MCI) and no correlations with the rest of the state, and `cov` is the map error's
    /// stationary covariance from now on.
    pub fn reset_map(&mut self, cov: &Mat3) {
        self.clear_rows(idx::MAP, 3);
        self.p.fixed_view_mut::<3, 3>(idx::MAP, idx::MAP).copy_from(cov);
        self.map_cov = symmetric(cov);
        self.x.map = Vec3::zeros();
        self.symmetrize();
        self.changed = true;
    }

    /// The altimeter becomes site-relative: the terrain-bias estimate restarts at zero with
    /// variance `var` and no correlations, and from now on it is a random constant of that σ
    /// (the surveyed terrain at the site does not decorrelate along the track as the far terrain
    /// does; the plant's near-site terrain bias is one draw).
    pub fn reset_terrain(&mut self, var: f64) {
        self.clear_rows(idx::TERRAIN, 1);
        self.p[(idx::TERRAIN, idx::TERRAIN)] = var;
        self.x.alt.z = 0.0;
        self.model.set_constant(idx::TERRAIN - NC, libm::sqrt(var));
        self.changed = true;
    }
}
