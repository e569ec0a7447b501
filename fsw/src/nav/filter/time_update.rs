//! The filter's time update: every minor frame, the state's propagation and the accumulation of
//! the frame's transition and noise; at each covariance epoch, `P ← Φ P Φᵀ + Q`.

#![allow(clippy::indexing_slicing)] // Fixed-size matrices indexed by `idx` constants (checked by the const assert in `state`) and loop bounds ≤ N.
use super::Filter;
use crate::nav::propagation::{FrameKinematics, ImuData, propagate_state_decaying};
use crate::nav::state::{COUPLED, CoreMat, Coupling, N, NC, NK, NP, idx};
use crate::nav::transition::{IntervalTransition, frame_transition_with};
use nalgebra::SVector;

impl Filter {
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

    /// White noise for motion the IMU did not measure over `dt` \[s\] (its sample held): the
    /// attitude takes `attitude_rad_rtsec`² · dt and the velocity `velocity_m_s_rtsec`² · dt per
    /// axis, into the interval's accumulated core noise like the IMU's own random walks.
    pub fn add_unmeasured_motion(&mut self, dt: f64, attitude_rad_rtsec: f64, velocity_m_s_rtsec: f64) {
        let (qa, qv) = (attitude_rad_rtsec * attitude_rad_rtsec * dt, velocity_m_s_rtsec * velocity_m_s_rtsec * dt);
        for k in 0..3 {
            self.acc_qc[idx::ATT + k] += qa;
            self.acc_qc[idx::VEL + k] += qv;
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
            // B diag(q): column c of B scaled by q_c.
            let mut bq = b;
            for (col, &q) in bq.as_mut_slice().chunks_exact_mut(NC).zip(qpp_c.as_slice()) {
                for x in col {
                    *x *= q;
                }
            }
            ((a * qc * a.transpose() + qc) * 0.5 + bq * b.transpose() * (1.0 / 3.0), bq * 0.5)
        };
        // The white part of the body-rate error is not carried across the interval (its effect
        // on attitude is the angle random walk in Q).
        for k in 0..3 {
            self.p[(idx::RATE + k, idx::RATE + k)] -= self.rate_noise_var;
        }
        let pcc = self.p.fixed_view::<NC, NC>(0, 0).into_owned();
        let mut pcp_c = Coupling::zeros();
        for (c, &i) in COUPLED.iter().enumerate() {
            pcp_c.set_column(c, &self.p.fixed_view::<NC, 1>(0, i));
        }
        // The products by A and B use their blocks (a third of the dense work); the cross
        // block's read the covariance in place.
        let acc = &self.acc;
        let m1 = acc.a_mul(&pcc) + acc.b_mul(&pcp_c.transpose());
        #[cfg(debug_assertions)]
        let blocks = {
            let pcp = self.p.fixed_view::<NC, NP>(0, NC).into_owned();
            let mut ppp_c = nalgebra::SMatrix::<f64, NK, NP>::zeros();
            for (c, &i) in COUPLED.iter().enumerate() {
                ppp_c.set_row(c, &self.p.fixed_view::<1, NP>(i, NC));
            }
            acc.a_mul(&pcp) + acc.b_mul(&ppp_c)
        };
        // The cross block M2 = A P_cp + B P_pc, written over P_cp (the parameter block below it
        // is untouched: the core rows of each parameter column are all a column's product reads
        // and writes).
        acc.cross_mul_in_place(self.p.as_mut_slice());
        #[cfg(debug_assertions)]
        debug_assert!(
            self.p.fixed_view::<NC, NP>(0, NC).iter().zip(blocks.iter()).all(|(a, b)| a.to_bits() == b.to_bits())
        );
        let mut m2_c = Coupling::zeros();
        for (c, &i) in COUPLED.iter().enumerate() {
            m2_c.set_column(c, &self.p.fixed_view::<NC, 1>(0, i));
        }
        let new_cc = (acc.a_mul(&m1.transpose()) + acc.b_mul(&m2_c.transpose())).transpose() + qcc;
        // The new cross block in place: M2 with each parameter column decayed, plus the
        // parameters' noise reaching the core; mirrored into the block below the core.
        let data = self.p.as_mut_slice();
        for (j, &f) in d.as_slice().iter().enumerate() {
            for x in &mut data[(NC + j) * N..(NC + j) * N + NC] {
                *x *= f;
            }
        }
        for (c, &i) in COUPLED.iter().enumerate() {
            for r in 0..NC {
                data[i * N + r] += qcp[(r, c)];
            }
        }
        for r in 0..NC {
            for j in 0..NP {
                data[r * N + NC + j] = data[(NC + j) * N + r];
            }
        }
        self.p.fixed_view_mut::<NC, NC>(0, 0).copy_from(&new_cc);
        // Column by column (contiguous in the column-major storage).
        let data = self.p.as_mut_slice();
        let ds = d.as_slice();
        for (j, (&dj, &q)) in ds.iter().zip(qpp.as_slice()).enumerate() {
            let col = &mut data[(NC + j) * N + NC..(NC + j + 1) * N];
            for (x, &di) in col.iter_mut().zip(ds) {
                *x *= di * dj;
            }
            col[j] += q;
        }
        // The map error's noise: its three states share one decay (one correlation distance), so
        // the exact discrete noise of the stationary covariance C_map is `(1 − d²) C_map` (its σ
        // in the model is zero: C_map is not diagonal in MCI). Written symmetric exactly.
        let dm = d[idx::MAP - NC];
        let qm = 1.0 - dm * dm;
        for j in 0..3 {
            for i in 0..3 {
                self.p[(idx::MAP + i, idx::MAP + j)] += qm * self.map_cov[(i, j)];
            }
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
}
