//! The augmented state `X = [δx; δx̂; δm]` (thesis Eq. 2.54, with the guidance memory appended).
//!
//! * `δx` (indices `T + i`): true dispersions, in the onboard filter's 91-state error layout
//!   ([`fsw::nav::idx`]), so the selection matrix of Eq. 2.63 is the identity. Truth parameters
//!   are the plant's error processes, the truth site is the dispersed site, the truth map and
//!   terrain states are the map error and terrain bias the plant's sensors are currently using.
//! * `δx̂` (indices `H + i`): navigation dispersions, the estimate minus the reference estimate,
//!   in the same layout.
//! * `δm` (indices `M + i`): the flight software's memory across frames that is not in the
//!   estimate: the held guidance command (acceleration and jerk, MCI) and the thrust acceleration
//!   commanded in the previous frame (body), which the next guidance call uses for its estimated
//!   acceleration.
//!
//! Within a covariance interval the state splits into the *fast* part (vehicle position,
//! velocity, attitude, rate and ΔV of truth and estimate, and the memory: 35 states, which every
//! frame mixes) and the *slow* part (sites and parameters: each only decays or rotates). Of the
//! slow states, 72 (*coupled*) feed the fast ones within a frame; the local vector
//! `l = [fast; coupled]` (107) is what per-frame maps act on.

use fsw::nav::idx;

/// Filter (and truth) error-state size.
pub const N: usize = fsw::nav::N;
/// Offset of the true dispersions.
pub const T: usize = 0;
/// Offset of the navigation dispersions.
pub const H: usize = N;
/// Offset of the memory.
pub const M: usize = 2 * N;
/// Memory layout.
pub mod mem {
    /// Held guidance acceleration, MCI.
    pub const GA: usize = 0;
    /// Held guidance jerk, MCI.
    pub const GJ: usize = 3;
    /// Thrust acceleration commanded in the previous frame, body.
    pub const CMD: usize = 6;
    /// Size.
    pub const N: usize = 9;
}
/// Augmented size.
pub const NA: usize = 2 * N + mem::N;

/// Local (per-frame) indices: the fast part.
pub mod loc {
    /// Truth position.
    pub const T_POS: usize = 0;
    /// Truth velocity.
    pub const T_VEL: usize = 3;
    /// Truth attitude.
    pub const T_ATT: usize = 6;
    /// Truth rate.
    pub const T_RATE: usize = 9;
    /// Truth ΔV.
    pub const T_DV: usize = 12;
    /// Estimated position.
    pub const H_POS: usize = 13;
    /// Estimated velocity.
    pub const H_VEL: usize = 16;
    /// Estimated attitude.
    pub const H_ATT: usize = 19;
    /// Estimated rate.
    pub const H_RATE: usize = 22;
    /// Estimated ΔV.
    pub const H_DV: usize = 25;
    /// Memory: guidance acceleration.
    pub const M_GA: usize = 26;
    /// Memory: guidance jerk.
    pub const M_GJ: usize = 29;
    /// Memory: previous thrust command.
    pub const M_CMD: usize = 32;
    /// Size of the fast part.
    pub const NF: usize = 35;
    /// Truth main-engine ξ.
    pub const T_THR: usize = 35;
    /// Truth torquer ξ.
    pub const T_TORQ: usize = 44;
    /// Truth gravity disturbance.
    pub const T_GD: usize = 53;
    /// Truth gyro ξ.
    pub const T_GYRO: usize = 56;
    /// Truth accelerometer ξ.
    pub const T_ACC: usize = 65;
    /// Estimated site.
    pub const H_SITE: usize = 74;
    /// Estimated gyro ξ.
    pub const H_GYRO: usize = 77;
    /// Estimated accelerometer ξ.
    pub const H_ACC: usize = 86;
    /// Estimated gravity disturbance.
    pub const H_GD: usize = 95;
    /// Estimated main-engine ξ.
    pub const H_THR: usize = 98;
    /// Size of the local vector.
    pub const NL: usize = 107;
    /// Number of coupled slow states.
    pub const NCP: usize = NL - NF;
}

/// Augmented index of every local index.
pub const LOCAL_TO_AUG: [usize; loc::NL] = local_to_aug();

const fn local_to_aug() -> [usize; loc::NL] {
    let mut out = [0usize; loc::NL];
    // (local start, augmented start, length)
    let runs: [(usize, usize, usize); 15] = [
        (loc::T_POS, T + idx::POS, 13),
        (loc::H_POS, H + idx::POS, 13),
        (loc::M_GA, M, mem::N),
        (loc::T_THR, T + idx::THR, 9),
        (loc::T_TORQ, T + idx::TORQ, 9),
        (loc::T_GD, T + idx::GD, 3),
        (loc::T_GYRO, T + idx::GYRO, 9),
        (loc::T_ACC, T + idx::ACC, 9),
        (loc::H_SITE, H + idx::SITE, 3),
        (loc::H_GYRO, H + idx::GYRO, 9),
        (loc::H_ACC, H + idx::ACC, 9),
        (loc::H_GD, H + idx::GD, 3),
        (loc::H_THR, H + idx::THR, 9),
        (0, 0, 0),
        (0, 0, 0),
    ];
    let mut r = 0;
    while r < runs.len() {
        let (l, a, n) = runs[r];
        let mut k = 0;
        while k < n {
            out[l + k] = a + k;
            k += 1;
        }
        r += 1;
    }
    out
}

/// Local index of an augmented index, if it has one.
pub fn aug_to_local(a: usize) -> Option<usize> {
    LOCAL_TO_AUG.iter().position(|&x| x == a)
}

/// Whether augmented index `a` is fast.
pub fn is_fast(a: usize) -> bool {
    aug_to_local(a).is_some_and(|l| l < loc::NF)
}

/// Local index of a navigation error-state index that guidance and steering read (position,
/// velocity, attitude, rate, site, gravity disturbance, main-engine ξ).
pub fn nav_local(i: usize) -> Option<usize> {
    aug_to_local(H + i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_map_is_injective_and_fast_part_is_contiguous() {
        let mut seen = [false; NA];
        for &a in &LOCAL_TO_AUG {
            assert!(a < NA);
            assert!(!seen[a], "augmented index {a} mapped twice");
            seen[a] = true;
        }
        for &a in &LOCAL_TO_AUG[..loc::NF] {
            assert!(is_fast(a));
        }
        // The truth and estimated rate and ΔV are fast; sites and parameters are not.
        assert!(is_fast(T + idx::DV) && is_fast(H + idx::RATE));
        assert!(!is_fast(T + idx::SITE) && !is_fast(H + idx::SITE) && !is_fast(H + idx::THR));
        assert_eq!(aug_to_local(H + idx::THR + 8), Some(loc::H_THR + 8));
    }
}
