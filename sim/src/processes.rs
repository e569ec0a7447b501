//! First-order Markov (exponentially correlated random variable) processes, time- and
//! distance-correlated (thesis Eqs. 3.35-3.43), with the exact discrete transition:
//! `p_{k+1} = φ p_k + σ √(1 − φ²) n_k`, `φ = exp(−Δt/τ)` (or `exp(−Δs/d_corr)` for distance).
//! Started from the stationary distribution, the process keeps variance σ² exactly.

use crate::Vec3;
use crate::random::Stream;

/// What the correlation is measured in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Correlation {
    /// Time constant τ \[s\].
    Time(f64),
    /// Correlation distance along the surface \[m\].
    Distance(f64),
    /// A random constant (no decay, no driving noise).
    Constant,
}

/// A three-component Markov process with per-component steady-state σ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Markov3 {
    /// Current value.
    pub value: Vec3,
    /// Steady-state 1σ per component.
    pub sigma: Vec3,
    /// Correlation.
    pub corr: Correlation,
}

impl Markov3 {
    /// A process drawn from its stationary distribution.
    pub fn stationary(sigma: Vec3, corr: Correlation, rng: &mut Stream) -> Markov3 {
        Markov3 { value: rng.normal3().component_mul(&sigma), sigma, corr }
    }

    /// A process held at zero (an error source switched off or a nominal run).
    pub fn zero(sigma: Vec3, corr: Correlation) -> Markov3 {
        Markov3 { value: Vec3::zeros(), sigma, corr }
    }

    /// The discrete transition factor for a step of `dt_s` seconds covering `ds_m` metres.
    pub fn phi(corr: Correlation, dt_s: f64, ds_m: f64) -> f64 {
        match corr {
            Correlation::Time(tau) => (-dt_s / tau).exp(),
            Correlation::Distance(d) => (-ds_m / d).exp(),
            Correlation::Constant => 1.0,
        }
    }

    /// Advances by one step.
    pub fn step(&mut self, dt_s: f64, ds_m: f64, rng: &mut Stream) {
        let phi = Self::phi(self.corr, dt_s, ds_m);
        let q = (1.0 - phi * phi).max(0.0).sqrt();
        let n = rng.normal3();
        self.value = self.value * phi + n.component_mul(&self.sigma) * q;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::StreamId;

    #[test]
    fn stationary_variance_and_correlation_are_exact() {
        // Ensemble of 20000 processes, τ = 10 s, stepped 50 × 0.1 s: the variance stays σ² and the
        // lag-5 s autocorrelation is exp(−0.5).
        let mut rng = Stream::new(3, 0, StreamId::Parameters);
        let n = 20_000;
        let sigma = Vec3::new(2.0, 1.0, 0.5);
        let (mut v0, mut v1, mut c) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let mut m = Markov3::stationary(sigma, Correlation::Time(10.0), &mut rng);
            let x0 = m.value.x;
            for _ in 0..50 {
                m.step(0.1, 0.0, &mut rng);
            }
            v0 += x0 * x0;
            v1 += m.value.x * m.value.x;
            c += x0 * m.value.x;
        }
        let (v0, v1, c) = (v0 / n as f64, v1 / n as f64, c / n as f64);
        // σ² = 4 with relative sampling error √(2/n) = 1 %: 5 % bounds; correlation ±0.03.
        assert!((v0 / 4.0 - 1.0).abs() < 0.05 && (v1 / 4.0 - 1.0).abs() < 0.05, "{v0} {v1}");
        assert!((c / 4.0 - (-0.5f64).exp()).abs() < 0.03, "{}", c / 4.0);
    }

    #[test]
    fn distance_correlation_uses_distance() {
        assert!((Markov3::phi(Correlation::Distance(400e3), 1.0, 400e3) - (-1.0f64).exp()).abs() < 1e-15);
        assert_eq!(Markov3::phi(Correlation::Constant, 1e9, 1e9), 1.0);
    }
}
