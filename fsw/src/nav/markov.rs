//! The Markov parameter model: σ and decay rate λ of each of the 75 parameters (random constant,
//! time-correlated, or distance-correlated through the surface speed), with the minor frame's
//! time-correlated decay factors and the Moon's rotation over the frame cached.

#![allow(clippy::indexing_slicing)] // Parameter indices < NP (the distance list holds indices of `cached`, bounded by the const assert below).
use super::state::{NC, NP, idx};
use crate::Vec3;
use interfaces::Mat3;
use interfaces::constants::OMEGA_MOON_RAD_S;
use interfaces::errspec::{ErrorSpec, MarkovSpec};
use nalgebra::SVector;

// The distance list stores parameter indices as bytes.
const _: () = assert!(NP <= 256);

/// Surface speed v⊥ (Eq. 3.40/3.76) \[m/s\].
pub fn surface_speed(r: &Vec3, v: &Vec3) -> f64 {
    interfaces::conventions::horizontal_surface_speed(r, v)
}

/// Decay rates λ of the 75 Markov parameters at surface speed `v_surf` \[1/s\], and their σ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkovModel {
    specs: [MarkovSpec; NP],
    /// `exp(−Δt/τ)` of the time-correlated parameters for the frame `cached_dt` (NaN for the
    /// distance-correlated ones, whose rate depends on the surface speed).
    cached: [f64; NP],
    cached_dt: f64,
    /// The Moon's rotation about MCI z over `cached_dt` (the site's motion over one frame).
    cached_rz: Mat3,
    /// The indices of the distance-correlated parameters (the NaN entries of `cached`), in
    /// increasing order: the first `n_distance` entries.
    distance: [u8; NP],
    n_distance: usize,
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
        // Map error: a Markov process in surface distance whose stationary covariance is the
        // current map's (horizontal/vertical in the site's local axes, not diagonal in MCI): the
        // decay is this model's, the driving noise the filter's block `(1 − d²) C_map`
        // ([`Filter::map_covariance`](super::Filter::map_covariance)), so σ here is zero.
        put(idx::MAP, MarkovSpec { sigma: 0.0, corr: spec.map_corr });
        dev(&mut put, idx::GYRO, &spec.gyro);
        put(idx::STAR, spec.star_tracker_alignment);
        dev(&mut put, idx::TORQ, &spec.torquer);
        dev(&mut put, idx::THR, &spec.thrust);
        dev(&mut put, idx::VELM, &spec.velocimeter);
        dev(&mut put, idx::TRN, &spec.trn);
        dev(&mut put, idx::ACC, &spec.accel);
        put(idx::GD, spec.g_d);
        dev(&mut put, idx::HDA, &spec.hda);
        if let Some(s) = specs.get_mut(idx::ALT_SCALE - NC) {
            *s = spec.alt_scale;
        }
        if let Some(s) = specs.get_mut(idx::ALT_BIAS - NC) {
            *s = spec.alt_bias;
        }
        if let Some(s) = specs.get_mut(idx::TERRAIN - NC) {
            *s = spec.terrain;
        }
        MarkovModel {
            specs,
            cached: [f64::NAN; NP],
            cached_dt: f64::NAN,
            cached_rz: Mat3::identity(),
            distance: [0; NP],
            n_distance: 0,
        }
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
        self.n_distance = 0;
        for (j, c) in self.cached.iter().enumerate() {
            if c.is_nan() {
                self.distance[self.n_distance] = j as u8;
                self.n_distance += 1;
            }
        }
        self
    }

    /// Parameter `j` (0-based within the parameters) becomes a random constant of σ `sigma`.
    pub fn set_constant(&mut self, j: usize, sigma: f64) {
        if let (Some(s), Some(c)) = (self.specs.get_mut(j), self.cached.get_mut(j)) {
            *s = MarkovSpec { sigma, corr: interfaces::errspec::Corr::Constant };
            *c = 1.0;
        }
        // No longer distance-correlated: out of the list (order kept).
        let n = self.n_distance;
        if let Some(k) = self.distance[..n].iter().position(|&i| usize::from(i) == j) {
            self.distance.copy_within(k + 1..n, k);
            self.n_distance = n - 1;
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
        // Only the distance-correlated entries are evaluated; parameters of one correlation
        // distance are adjacent (a 3-axis process): their shared rate's factor is evaluated once.
        let (mut last_rate, mut last_factor) = (f64::NAN, f64::NAN);
        for &j in &self.distance[..self.n_distance] {
            let j = usize::from(j);
            let rate = self.rate(j, v_surf);
            if rate != last_rate {
                (last_rate, last_factor) = (rate, libm::exp(-rate * dt));
            }
            d[j] = last_factor;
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
