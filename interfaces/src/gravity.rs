//! Two-body lunar gravity and its gradient (thesis Eqs. 3.8, 3.34, 3.53): one definition for the
//! plant's truth, the flight software's model and every linearization.

use crate::constants::MU_MOON_M3_S2;
use crate::{Mat3, Vec3};

/// Point-mass gravity `−μ r / r³` \[m/s²\] (zero at the origin, where it is undefined).
pub fn point_mass(r_mci: &Vec3) -> Vec3 {
    let rn = r_mci.norm();
    if rn <= 0.0 {
        return Vec3::zeros();
    }
    -r_mci * (MU_MOON_M3_S2 / (rn * rn * rn))
}

/// Gravity gradient `G_r = −μ/r³ (I − 3 î_r î_rᵀ)` \[1/s²\].
pub fn gradient(r_mci: &Vec3) -> Mat3 {
    let rn = r_mci.norm();
    if rn <= 0.0 {
        return Mat3::zeros();
    }
    let u = r_mci / rn;
    (Mat3::identity() - u * u.transpose() * 3.0) * (-MU_MOON_M3_S2 / (rn * rn * rn))
}
