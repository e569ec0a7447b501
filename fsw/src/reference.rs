//! The onboard reference trajectory that PD guidance corrects about (Eqs. 4.17-4.18): a fixed-size
//! table of knots at a constant spacing, indexed by time since the actual PDI.
//!
//! Between knots, position is interpolated with the quintic Hermite polynomial that matches
//! position, velocity and acceleration at both ends; it is exact for the quartic and cubic arcs
//! the polynomial laws fly, so a reference made of such arcs with knots on the phase switches is
//! reproduced to round-off.

use crate::Vec3;
use crate::guidance::ReferenceSample;

/// Most knots a table holds (1024 knots at 1 s spacing cover a 17-minute descent).
pub const MAX_KNOTS: usize = 1024;

/// One knot.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Knot {
    /// Position, MCI \[m\].
    pub r_mci: Vec3,
    /// Velocity, MCI \[m/s\].
    pub v_mci: Vec3,
    /// Total acceleration, MCI \[m/s²\].
    pub a_mci: Vec3,
    /// Site position, MCI \[m\].
    pub r_site_mci: Vec3,
}

/// Why a table could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceError {
    /// More knots than [`MAX_KNOTS`].
    TooManyKnots,
    /// The knot spacing is not positive.
    BadSpacing,
}

/// The reference table.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceTable {
    spacing_s: f64,
    len: usize,
    knots: [Knot; MAX_KNOTS],
}

impl ReferenceTable {
    /// An empty table with knots every `spacing_s` seconds after PDI.
    pub fn new(spacing_s: f64) -> Result<ReferenceTable, ReferenceError> {
        if !(spacing_s.is_finite() && spacing_s > 0.0) {
            return Err(ReferenceError::BadSpacing);
        }
        Ok(ReferenceTable { spacing_s, len: 0, knots: [Knot::default(); MAX_KNOTS] })
    }

    /// Appends the knot for time `len() * spacing_s` after PDI.
    pub fn push(&mut self, knot: Knot) -> Result<(), ReferenceError> {
        let slot = self.knots.get_mut(self.len).ok_or(ReferenceError::TooManyKnots)?;
        *slot = knot;
        self.len += 1;
        Ok(())
    }

    /// Number of knots.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the table has no knots.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Knot spacing \[s\].
    pub fn spacing_s(&self) -> f64 {
        self.spacing_s
    }

    /// The reference at `t_s` seconds after PDI, clamped to the table's span. `None` if the table
    /// has fewer than two knots.
    pub fn sample(&self, t_s: f64) -> Option<ReferenceSample> {
        if self.len < 2 {
            return None;
        }
        let last = (self.len - 1) as f64 * self.spacing_s;
        let t = t_s.clamp(0.0, last);
        let idx = libm::floor(t / self.spacing_s) as usize;
        let i = idx.min(self.len - 2);
        let k0 = self.knots.get(i)?;
        let k1 = self.knots.get(i + 1)?;
        let h = self.spacing_s;
        let s = ((t - i as f64 * h) / h).clamp(0.0, 1.0);
        // Quintic Hermite basis on s ∈ [0, 1] for (p0, v0 h, a0 h², p1, v1 h, a1 h²).
        let (s2, s3) = (s * s, s * s * s);
        let (s4, s5) = (s3 * s, s3 * s2);
        let b = [
            1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5,
            s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5,
            0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5,
            10.0 * s3 - 15.0 * s4 + 6.0 * s5,
            -4.0 * s3 + 7.0 * s4 - 3.0 * s5,
            0.5 * s3 - s4 + 0.5 * s5,
        ];
        let db = [
            -30.0 * s2 + 60.0 * s3 - 30.0 * s4,
            1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4,
            s - 4.5 * s2 + 6.0 * s3 - 2.5 * s4,
            30.0 * s2 - 60.0 * s3 + 30.0 * s4,
            -12.0 * s2 + 28.0 * s3 - 15.0 * s4,
            1.5 * s2 - 4.0 * s3 + 2.5 * s4,
        ];
        let ddb = [
            -60.0 * s + 180.0 * s2 - 120.0 * s3,
            -36.0 * s + 96.0 * s2 - 60.0 * s3,
            1.0 - 9.0 * s + 18.0 * s2 - 10.0 * s3,
            60.0 * s - 180.0 * s2 + 120.0 * s3,
            -24.0 * s + 84.0 * s2 - 60.0 * s3,
            3.0 * s - 12.0 * s2 + 10.0 * s3,
        ];
        let dddb = [
            -60.0 + 360.0 * s - 360.0 * s2,
            -36.0 + 192.0 * s - 180.0 * s2,
            -9.0 + 36.0 * s - 30.0 * s2,
            60.0 - 360.0 * s + 360.0 * s2,
            -24.0 + 168.0 * s - 180.0 * s2,
            3.0 - 24.0 * s + 30.0 * s2,
        ];
        let terms = [k0.r_mci, k0.v_mci * h, k0.a_mci * (h * h), k1.r_mci, k1.v_mci * h, k1.a_mci * (h * h)];
        let combine = |w: &[f64; 6]| terms.iter().zip(w.iter()).fold(Vec3::zeros(), |acc, (x, c)| acc + x * *c);
        Some(ReferenceSample {
            r_mci: combine(&b),
            v_mci: combine(&db) / h,
            a_mci: combine(&ddb) / (h * h),
            jerk_mci: combine(&dddb) / (h * h * h),
            r_site_mci: k0.r_site_mci * (1.0 - s) + k1.r_site_mci * s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartic_is_reproduced_exactly() {
        let c = [
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(-4.0, 0.5, 2.0),
            Vec3::new(0.3, -0.2, 0.1),
            Vec3::new(0.01, 0.02, -0.03),
            Vec3::new(1e-3, -2e-3, 5e-4),
        ];
        let p =
            |t: f64| c[0] + c[1] * t + c[2] * (t * t / 2.0) + c[3] * (t * t * t / 6.0) + c[4] * (t * t * t * t / 24.0);
        let v = |t: f64| c[1] + c[2] * t + c[3] * (t * t / 2.0) + c[4] * (t * t * t / 6.0);
        let a = |t: f64| c[2] + c[3] * t + c[4] * (t * t / 2.0);
        let j = |t: f64| c[3] + c[4] * t;
        let mut tab = ReferenceTable::new(1.0).unwrap();
        for k in 0..20 {
            let t = k as f64;
            tab.push(Knot { r_mci: p(t), v_mci: v(t), a_mci: a(t), r_site_mci: Vec3::zeros() }).unwrap();
        }
        for t in [0.0, 0.3, 5.5, 12.99, 19.0] {
            let s = tab.sample(t).unwrap();
            // Round-off only: values are O(10-100), so 1e-9 relative.
            assert!((s.r_mci - p(t)).norm() < 1e-9 && (s.v_mci - v(t)).norm() < 1e-10);
            assert!((s.a_mci - a(t)).norm() < 1e-10 && (s.jerk_mci - j(t)).norm() < 1e-10, "t {t}");
        }
    }

    #[test]
    fn capacity_is_enforced() {
        let mut tab = ReferenceTable::new(1.0).unwrap();
        for _ in 0..MAX_KNOTS {
            tab.push(Knot::default()).unwrap();
        }
        assert_eq!(tab.push(Knot::default()), Err(ReferenceError::TooManyKnots));
        assert!(ReferenceTable::new(0.0).is_err());
    }
}
