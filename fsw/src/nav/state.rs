//! The filter state's layout and the estimate: the state counts and indices ([`idx`]), the
//! covariance and block types, the parameters coupled into the core dynamics ([`COUPLED`]), and
//! the full nonlinear [`Estimate`] with its `⊕` ([`Estimate::inject`]) and `⊖`
//! ([`Estimate::minus`]).

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert below) and loop bounds ≤ N.
use crate::Vec3;
use interfaces::Quat;
use interfaces::errmodel::ErrorParams;
use nalgebra::{SMatrix, SVector};

/// Number of filter states.
pub const N: usize = 91;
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
    /// HDA imager scale, misalignment, bias.
    pub const HDA: usize = 82;
}

const _: () = assert!(idx::GD + 3 == idx::HDA && idx::HDA + 9 == N && idx::MAP == NC && idx::DV + 1 == NC);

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
    /// HDA imager ξ̂.
    pub hda: ErrorParams,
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
        add_params(&mut self.hda, dx, idx::HDA);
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
        put_params(&mut x, idx::HDA, &d(&self.hda, &other.hda));
        x
    }

    /// Whether every component is finite and the quaternion is a unit quaternion.
    pub fn is_valid(&self) -> bool {
        // Branch-free folds (the same work every frame, and they vectorize).
        let finite = |acc: bool, v: &Vec3| acc & v.x.is_finite() & v.y.is_finite() & v.z.is_finite();
        let v = [&self.r_site, &self.map, &self.r, &self.v, &self.omega, &self.star, &self.alt, &self.g_d];
        let p = [&self.gyro, &self.torq, &self.thr, &self.velm, &self.trn, &self.acc, &self.hda];
        let vectors_ok = v.iter().fold(true, |acc, v| finite(acc, v));
        let params_ok = p.iter().fold(true, |acc, e| finite(finite(finite(acc, &e.scale), &e.misalignment), &e.bias));
        vectors_ok & params_ok & self.dv.is_finite() & ((self.q.norm() - 1.0).abs() < 1e-9)
    }
}
