//! The truth side of a measurement: the sensitivity of its residual to the true dispersions and
//! the plant's error parameters, by central differences of the plant's own sensor functions
//! ([`truth_sensitivity`]).

use crate::layout::T;
use crate::lin;
use fsw::nav::idx;
use interfaces::Vec3;
use interfaces::errmodel::ErrorParams;
use nalgebra::SMatrix;
use sim::dynamics::TruthState;

/// A measurement's residual as a function of the truth (for its truth sensitivity).
pub(crate) struct TruthParams {
    pub(crate) site: Vec3,
    pub(crate) map: Vec3,
    pub(crate) star: Vec3,
    pub(crate) alt: [f64; 3],
    pub(crate) trn: ErrorParams,
    pub(crate) velm: ErrorParams,
    pub(crate) hda: ErrorParams,
}

/// Truth sensitivity `∂y/∂δx` of a residual `y(truth, params)` (columns: augmented indices).
pub(crate) fn truth_sensitivity<const R: usize>(
    x: &TruthState,
    p: &TruthParams,
    y: impl Fn(&TruthState, &TruthParams) -> SMatrix<f64, R, 1>,
) -> Vec<(usize, SMatrix<f64, R, 1>)> {
    let mut out = Vec::new();
    let jt = lin::d_truth(|xx| y(xx, p), x);
    for k in 0..13 {
        out.push((T + idx::POS + k, jt.column(k).into_owned()));
    }
    let mut push3 = |base: usize, set: &dyn Fn(&mut TruthParams, &Vec3), at: Vec3, h: f64| {
        let j = lin::d3(
            |d| {
                let mut pp = TruthParams { ..*p };
                set(&mut pp, &(at + d));
                y(x, &pp)
            },
            &Vec3::zeros(),
            h,
        );
        for k in 0..3 {
            out.push((base + k, j.column(k).into_owned()));
        }
    };
    push3(T + idx::SITE, &|pp, v| pp.site = *v, p.site, 1.0);
    push3(T + idx::MAP, &|pp, v| pp.map = *v, p.map, 1.0);
    push3(T + idx::STAR, &|pp, v| pp.star = *v, p.star, 1e-6);
    push3(T + idx::ALT_SCALE, &|pp, v| pp.alt = [v.x, v.y, v.z], Vec3::from(p.alt), 1e-6);
    let jtrn = lin::d_xi(|xi| y(x, &TruthParams { trn: *xi, ..*p }), &p.trn);
    let jvel = lin::d_xi(|xi| y(x, &TruthParams { velm: *xi, ..*p }), &p.velm);
    let jhda = lin::d_xi(|xi| y(x, &TruthParams { hda: *xi, ..*p }), &p.hda);
    for k in 0..9 {
        out.push((T + idx::TRN + k, jtrn.column(k).into_owned()));
        out.push((T + idx::VELM + k, jvel.column(k).into_owned()));
        out.push((T + idx::HDA + k, jhda.column(k).into_owned()));
    }
    out.retain(|(_, c)| c.iter().any(|v| *v != 0.0));
    out
}

impl Clone for TruthParams {
    fn clone(&self) -> Self {
        *self
    }
}
impl Copy for TruthParams {}
