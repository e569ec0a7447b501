//! Onboard navigation: a continuous-discrete extended Kalman filter in error-state form over the
//! filter state of thesis Table 3.1 (unused slots dropped, 82 states).
//!
//! # State and error definitions
//!
//! The estimate ([`Estimate`]) holds the full nonlinear state; the covariance is that of the error
//! `δx = x_true ⊖ x̂`: additive for every vector and parameter, and body-side for attitude,
//! `q_true = q̂ · exp(δθ)` (thesis Eq. 3.28). Index layout ([`idx`]): the 16 "core" states that
//! have dynamics first (site, position, velocity, attitude, rate, ΔV), then the 66 Markov
//! parameters (map error, gyro ξ, star-tracker alignment, torquer ξ, thrust ξ, velocimeter ξ,
//! TRN ξ, accelerometer ξ, altimeter scale/bias/terrain, gravity disturbance).
//!
//! # Rate groups
//!
//! * every minor frame (50 Hz): the state is propagated with the compensated IMU increments
//!   (Eqs. 3.51-3.57, 3.64), the gyro correction of Eqs. 3.68-3.73 is applied to state and
//!   covariance, and the frame's transition matrix and process noise are accumulated in block
//!   form (16×16 core, 16×12 coupling to the accelerometer ξ and g_d, 66 diagonal Markov
//!   factors); the frame's transition is the exact Jacobian of the frame's propagation;
//! * every `covariance_divider` frames (1 s): `P ← Φ P Φᵀ + Q` with the accumulated blocks. The
//!   Markov factors are the exact `exp(−∫λ dt)` (Eqs. 3.35-3.43; λ = v⊥/d for distance-correlated
//!   parameters) and their noise the exact `σ²(1 − exp(−2∫λ dt))`;
//! * measurement updates (Joseph form, Eq. 2.44, evaluated in factored O(n²m) form) when a sample
//!   arrives; sensor periods are multiples of the covariance period, so they fall on its epochs.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert below) and loop bounds ≤ N.
use crate::Vec3;
use interfaces::constants::{OMEGA_MOON_RAD_S, R_MOON_M};
use interfaces::conventions::{omega_moon_mci, skew};
use interfaces::errmodel::{ErrorParams, apply_errors, e_xi_at, remove_errors, remove_errors_xi};
use interfaces::errspec::{ErrorSpec, MarkovSpec};
use interfaces::{Mat3, Quat};
use nalgebra::{SMatrix, SVector};

/// Number of filter states.
pub const N: usize = 82;
/// Number of core (dynamic) states.
pub const NC: usize = 16;
/// Number of Markov parameter states.
pub const NP: usize = N - NC;

/// State indices.
pub mod idx {
    /// Landing-site position, MCI.
    pub const SITE: usize = 0;
    /// Vehicle position, MCI.
    pub const POS: usize = 3;
    /// Vehicle velocity, MCI.
    pub const VEL: usize = 6;
    /// Attitude error, body.
    pub const ATT: usize = 9;
    /// Body rate.
    pub const RATE: usize = 12;
    /// ΔV.
    pub const DV: usize = 15;
    /// Map error, MCI.
    pub const MAP: usize = 16;
    /// Gyro scale, misalignment, bias.
    pub const GYRO: usize = 19;
    /// Star-tracker alignment.
    pub const STAR: usize = 28;
    /// Torquer scale, misalignment, bias.
    pub const TORQ: usize = 31;
    /// Thrust scale, misalignment, bias.
    pub const THR: usize = 40;
    /// Velocimeter scale, misalignment, bias.
    pub const VELM: usize = 49;
    /// TRN scale, misalignment, bias.
    pub const TRN: usize = 58;
    /// Accelerometer scale, misalignment, bias.
    pub const ACC: usize = 67;
    /// Altimeter scale.
    pub const ALT_SCALE: usize = 76;
    /// Altimeter bias.
    pub const ALT_BIAS: usize = 77;
    /// Altimeter terrain bias.
    pub const TERRAIN: usize = 78;
    /// Gravity disturbance, MCI.
    pub const GD: usize = 79;
}

const _: () = assert!(idx::GD + 3 == N && idx::MAP == NC && idx::DV + 1 == NC);

/// Covariance matrix.
pub type Cov = SMatrix<f64, N, N>;
/// Error-state vector.
pub type ErrVec = SVector<f64, N>;
/// Core-block matrix.
pub type CoreMat = SMatrix<f64, NC, NC>;
/// Number of parameters the core dynamics depend on: the accelerometer ξ (9) and g_d (3).
pub const NK: usize = 12;
/// Core-to-coupled-parameter matrix.
pub type Coupling = SMatrix<f64, NC, NK>;
/// The state indices of the coupled parameters, in coupling-column order.
pub const COUPLED: [usize; NK] = [
    idx::ACC,
    idx::ACC + 1,
    idx::ACC + 2,
    idx::ACC + 3,
    idx::ACC + 4,
    idx::ACC + 5,
    idx::ACC + 6,
    idx::ACC + 7,
    idx::ACC + 8,
    idx::GD,
    idx::GD + 1,
    idx::GD + 2,
];

/// The full estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Site position, MCI \[m\].
    pub r_site: Vec3,
    /// Map error, MCI \[m\].
    pub map: Vec3,
    /// Position, MCI \[m\].
    pub r: Vec3,
    /// Velocity, MCI \[m/s\].
    pub v: Vec3,
    /// Attitude, body → MCI.
    pub q: Quat,
    /// Body rate (the corrected gyro) \[rad/s\].
    pub omega: Vec3,
    /// Gyro ξ̂.
    pub gyro: ErrorParams,
    /// Star-tracker alignment \[rad\].
    pub star: Vec3,
    /// Torquer ξ̂.
    pub torq: ErrorParams,
    /// Thrust ξ̂.
    pub thr: ErrorParams,
    /// Velocimeter ξ̂.
    pub velm: ErrorParams,
    /// TRN ξ̂.
    pub trn: ErrorParams,
    /// Accelerometer ξ̂.
    pub acc: ErrorParams,
    /// Altimeter scale, bias \[m\], terrain bias \[m\].
    pub alt: Vec3,
    /// Gravity disturbance, MCI \[m/s²\].
    pub g_d: Vec3,
    /// ΔV \[m/s\].
    pub dv: f64,
}

fn seg3(x: &ErrVec, i: usize) -> Vec3 {
    Vec3::new(x[i], x[i + 1], x[i + 2])
}

fn add_params(p: &mut ErrorParams, x: &ErrVec, i: usize) {
    p.scale += seg3(x, i);
    p.misalignment += seg3(x, i + 3);
    p.bias += seg3(x, i + 6);
}

fn put3(x: &mut ErrVec, i: usize, v: &Vec3) {
    x[i] = v.x;
    x[i + 1] = v.y;
    x[i + 2] = v.z;
}

fn put_params(x: &mut ErrVec, i: usize, p: &ErrorParams) {
    put3(x, i, &p.scale);
    put3(x, i + 3, &p.misalignment);
    put3(x, i + 6, &p.bias);
}

impl Estimate {
    /// `self ⊕ dx`: additive everywhere, body-side rotation for attitude.
    pub fn inject(&mut self, dx: &ErrVec) {
        self.r_site += seg3(dx, idx::SITE);
        self.r += seg3(dx, idx::POS);
        self.v += seg3(dx, idx::VEL);
        self.q *= Quat::from_scaled_axis(seg3(dx, idx::ATT));
        self.omega += seg3(dx, idx::RATE);
        self.dv += dx[idx::DV];
        self.map += seg3(dx, idx::MAP);
        add_params(&mut self.gyro, dx, idx::GYRO);
        self.star += seg3(dx, idx::STAR);
        add_params(&mut self.torq, dx, idx::TORQ);
        add_params(&mut self.thr, dx, idx::THR);
        add_params(&mut self.velm, dx, idx::VELM);
        add_params(&mut self.trn, dx, idx::TRN);
        add_params(&mut self.acc, dx, idx::ACC);
        self.alt += seg3(dx, idx::ALT_SCALE);
        self.g_d += seg3(dx, idx::GD);
    }

    /// `self ⊖ other`: the error vector that `other.inject` would need to reach `self`.
    pub fn minus(&self, other: &Estimate) -> ErrVec {
        let mut x = ErrVec::zeros();
        put3(&mut x, idx::SITE, &(self.r_site - other.r_site));
        put3(&mut x, idx::POS, &(self.r - other.r));
        put3(&mut x, idx::VEL, &(self.v - other.v));
        put3(&mut x, idx::ATT, &(other.q.inverse() * self.q).scaled_axis());
        put3(&mut x, idx::RATE, &(self.omega - other.omega));
        x[idx::DV] = self.dv - other.dv;
        put3(&mut x, idx::MAP, &(self.map - other.map));
        let d = |a: &ErrorParams, b: &ErrorParams| ErrorParams {
            scale: a.scale - b.scale,
            misalignment: a.misalignment - b.misalignment,
            bias: a.bias - b.bias,
        };
        put_params(&mut x, idx::GYRO, &d(&self.gyro, &other.gyro));
        put3(&mut x, idx::STAR, &(self.star - other.star));
        put_params(&mut x, idx::TORQ, &d(&self.torq, &other.torq));
        put_params(&mut x, idx::THR, &d(&self.thr, &other.thr));
        put_params(&mut x, idx::VELM, &d(&self.velm, &other.velm));
        put_params(&mut x, idx::TRN, &d(&self.trn, &other.trn));
        put_params(&mut x, idx::ACC, &d(&self.acc, &other.acc));
        put3(&mut x, idx::ALT_SCALE, &(self.alt - other.alt));
        put3(&mut x, idx::GD, &(self.g_d - other.g_d));
        x
    }

    /// Whether every component is finite and the quaternion is a unit quaternion.
    pub fn is_valid(&self) -> bool {
        // Branch-free folds (the same work every frame, and they vectorize).
        let finite = |acc: bool, v: &Vec3| acc & v.x.is_finite() & v.y.is_finite() & v.z.is_finite();
        let v = [self.r_site, self.map, self.r, self.v, self.omega, self.star, self.alt, self.g_d];
        let p = [self.gyro, self.torq, self.thr, self.velm, self.trn, self.acc];
        let vectors_ok = v.iter().fold(true, finite);
        let params_ok = p.iter().fold(true, |acc, e| finite(finite(finite(acc, &e.scale), &e.misalignment), &e.bias));
        vectors_ok & params_ok & self.dv.is_finite() & ((self.q.norm() - 1.0).abs() < 1e-9)
    }
}

/// Compensated IMU data for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuData {
    /// Raw average body rate ω̃ = Δθ/Δt \[rad/s\].
    pub omega_raw: Vec3,
    /// Raw average specific force ã = Δv/Δt \[m/s²\].
    pub accel_raw: Vec3,
    /// Whether the main engine was commanded on over the frame. ΔV̂ integrates the corrected
    /// acceleration only then (Eq. 5.15 during powered flight): during the coast the corrected
    /// accelerometer reads bias residual and noise, whose magnitude would otherwise accumulate
    /// (about 1.7 m/s over the baseline's 55-minute coast).
    pub engine_on: bool,
}

/// Two-body gravity −μ r/r³.
fn gravity(r: &Vec3) -> Vec3 {
    crate::control::gravity(r)
}

/// Surface speed v⊥ (Eq. 3.40/3.76) \[m/s\].
pub fn surface_speed(r: &Vec3, v: &Vec3) -> f64 {
    interfaces::conventions::horizontal_surface_speed(r, v)
}

/// Decay rates λ of the 66 Markov parameters at surface speed `v_surf` \[1/s\], and their σ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkovModel {
    specs: [MarkovSpec; NP],
    /// `exp(−Δt/τ)` of the time-correlated parameters for the frame `cached_dt` (NaN for the
    /// distance-correlated ones, whose rate depends on the surface speed).
    cached: [f64; NP],
    cached_dt: f64,
    /// The Moon's rotation about MCI z over `cached_dt` (the site's motion over one frame).
    cached_rz: Mat3,
}

impl MarkovModel {
    /// The filter's parameter model (the same error specification the plant draws from).
    pub fn new(spec: &ErrorSpec) -> MarkovModel {
        let c = MarkovSpec { sigma: 0.0, corr: interfaces::errspec::Corr::Constant };
        let mut specs = [c; NP];
        let mut put = |i: usize, m: MarkovSpec| {
            for k in 0..3 {
                if let Some(s) = specs.get_mut(i - NC + k) {
                    *s = m;
                }
            }
        };
        let dev = |put: &mut dyn FnMut(usize, MarkovSpec), i: usize, d: &interfaces::errspec::DeviceSpec| {
            put(i, d.scale);
            put(i + 3, d.misalignment);
            put(i + 6, d.bias);
        };
        // Map error: a random constant per map; its σ is the far map's horizontal (the initial
        // covariance sets the horizontal/vertical shape).
        put(idx::MAP, MarkovSpec { sigma: spec.map_far_m[0], corr: interfaces::errspec::Corr::Constant });
        dev(&mut put, idx::GYRO, &spec.gyro);
        put(idx::STAR, spec.star_tracker_alignment);
        dev(&mut put, idx::TORQ, &spec.torquer);
        dev(&mut put, idx::THR, &spec.thrust);
        dev(&mut put, idx::VELM, &spec.velocimeter);
        dev(&mut put, idx::TRN, &spec.trn);
        dev(&mut put, idx::ACC, &spec.accel);
        put(idx::GD, spec.g_d);
        if let Some(s) = specs.get_mut(idx::ALT_SCALE - NC) {
            *s = spec.alt_scale;
        }
        if let Some(s) = specs.get_mut(idx::ALT_BIAS - NC) {
            *s = spec.alt_bias;
        }
        if let Some(s) = specs.get_mut(idx::TERRAIN - NC) {
            *s = spec.terrain;
        }
        MarkovModel { specs, cached: [f64::NAN; NP], cached_dt: f64::NAN, cached_rz: Mat3::identity() }
    }

    /// The same model with the time-correlated decay factors precomputed for frames of `dt`.
    pub fn with_frame(mut self, dt: f64) -> MarkovModel {
        for (c, s) in self.cached.iter_mut().zip(self.specs.iter()) {
            *c = match s.corr {
                interfaces::errspec::Corr::Distance(_) => f64::NAN,
                _ => libm::exp(-s.rate(0.0) * dt),
            };
        }
        self.cached_dt = dt;
        self.cached_rz = moon_rotation(dt);
        self
    }

    /// Parameter `j` (0-based within the parameters) becomes a random constant of σ `sigma`.
    pub fn set_constant(&mut self, j: usize, sigma: f64) {
        if let (Some(s), Some(c)) = (self.specs.get_mut(j), self.cached.get_mut(j)) {
            *s = MarkovSpec { sigma, corr: interfaces::errspec::Corr::Constant };
            *c = 1.0;
        }
    }

    /// The Moon's rotation about MCI z over `dt` (cached for the frame).
    pub fn moon_rotation(&self, dt: f64) -> Mat3 {
        if dt == self.cached_dt { self.cached_rz } else { moon_rotation(dt) }
    }

    /// Decay factors `exp(−λ_j Δt)` of every parameter over `dt` at surface speed `v_surf`
    /// (the same values as [`MarkovModel::decay`], the cached ones copied in one go).
    pub fn decays(&self, v_surf: f64, dt: f64) -> SVector<f64, NP> {
        if dt != self.cached_dt {
            return SVector::<f64, NP>::from_fn(|j, _| self.decay(j, v_surf, dt));
        }
        let mut d = self.cached;
        for (j, c) in d.iter_mut().enumerate() {
            if c.is_nan() {
                *c = libm::exp(-self.rate(j, v_surf) * dt);
            }
        }
        SVector::<f64, NP>::from(d)
    }

    /// Decay factor `exp(−λ_j Δt)` of parameter `j` over `dt` at surface speed `v_surf`.
    pub fn decay(&self, j: usize, v_surf: f64, dt: f64) -> f64 {
        match self.cached.get(j) {
            Some(c) if !c.is_nan() && dt == self.cached_dt => *c,
            _ => libm::exp(-self.rate(j, v_surf) * dt),
        }
    }

    /// The specification of parameter `j` (0-based within the parameters).
    pub fn spec(&self, j: usize) -> Option<MarkovSpec> {
        self.specs.get(j).copied()
    }

    /// Steady-state σ of parameter `j` (0-based within the parameters).
    pub fn sigma(&self, j: usize) -> f64 {
        self.specs.get(j).map_or(0.0, |s| s.sigma)
    }

    /// Decay rate of parameter `j` at surface speed `v_surf`.
    pub fn rate(&self, j: usize, v_surf: f64) -> f64 {
        self.specs.get(j).map_or(0.0, |s| s.rate(v_surf))
    }
}

/// The Moon's rotation about MCI z over `dt` seconds.
fn moon_rotation(dt: f64) -> Mat3 {
    let ang = OMEGA_MOON_RAD_S * dt;
    Mat3::new(libm::cos(ang), -libm::sin(ang), 0.0, libm::sin(ang), libm::cos(ang), 0.0, 0.0, 0.0, 1.0)
}

/// The parts of one frame's propagation that its transition uses too, computed once per frame.
#[derive(Clone, Copy, Debug)]
struct FrameKinematics {
    /// Corrected specific force, body.
    a_c: Vec3,
    /// `exp(ω̂ Δt/2)`.
    q_half: Quat,
    /// `exp(ω̂ Δt)`.
    q_step: Quat,
    /// Specific force at the mid-frame attitude, MCI.
    a_i: Vec3,
    /// Midpoint position.
    r_mid: Vec3,
}

impl FrameKinematics {
    fn new(x: &Estimate, imu: &ImuData, dt: f64) -> FrameKinematics {
        let a_c = remove_errors(&imu.accel_raw, &x.acc);
        let q_half = Quat::from_scaled_axis(x.omega * (dt * 0.5));
        let a_i = (x.q * q_half) * a_c;
        // Midpoint (RK2) translation: gravity at the midpoint position.
        let r_mid = x.r + x.v * (dt * 0.5) + (gravity(&x.r) + x.g_d + a_i) * (dt * dt * 0.125);
        FrameKinematics { a_c, q_half, q_step: Quat::from_scaled_axis(x.omega * dt), a_i, r_mid }
    }
}

/// Propagates the estimate over one frame of `dt` seconds with compensated IMU data (Eqs. 3.49,
/// 3.51-3.57, 3.64, 3.74-3.76, 5.14-5.15). The body rate is the one in the estimate (the gyro
/// correction of Eq. 3.68 is a separate step, [`Filter::gyro_correction`]; Eq. 3.70 holds in
/// between). The surface speed `v_surf` that sets the distance-correlated decay rates is an input
/// evaluated at the frame start (the equivalent time constants of Eq. 3.43), so the parameters'
/// decay does not depend on the state being propagated; that is the function
/// [`frame_transition`] linearizes.
pub fn propagate_state(x: &mut Estimate, imu: &ImuData, model: &MarkovModel, dt: f64, v_surf: f64) {
    let d = model.decays(v_surf, dt);
    let k = FrameKinematics::new(x, imu, dt);
    propagate_state_decaying(x, imu, dt, &d, &model.moon_rotation(dt), &k);
}

/// [`propagate_state`] with the parameters' decay factors over the frame given (`d[j]` for
/// parameter `j`), the Moon's rotation over the frame `rz` and the frame's kinematics `k` (of
/// `x` as it stands).
fn propagate_state_decaying(
    x: &mut Estimate,
    imu: &ImuData,
    dt: f64,
    d: &SVector<f64, NP>,
    rz: &Mat3,
    k: &FrameKinematics,
) {
    let (a_c, a_i) = (k.a_c, k.a_i);
    let v_new = x.v + (a_i + gravity(&k.r_mid) + x.g_d) * dt;
    x.r += (x.v + v_new) * (dt * 0.5);
    x.v = v_new;
    x.q *= k.q_step;
    x.q.renormalize();
    x.r_site = rz * x.r_site;
    if imu.engine_on {
        x.dv += a_c.norm() * dt;
    }
    // Markov parameters decay exactly (Eq. 3.74-3.75).
    let decay = |j: usize| d[j - NC];
    let scale3 = |v: &mut Vec3, i: usize| {
        for k in 0..3 {
            v[k] *= decay(i + k);
        }
    };
    scale3(&mut x.map, idx::MAP);
    let scale_p = |e: &mut ErrorParams, i: usize| {
        for k in 0..3 {
            e.scale[k] *= decay(i + k);
            e.misalignment[k] *= decay(i + 3 + k);
            e.bias[k] *= decay(i + 6 + k);
        }
    };
    scale_p(&mut x.gyro, idx::GYRO);
    scale3(&mut x.star, idx::STAR);
    scale_p(&mut x.torq, idx::TORQ);
    scale_p(&mut x.thr, idx::THR);
    scale_p(&mut x.velm, idx::VELM);
    scale_p(&mut x.trn, idx::TRN);
    scale_p(&mut x.acc, idx::ACC);
    scale3(&mut x.alt, idx::ALT_SCALE);
    scale3(&mut x.g_d, idx::GD);
}

/// The non-identity 3×3 blocks of one frame's core transition `A` (see [`frame_transition`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoreTransition {
    ss: Mat3,
    pp: Mat3,
    pv: Mat3,
    pa: Mat3,
    pr: Mat3,
    vp: Mat3,
    vv: Mat3,
    va: Mat3,
    vr: Mat3,
    aa: Mat3,
    ar: Mat3,
}

impl CoreTransition {
    /// `(A − I) m` for a matrix whose rows are core states, by blocks.
    fn delta<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        let row = |i: usize| m.fixed_rows::<3>(i).into_owned();
        let (s, p, v, a, r) = (row(idx::SITE), row(idx::POS), row(idx::VEL), row(idx::ATT), row(idx::RATE));
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<3>(idx::SITE).copy_from(&(self.ss * s));
        out.fixed_rows_mut::<3>(idx::POS).copy_from(&(self.pp * p + self.pv * v + self.pa * a + self.pr * r));
        out.fixed_rows_mut::<3>(idx::VEL).copy_from(&(self.vp * p + self.vv * v + self.va * a + self.vr * r));
        out.fixed_rows_mut::<3>(idx::ATT).copy_from(&(self.aa * a + self.ar * r));
        out
    }

    /// `A m`.
    pub fn apply<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        m + self.delta(m)
    }

    /// `A` as a dense matrix.
    pub fn dense(&self) -> CoreMat {
        self.apply(&CoreMat::identity())
    }
}

/// The product of the frame transitions of the current covariance interval, `Φ = Φ_k ⋯ Φ_1`, kept
/// in the block structure every frame's transition has and every product of them keeps: the core
/// rows of `A` (see [`CoreTransition`]) couple the site to itself, position and velocity to
/// position, velocity, attitude and rate, attitude to attitude and rate; the rate and ΔV rows are
/// the identity; the coupled parameters ([`COUPLED`]) reach position, velocity and ΔV only. The
/// zero blocks are not stored and not multiplied (a third of the work of dense 16 × 16 and 16 × 12
/// products per frame).
#[derive(Clone, Copy, Debug)]
struct IntervalTransition {
    /// Site ← site.
    ss: Mat3,
    /// [position; velocity] ← [position; velocity].
    u: SMatrix<f64, 6, 6>,
    /// [position; velocity] ← [attitude; rate].
    v: SMatrix<f64, 6, 6>,
    /// Attitude ← attitude.
    w1: Mat3,
    /// Attitude ← rate.
    w2: Mat3,
    /// [position; velocity] ← coupled parameters.
    b_pv: SMatrix<f64, 6, NK>,
    /// ΔV ← coupled parameters.
    b_dv: SMatrix<f64, 1, NK>,
}

impl IntervalTransition {
    const IDENTITY: IntervalTransition = IntervalTransition {
        ss: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        u: SMatrix::<f64, 6, 6>::from_array_storage(nalgebra::ArrayStorage([
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        ])),
        v: SMatrix::<f64, 6, 6>::from_array_storage(nalgebra::ArrayStorage([[0.0; 6]; 6])),
        w1: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        w2: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        b_pv: SMatrix::<f64, 6, NK>::from_array_storage(nalgebra::ArrayStorage([[0.0; 6]; NK])),
        b_dv: SMatrix::<f64, 1, NK>::from_array_storage(nalgebra::ArrayStorage([[0.0; 1]; NK])),
    };

    /// `Φ ← Φ_k Φ` for a frame with core transition `tr` and coupling `b` (whose columns act on
    /// the coupled parameters as they stand at the frame start, i.e. after the interval's decay
    /// so far, `decayed`).
    fn push(&mut self, tr: &CoreTransition, b: &Coupling, decayed: &[f64; NK]) {
        let mut x = SMatrix::<f64, 6, 6>::zeros();
        let mut y = SMatrix::<f64, 6, 6>::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&tr.pp);
        x.fixed_view_mut::<3, 3>(0, 3).copy_from(&tr.pv);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&tr.vp);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&tr.vv);
        y.fixed_view_mut::<3, 3>(0, 0).copy_from(&tr.pa);
        y.fixed_view_mut::<3, 3>(0, 3).copy_from(&tr.pr);
        y.fixed_view_mut::<3, 3>(3, 0).copy_from(&tr.va);
        y.fixed_view_mut::<3, 3>(3, 3).copy_from(&tr.vr);
        let ya = y.fixed_columns::<3>(0);
        let yr = y.fixed_columns::<3>(3);
        let mut yw = SMatrix::<f64, 6, 6>::zeros();
        yw.fixed_columns_mut::<3>(0).copy_from(&(ya * self.w1));
        yw.fixed_columns_mut::<3>(3).copy_from(&(ya * self.w2 + yr));
        self.v += x * self.v + yw;
        self.u += x * self.u;
        self.w2 += tr.aa * self.w2 + tr.ar;
        self.w1 += tr.aa * self.w1;
        self.ss += tr.ss * self.ss;
        let mut bd_pv = SMatrix::<f64, 6, NK>::zeros();
        let mut bd_dv = SMatrix::<f64, 1, NK>::zeros();
        for (c, &f) in decayed.iter().enumerate() {
            for r in 0..3 {
                bd_pv[(r, c)] = b[(idx::POS + r, c)] * f;
                bd_pv[(3 + r, c)] = b[(idx::VEL + r, c)] * f;
            }
            bd_dv[(0, c)] = b[(idx::DV, c)] * f;
        }
        self.b_pv += x * self.b_pv + bd_pv;
        self.b_dv += bd_dv;
    }

    /// `A m` for a matrix whose rows are core states, by the blocks `A` has.
    fn a_mul<const C: usize>(&self, m: &SMatrix<f64, NC, C>) -> SMatrix<f64, NC, C> {
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<3>(idx::SITE).copy_from(&(self.ss * m.fixed_rows::<3>(idx::SITE)));
        let pv = self.u * m.fixed_rows::<6>(idx::POS) + self.v * m.fixed_rows::<6>(idx::ATT);
        out.fixed_rows_mut::<6>(idx::POS).copy_from(&pv);
        let att = self.w1 * m.fixed_rows::<3>(idx::ATT) + self.w2 * m.fixed_rows::<3>(idx::RATE);
        out.fixed_rows_mut::<3>(idx::ATT).copy_from(&att);
        out.fixed_rows_mut::<4>(idx::RATE).copy_from(&m.fixed_rows::<4>(idx::RATE));
        out
    }

    /// `B m` for a matrix whose rows are the coupled parameters (only the position, velocity and
    /// ΔV rows of `B` are non-zero).
    fn b_mul<const C: usize>(&self, m: &SMatrix<f64, NK, C>) -> SMatrix<f64, NC, C> {
        let mut out = SMatrix::<f64, NC, C>::zeros();
        out.fixed_rows_mut::<6>(idx::POS).copy_from(&(self.b_pv * m));
        out.fixed_rows_mut::<1>(idx::DV).copy_from(&(self.b_dv * m));
        out
    }

    /// The core transition and the coupling as dense matrices.
    fn dense(&self) -> (CoreMat, Coupling) {
        let mut a = CoreMat::zeros();
        a.fixed_view_mut::<3, 3>(idx::SITE, idx::SITE).copy_from(&self.ss);
        a.fixed_view_mut::<3, 3>(idx::POS, idx::POS).copy_from(&self.u.fixed_view::<3, 3>(0, 0));
        a.fixed_view_mut::<3, 3>(idx::POS, idx::VEL).copy_from(&self.u.fixed_view::<3, 3>(0, 3));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::POS).copy_from(&self.u.fixed_view::<3, 3>(3, 0));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::VEL).copy_from(&self.u.fixed_view::<3, 3>(3, 3));
        a.fixed_view_mut::<3, 3>(idx::POS, idx::ATT).copy_from(&self.v.fixed_view::<3, 3>(0, 0));
        a.fixed_view_mut::<3, 3>(idx::POS, idx::RATE).copy_from(&self.v.fixed_view::<3, 3>(0, 3));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::ATT).copy_from(&self.v.fixed_view::<3, 3>(3, 0));
        a.fixed_view_mut::<3, 3>(idx::VEL, idx::RATE).copy_from(&self.v.fixed_view::<3, 3>(3, 3));
        a.fixed_view_mut::<3, 3>(idx::ATT, idx::ATT).copy_from(&self.w1);
        a.fixed_view_mut::<3, 3>(idx::ATT, idx::RATE).copy_from(&self.w2);
        for k in 0..3 {
            a[(idx::RATE + k, idx::RATE + k)] = 1.0;
        }
        a[(idx::DV, idx::DV)] = 1.0;
        let mut b = Coupling::zeros();
        b.fixed_rows_mut::<3>(idx::POS).copy_from(&self.b_pv.fixed_rows::<3>(0));
        b.fixed_rows_mut::<3>(idx::VEL).copy_from(&self.b_pv.fixed_rows::<3>(3));
        b.fixed_rows_mut::<1>(idx::DV).copy_from(&self.b_dv);
        (a, b)
    }
}

/// Right Jacobian of the rotation vector: `exp(φ + δ) = exp(φ) exp(J_r(φ) δ)` to first order in δ.
fn right_jacobian(phi: &Vec3) -> Mat3 {
    let t = phi.norm();
    let k = skew(phi);
    if t < 1e-4 {
        // Series to the terms the frame's |φ| ≤ 2e-3 can see (next term ~t⁴/120 ≈ 1e-13).
        return Mat3::identity() - k * 0.5 + k * k * (1.0 / 6.0);
    }
    Mat3::identity() - k * ((1.0 - libm::cos(t)) / (t * t)) + k * k * ((t - libm::sin(t)) / (t * t * t))
}

/// One frame's transition in block form: the exact Jacobian of [`propagate_state`] (the error
/// state after the frame as a function of the error state before it), as `A` (core), `B` (the
/// coupled parameters of [`COUPLED`], taken at the frame start as the propagation uses them) and
/// `D` (the exact Markov factors `exp(−λ_j Δt)` of all 66 parameters).
///
/// The propagation is the midpoint scheme `r_mid = r + v Δt/2 + a Δt²/8`,
/// `a = T̂ R_h â + g(r_mid) + ĝ_d` (thrust applied at the mid-frame attitude `R_h = exp(ω̂ Δt/2)`),
/// `v' = v + a Δt`, `r' = r + v Δt + a Δt²/2`, `q' = q exp(ω̂ Δt)`. Its derivatives are:
/// `∂a_thr/∂δθ = −T̂[(R_h â)×]`, `∂a_thr/∂δω = −T̂ R_h [â×] J_r(ω̂Δt/2) Δt/2`,
/// `∂a_thr/∂ξ̂_acc = T̂ R_h ∂e⁻¹/∂ξ̂`, every one carried through `r_mid` by `G_r(r_mid)`;
/// `δθ' = R(ω̂Δt)ᵀ δθ + J_r(ω̂Δt) Δt δω`; the site rotates exactly with the Moon. These are the
/// thesis' continuous Jacobians (Eqs. 3.4, 3.32-3.34, 3.62-3.63, 3.67, 5.16) integrated exactly
/// over the frame as the flight software integrates them.
pub fn frame_transition_blocks(
    x: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
) -> (CoreTransition, Coupling, SVector<f64, NP>) {
    frame_transition_with(x, imu, model, dt, &FrameKinematics::new(x, imu, dt))
}

/// [`frame_transition_blocks`] from the frame's kinematics.
fn frame_transition_with(
    x: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
    kin: &FrameKinematics,
) -> (CoreTransition, Coupling, SVector<f64, NP>) {
    let a_c = kin.a_c;
    let t_ib = *x.q.to_rotation_matrix().matrix();
    let half = x.omega * (dt * 0.5);
    let r_h = *kin.q_half.to_rotation_matrix().matrix();
    let a_h = r_h * a_c;
    let r_mid = kin.r_mid;
    let gm = crate::control::gravity_gradient(&r_mid);
    let g0 = crate::control::gravity_gradient(&x.r);
    let i3 = Mat3::identity();
    // ∂a/∂(·) through r_mid: the thrust and g_d terms also move r_mid by Δt²/8.
    let through = i3 + gm * (dt * dt * 0.125);
    let m_theta = through * (-t_ib * skew(&a_h));
    let m_omega = through * (-t_ib * r_h * skew(&a_c) * right_jacobian(&half) * (dt * 0.5));
    let dadr = gm * (i3 + g0 * (dt * dt * 0.125));
    let dadv = gm * (dt * 0.5);
    let (h, h2) = (dt, dt * dt * 0.5);
    let rz = model.moon_rotation(dt);
    let step = x.omega * dt;
    let r_step = *kin.q_step.to_rotation_matrix().matrix();
    let tr = CoreTransition {
        ss: rz - i3,
        pp: dadr * h2,
        pv: i3 * h + dadv * h2,
        pa: m_theta * h2,
        pr: m_omega * h2,
        vp: dadr * h,
        vv: dadv * h,
        va: m_theta * h,
        vr: m_omega * h,
        aa: r_step.transpose() - i3,
        ar: right_jacobian(&step) * h,
    };
    let v_surf = surface_speed(&x.r, &x.v);
    let d = model.decays(v_surf, dt);
    let e_acc = remove_errors_xi(&imu.accel_raw, &x.acc);
    let k_acc = through * t_ib * r_h * e_acc;
    let an = a_c.norm();
    let dv_row =
        if imu.engine_on && an > 1e-9 { (a_c / an).transpose() * e_acc * dt } else { SMatrix::<f64, 1, 9>::zeros() };
    let mut b = Coupling::zeros();
    for col in 0..NK {
        for k in 0..3 {
            let (kv, kp) = if col < 9 {
                (k_acc[(k, col)], k_acc[(k, col)])
            } else {
                (through[(k, col - 9)], through[(k, col - 9)])
            };
            b[(idx::VEL + k, col)] = kv * h;
            b[(idx::POS + k, col)] = kp * h2;
        }
        if col < 9 {
            b[(idx::DV, col)] = dv_row[(0, col)];
        }
    }
    (tr, b, d)
}

/// [`frame_transition_blocks`] with the core transition as a dense matrix.
pub fn frame_transition(
    x: &Estimate,
    imu: &ImuData,
    model: &MarkovModel,
    dt: f64,
) -> (CoreMat, Coupling, SVector<f64, NP>) {
    let (tr, b, d) = frame_transition_blocks(x, imu, model, dt);
    (tr.dense(), b, d)
}

/// A measurement prediction and its Jacobian with respect to the error state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction<const M: usize> {
    /// Predicted measurement (for the star tracker: unused; see [`star_tracker_model`]).
    pub z: SVector<f64, M>,
    /// ∂z/∂δx.
    pub h: SMatrix<f64, M, N>,
}

fn put_block<const M: usize, const C: usize>(h: &mut SMatrix<f64, M, N>, col: usize, b: &SMatrix<f64, M, C>) {
    h.fixed_view_mut::<M, C>(0, col).copy_from(b);
}

/// Star tracker (thesis-map.md "Gaps": attitude with alignment error and white noise): the
/// predicted tracker attitude `q̂ · exp(ε̂)`, and the Jacobian of the body-side residual
/// `log((q̂ exp(ε̂))⁻¹ q_meas)` with respect to δθ (`R(ε̂)ᵀ`) and δε (the first-order right
/// Jacobian `I − ½[ε̂×]`).
pub fn star_tracker_model(x: &Estimate) -> (Quat, SMatrix<f64, 3, N>) {
    let pred = x.q * Quat::from_scaled_axis(x.star);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    let r_t = *Quat::from_scaled_axis(-x.star).to_rotation_matrix().matrix();
    put_block(&mut h, idx::ATT, &r_t);
    put_block(&mut h, idx::STAR, &(Mat3::identity() - skew(&x.star) * 0.5));
    (pred, h)
}

/// Altimeter: `(1 + s) h + b + b_terr`, with h the altitude above the mean sphere, or, `near` the
/// site, the height above the estimated site along its vertical.
pub fn altimeter_model(x: &Estimate, near: bool) -> Prediction<1> {
    let [s, b, t] = [x.alt.x, x.alt.y, x.alt.z];
    let mut h = SMatrix::<f64, 1, N>::zeros();
    let height = if near {
        let us = x.r_site.normalize();
        let d = x.r - x.r_site;
        let hgt = d.dot(&us);
        put_block(&mut h, idx::POS, &(us.transpose() * (1.0 + s)));
        // ∂/∂r_site of (r − r_s)·r_s/|r_s| = −û + (I − ûûᵀ)(r − r_s)/|r_s|.
        let ds = -us + (d - us * hgt) / x.r_site.norm();
        put_block(&mut h, idx::SITE, &(ds.transpose() * (1.0 + s)));
        hgt
    } else {
        let ir = x.r.normalize();
        put_block(&mut h, idx::POS, &(ir.transpose() * (1.0 + s)));
        x.r.norm() - R_MOON_M
    };
    h[(0, idx::ALT_SCALE)] = height;
    h[(0, idx::ALT_BIAS)] = 1.0;
    h[(0, idx::TERRAIN)] = 1.0;
    Prediction { z: SVector::<f64, 1>::new((1.0 + s) * height + b + t), h }
}

/// Partial of `e(ρ, ξ̂)` with respect to ρ at the estimate: `T(ε̂) S(ŝ)`.
fn de_dz(xi: &ErrorParams) -> Mat3 {
    interfaces::errmodel::misalignment_dcm(&xi.misalignment) * (Mat3::identity() + Mat3::from_diagonal(&xi.scale))
}

/// TRN lidar: `e(T̂_bi (r̂ − (r̂_site + ê_map)), ξ̂_trn)` (thesis-map.md "Gaps").
pub fn trn_model(x: &Estimate) -> Prediction<3> {
    let t_bi = *x.q.to_rotation_matrix().matrix();
    let t_bi = t_bi.transpose();
    let rho = t_bi * (x.r - x.r_site - x.map);
    let je = de_dz(&x.trn);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    put_block(&mut h, idx::POS, &(je * t_bi));
    put_block(&mut h, idx::SITE, &(-je * t_bi));
    put_block(&mut h, idx::MAP, &(-je * t_bi));
    put_block(&mut h, idx::ATT, &(je * skew(&rho)));
    put_block(&mut h, idx::TRN, &e_xi_at(&rho, &x.trn));
    Prediction { z: apply_errors(&rho, &x.trn), h }
}

/// Velocimeter: `e(T̂_bi (v̂ − ω_moon × r̂), ξ̂_vel)` (thesis-map.md "Gaps").
pub fn velocimeter_model(x: &Estimate) -> Prediction<3> {
    let t_bi = x.q.to_rotation_matrix().matrix().transpose();
    let w = omega_moon_mci();
    let rho = t_bi * (x.v - w.cross(&x.r));
    let je = de_dz(&x.velm);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    put_block(&mut h, idx::VEL, &(je * t_bi));
    put_block(&mut h, idx::POS, &(-je * t_bi * skew(&w)));
    put_block(&mut h, idx::ATT, &(je * skew(&rho)));
    put_block(&mut h, idx::VELM, &e_xi_at(&rho, &x.velm));
    Prediction { z: apply_errors(&rho, &x.velm), h }
}

/// Outcome of one measurement update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateOutcome {
    /// Residual (measurement minus prediction), zero-padded to 3.
    pub residual: [f64; 3],
    /// Normalized innovation squared.
    pub nis: f64,
    /// Whether the gate accepted (and the state was updated).
    pub accepted: bool,
}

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

/// Whether every variance is finite and positive (branch-free: the same work every call).
fn variances_ok(d: &[f64; N]) -> bool {
    d.iter().fold(true, |ok, &v| ok & v.is_finite() & (v > 0.0))
}

/// Result of the covariance invariant check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CovarianceFault {
    /// An entry is NaN or infinite.
    NonFinite,
    /// Not symmetric to 1e-9 relative.
    Asymmetric,
    /// Cholesky factorization failed.
    NotPositiveDefinite,
}

/// Checks that `p` is finite, symmetric and positive definite (Cholesky, bounded: n pivots).
///
/// A state uncorrelated with every other (a zero row off the diagonal: a sensor's parameters
/// before the sensor is first used) is a 1 × 1 diagonal block of `p`, positive definite exactly
/// when its variance is positive; the factorization runs on the other, correlated states only.
/// During the coast about half the states are such blocks, which cuts the factorization to a
/// tenth of the dense one; with every state correlated it is the dense factorization.
pub fn check_covariance(p: &Cov) -> Result<(), CovarianceFault> {
    // Finite: no entry has the all-ones exponent of an infinity or a NaN (an integer OR over the
    // storage, without an early exit, so that it vectorizes).
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    let non_finite = p.as_slice().iter().fold(0u64, |acc, c| acc | u64::from(c.to_bits() & EXP == EXP));
    if non_finite != 0 {
        return Err(CovarianceFault::NonFinite);
    }
    // Symmetry, compared squared (no square roots): |a − b| ≤ 1e-9 √(p_ii p_jj). Column j of the
    // column-major storage holds p[(·, j)]; its entry i is compared with entry j of column i.
    // The same pass marks the correlated states (a non-zero entry off the diagonal).
    let data = p.as_slice();
    let mut correlated = [false; N];
    for j in 0..N {
        let pjj = data[j * N + j];
        let mut any = false;
        for i in (j + 1)..N {
            let (a, b) = (data[j * N + i], data[i * N + j]);
            let tol2 = 1e-18 * (data[i * N + i] * pjj).max(1e-300);
            if (a - b) * (a - b) > tol2 {
                return Err(CovarianceFault::Asymmetric);
            }
            let nz = a != 0.0 || b != 0.0;
            correlated[i] |= nz;
            any |= nz;
        }
        correlated[j] |= any;
    }
    // The uncorrelated states: positive variances. The correlated ones, gathered (lower
    // triangle, column-major with stride m) into a copy for the factorization.
    let mut act = [0usize; N];
    let mut m = 0;
    for (i, &c) in correlated.iter().enumerate() {
        let d = data[i * N + i];
        if c {
            act[m] = i;
            m += 1;
        } else if d.is_nan() || d <= 0.0 {
            return Err(CovarianceFault::NotPositiveDefinite);
        }
    }
    let act = &act[..m];
    let mut buf = [0.0f64; N * N];
    for (jj, &j) in act.iter().enumerate() {
        let col = &data[j * N..(j + 1) * N];
        for (dst, &i) in buf[jj * m + jj..(jj + 1) * m].iter_mut().zip(&act[jj..]) {
            *dst = col[i];
        }
    }
    cholesky_in_place(&mut buf[..m * m], m)
}

/// Cholesky factorization of the `m × m` matrix whose lower triangle is stored column-major in
/// `l` (stride `m`), in place; a non-positive pivot means not positive definite. Right-looking,
/// so that the inner loops run down contiguous columns. Bounded: `m` pivots.
fn cholesky_in_place(l: &mut [f64], m: usize) -> Result<(), CovarianceFault> {
    for j in 0..m {
        let (left, right) = l.split_at_mut((j + 1) * m);
        let col_j = &mut left[j * m..];
        let d = col_j[j];
        if d.is_nan() || d <= 0.0 {
            return Err(CovarianceFault::NotPositiveDefinite);
        }
        let inv = 1.0 / libm::sqrt(d);
        for c in col_j[j..].iter_mut() {
            *c *= inv;
        }
        let col_j = &*col_j;
        // Trailing update: column k (k > j) of the lower triangle loses l_kj · column j. Two
        // columns per pass share the loads of column j; columns whose l_kj is zero are skipped.
        // Bounded: m/2 passes.
        let mut rest = right;
        let mut k = j + 1;
        while rest.len() >= 2 * m {
            let (pair, tail) = rest.split_at_mut(2 * m);
            let (ck, ck1) = pair.split_at_mut(m);
            let (a, b) = (col_j[k], col_j[k + 1]);
            if a != 0.0 || b != 0.0 {
                ck[k] -= a * col_j[k];
                for ((x, y), &c) in ck[k + 1..].iter_mut().zip(ck1[k + 1..].iter_mut()).zip(col_j[k + 1..].iter()) {
                    *x -= a * c;
                    *y -= b * c;
                }
            }
            rest = tail;
            k += 2;
        }
        if rest.len() == m {
            let a = col_j[k];
            for (x, &c) in rest[k..].iter_mut().zip(col_j[k..].iter()) {
                *x -= a * c;
            }
        }
    }
    Ok(())
}

impl Filter {
    /// A filter at estimate `x0` with covariance `p0`; `frame_s` is the minor frame.
    pub fn new(x0: Estimate, p0: Cov, spec: &ErrorSpec, frame_s: f64) -> Filter {
        let mut f = Filter {
            x: x0,
            p: p0,
            model: MarkovModel::new(spec).with_frame(frame_s),
            spec: *spec,
            acc: IntervalTransition::IDENTITY,
            acc_d: SVector::<f64, NP>::repeat(1.0),
            rate_noise_var: spec.gyro.noise * spec.gyro.noise / frame_s,
            pending_rate: None,
            acc_qc: SVector::<f64, NC>::zeros(),
            covariance_faults: 0,
            changed: true,
            diag: [0.0; N],
            diag_ok: false,
        };
        f.symmetrize();
        f
    }

    /// The Markov model.
    pub fn model(&self) -> &MarkovModel {
        &self.model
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

    /// Checks the covariance invariants; a failure is counted (and, with the
    /// `strict-invariants` feature, panics: it is a defect, not bad data).
    #[allow(clippy::panic)] // Only with `strict-invariants`: a defect, not bad input.
    pub fn assert_invariants(&mut self) -> Result<(), CovarianceFault> {
        let r = check_covariance(&self.p);
        if r.is_err() || !self.x.is_valid() {
            self.covariance_faults = self.covariance_faults.saturating_add(1);
            // A violated invariant is a defect, not bad input: stop loudly where asked to.
            #[cfg(feature = "strict-invariants")]
            panic!("navigation invariant violated: {r:?}, estimate valid: {}", self.x.is_valid());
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
            self.assert_invariants()
        } else {
            self.assert_invariants_cheap()
        }
    }

    /// The per-frame part of the invariant check (finite estimate and diagonal, unit quaternion;
    /// O(n)). The full check, with the Cholesky factorization, runs after every covariance
    /// propagation and measurement update; between them the covariance is unchanged except for
    /// the rate rows, and the diagonal checked is the one kept since the full check.
    #[allow(clippy::panic)] // Only with `strict-invariants`: a defect, not bad input.
    pub fn assert_invariants_cheap(&mut self) -> Result<(), CovarianceFault> {
        // The diagonal kept since the full check, as evaluated when it was last written.
        let diag_ok = self.diag_ok;
        if !diag_ok || !self.x.is_valid() {
            self.covariance_faults = self.covariance_faults.saturating_add(1);
            #[cfg(feature = "strict-invariants")]
            panic!(
                "navigation invariant violated at a frame: diagonal ok {diag_ok}, estimate valid {}",
                self.x.is_valid()
            );
            #[cfg(not(feature = "strict-invariants"))]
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
        let mut d = self.diag;
        if self.changed {
            for (i, v) in d.iter_mut().enumerate() {
                *v = self.p[(i, i)];
            }
        }
        if let Some(e) = self.pending_rate {
            let pgg = self.p.fixed_view::<9, 9>(idx::GYRO, idx::GYRO);
            let ww = e * pgg * e.transpose();
            for i in 0..3 {
                d[idx::RATE + i] = ww[(i, i)] + self.rate_noise_var;
            }
        }
        d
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

    /// Propagates the state one frame and accumulates the frame's transition and noise.
    pub fn propagate_frame(&mut self, imu: &ImuData, dt: f64) {
        // The transition's decay factors are the propagation's (same surface speed, same frame).
        let kin = FrameKinematics::new(&self.x, imu, dt);
        let (a, b, d) = frame_transition_with(&self.x, imu, &self.model, dt, &kin);
        propagate_state_decaying(&mut self.x, imu, dt, &d, &self.model.moon_rotation(dt), &kin);
        // Φ_total ← Φ_k Φ_total in block form.
        let mut decayed = [0.0; NK];
        for (f, &i) in decayed.iter_mut().zip(COUPLED.iter()) {
            *f = self.acc_d[i - NC];
        }
        self.acc.push(&a, &b, &decayed);
        self.acc_d.component_mul_assign(&d);
        // Noise: the core's white-noise intensity is summed and mapped through the interval's
        // transition at the epoch; the Markov parameters' follows from their decay (below).
        let spec = &self.spec;
        let [wg, wa] = spec.random_accel_m_s_rtsec;
        let qv = (wg * wg + wa * wa + spec.accel.noise * spec.accel.noise) * dt;
        let qa = spec.gyro.noise * spec.gyro.noise * dt;
        for k in 0..3 {
            self.acc_qc[idx::VEL + k] += qv;
            self.acc_qc[idx::ATT + k] += qa;
        }
        if imu.engine_on {
            self.acc_qc[idx::DV] += spec.accel.noise * spec.accel.noise * dt;
        }
    }

    /// The transition accumulated over the covariance interval so far, `Φ = Φ_k ⋯ Φ_1`: its core
    /// block, its coupling of the [`COUPLED`] parameters (as they stood at the interval start)
    /// into the core, and the parameters' decay factors.
    pub fn interval_transition(&self) -> (CoreMat, Coupling, SVector<f64, NP>) {
        let (a, b) = self.acc.dense();
        (a, b, self.acc_d)
    }

    /// `P ← Φ P Φᵀ + Q` with the accumulated blocks, then resets the accumulators.
    ///
    /// The core's white noise, injected uniformly over the interval, is mapped by the trapezoid
    /// rule, `Q_cc = ½ (A Q_c Aᵀ + Q_c)`; the parameters' noise reaches the core through the
    /// coupling, growing linearly over the interval: `Q_cp ≈ ½ B q`, `Q_cc += ⅓ B q Bᵀ`. Both are
    /// exact to first order in |F| Δt (the neglected terms are ≤ 1e-3 of the noise added per
    /// interval at the reference's peak body rate); the Markov variances themselves are exact.
    pub fn propagate_covariance(&mut self) {
        self.flush_rate_rows();
        let (a, b) = self.acc.dense();
        let d = self.acc_d;
        // The Markov parameters' noise over the interval, exactly: the per-frame recursion
        // `q ← d² q + σ² (1 − d²)` from `q = 0` telescopes to `q = σ² (1 − Π d²)`.
        let qpp = SVector::<f64, NP>::from_fn(|j, _| {
            let s = self.model.sigma(j);
            s * s * (1.0 - d[j] * d[j])
        });
        let (qcc, qcp) = {
            let qc = CoreMat::from_diagonal(&self.acc_qc);
            let qpp_c = SVector::<f64, NK>::from_fn(|c, _| COUPLED.get(c).map_or(0.0, |&i| qpp[i - NC]));
            let bq = b * SMatrix::<f64, NK, NK>::from_diagonal(&qpp_c);
            ((a * qc * a.transpose() + qc) * 0.5 + bq * b.transpose() * (1.0 / 3.0), bq * 0.5)
        };
        // The white part of the body-rate error is not carried across the interval (its effect
        // on attitude is the angle random walk in Q).
        for k in 0..3 {
            self.p[(idx::RATE + k, idx::RATE + k)] -= self.rate_noise_var;
        }
        let pcc = self.p.fixed_view::<NC, NC>(0, 0).into_owned();
        let pcp = self.p.fixed_view::<NC, NP>(0, NC).into_owned();
        let mut pcp_c = Coupling::zeros();
        let mut ppp_c = SMatrix::<f64, NK, NP>::zeros();
        for (c, &i) in COUPLED.iter().enumerate() {
            pcp_c.set_column(c, &self.p.fixed_view::<NC, 1>(0, i));
            ppp_c.set_row(c, &self.p.fixed_view::<1, NP>(i, NC));
        }
        // The products by A and B use their blocks (a third of the dense work).
        let acc = &self.acc;
        let m1 = acc.a_mul(&pcc) + acc.b_mul(&pcp_c.transpose());
        let m2 = acc.a_mul(&pcp) + acc.b_mul(&ppp_c);
        let mut m2_c = Coupling::zeros();
        for (c, &i) in COUPLED.iter().enumerate() {
            m2_c.set_column(c, &m2.column(i - NC));
        }
        let new_cc = (acc.a_mul(&m1.transpose()) + acc.b_mul(&m2_c.transpose())).transpose() + qcc;
        let mut new_cp = m2;
        for j in 0..NP {
            let f = d[j];
            for r in 0..NC {
                new_cp[(r, j)] *= f;
            }
        }
        for (c, &i) in COUPLED.iter().enumerate() {
            for r in 0..NC {
                new_cp[(r, i - NC)] += qcp[(r, c)];
            }
        }
        self.p.fixed_view_mut::<NC, NC>(0, 0).copy_from(&new_cc);
        self.p.fixed_view_mut::<NC, NP>(0, NC).copy_from(&new_cp);
        self.p.fixed_view_mut::<NP, NC>(NC, 0).copy_from(&new_cp.transpose());
        // Column by column (contiguous in the column-major storage).
        for j in 0..NP {
            for i in 0..NP {
                self.p[(NC + i, NC + j)] *= d[i] * d[j];
            }
            self.p[(NC + j, NC + j)] += qpp[j];
        }
        for k in 0..3 {
            self.p[(idx::RATE + k, idx::RATE + k)] += self.rate_noise_var;
        }
        // The parameter blocks were written symmetric exactly (the cross block and its transpose,
        // the parameter block scaled by d_i d_j); only the core block's products can differ from
        // their transposes by rounding.
        for i in 0..NC {
            for j in 0..i {
                let m = 0.5 * (self.p[(i, j)] + self.p[(j, i)]);
                self.p[(i, j)] = m;
                self.p[(j, i)] = m;
            }
        }
        self.changed = true;
        self.acc = IntervalTransition::IDENTITY;
        self.acc_d = SVector::<f64, NP>::repeat(1.0);
        self.acc_qc = SVector::<f64, NC>::zeros();
    }

    /// `P Hᵀ`, the innovation covariance `S = H P Hᵀ + R`, its inverse and the Kalman gain
    /// `K = P Hᵀ S⁻¹` (Eq. 2.45) of a measurement, as [`Filter::update`] computes them; `None` if
    /// `S` is singular. `P Hᵀ` is summed over the columns `H` uses (a measurement sees a few
    /// states), down contiguous columns of `P` (symmetric, so column j is row j).
    #[allow(clippy::type_complexity)]
    fn gain_parts<const M: usize>(
        &mut self,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
    ) -> Option<(SMatrix<f64, N, M>, SMatrix<f64, M, M>, SMatrix<f64, M, M>, SMatrix<f64, N, M>)> {
        self.flush_rate_rows();
        let mut pht = SMatrix::<f64, N, M>::zeros();
        let p = self.p.as_slice();
        for j in 0..N {
            for m in 0..M {
                let hmj = h[(m, j)];
                if hmj != 0.0 {
                    let col = &p[j * N..(j + 1) * N];
                    for (o, &c) in pht.column_mut(m).iter_mut().zip(col.iter()) {
                        *o += hmj * c;
                    }
                }
            }
        }
        let mut s = *r;
        for j in 0..N {
            for a in 0..M {
                let haj = h[(a, j)];
                if haj != 0.0 {
                    for b in 0..M {
                        s[(a, b)] += haj * pht[(j, b)];
                    }
                }
            }
        }
        let s_inv = s.try_inverse()?;
        let k = pht * s_inv;
        Some((pht, s, s_inv, k))
    }

    /// The Kalman gain the next [`Filter::update`] with `h` and `r` would apply (for the covariance
    /// analysis, which applies it to the dispersions).
    pub fn kalman_gain<const M: usize>(
        &mut self,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
    ) -> Option<SMatrix<f64, N, M>> {
        self.gain_parts(h, r).map(|(_, _, _, k)| k)
    }

    /// Joseph-form update (Eq. 2.44) with residual `y`, Jacobian `h`, noise `r`, gated at
    /// `gate` on the normalized innovation squared. `(I − KH) P (I − KH)ᵀ + K R Kᵀ` expands, for
    /// any gain, to `P − K (P Hᵀ)ᵀ − F Kᵀ` with `F = P Hᵀ − K S` (the Joseph form's stabilizing
    /// term, zero for the optimal gain up to rounding, evaluated explicitly). The update is a
    /// symmetric rank-2m correction, computed on the lower triangle down contiguous columns and
    /// mirrored: O(n² m), and symmetric by construction.
    pub fn update<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> UpdateOutcome {
        self.update_with_gain(y, h, r, gate).0
    }

    /// [`Filter::update`], also returning the Kalman gain it applied (`None` when gated).
    pub fn update_with_gain<const M: usize>(
        &mut self,
        y: &SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> (UpdateOutcome, Option<SMatrix<f64, N, M>>) {
        self.flush_rate_rows();
        let mut res = [0.0; 3];
        for (k, slot) in res.iter_mut().enumerate().take(M) {
            *slot = y[k];
        }
        let Some((pht, s, s_inv, k)) = self.gain_parts(h, r) else {
            return (UpdateOutcome { residual: res, nis: f64::INFINITY, accepted: false }, None);
        };
        let nis = (y.transpose() * s_inv * y)[(0, 0)];
        if !(nis.is_finite() && nis <= gate) {
            return (UpdateOutcome { residual: res, nis, accepted: false }, None);
        }
        let dx = k * y;
        let f = pht - k * s;
        let data = self.p.as_mut_slice();
        for j in 0..N {
            let col = &mut data[j * N..(j + 1) * N];
            for m in 0..M {
                let (a, b) = (pht[(j, m)], k[(j, m)]);
                let (kc, fc) = (k.column(m), f.column(m));
                for ((o, &ki), &fi) in col[j..].iter_mut().zip(kc.as_slice()[j..].iter()).zip(fc.as_slice()[j..].iter())
                {
                    *o -= ki * a + fi * b;
                }
            }
        }
        for j in 0..N {
            for i in (j + 1)..N {
                data[i * N + j] = data[j * N + i];
            }
        }
        self.x.inject(&dx);
        self.changed = true;
        (UpdateOutcome { residual: res, nis, accepted: true }, Some(k))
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
    /// (MCI) and no correlations with the rest of the state.
    pub fn reset_map(&mut self, cov: &Mat3) {
        self.clear_rows(idx::MAP, 3);
        self.p.fixed_view_mut::<3, 3>(idx::MAP, idx::MAP).copy_from(cov);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_jacobian_series_and_closed_form_agree() {
        let a = right_jacobian(&Vec3::new(0.99e-4, 0.0, 0.0));
        let b = right_jacobian(&Vec3::new(1.01e-4, 0.0, 0.0));
        assert!((a - b).abs().max() < 1e-5);
        // exp(φ + δ) = exp(φ) exp(J_r δ) to first order.
        let phi = Vec3::new(0.3, -0.2, 0.5);
        let d = Vec3::new(1e-7, -2e-7, 3e-7);
        let lhs = Quat::from_scaled_axis(phi + d);
        let rhs = Quat::from_scaled_axis(phi) * Quat::from_scaled_axis(right_jacobian(&phi) * d);
        assert!((lhs.inverse() * rhs).scaled_axis().norm() < 1e-12);
    }
}
