//! Seeded random streams. Every random quantity of a run comes from a stream derived from
//! (seed, run, stream id) alone, so a run is reproduced bit for bit from its seed, and adding a
//! consumer to one stream does not shift the numbers another stream draws.

use crate::Vec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Stream identifiers (stable: changing one changes every run's numbers for that source).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum StreamId {
    /// Initial conditions (vehicle state, attitude, site, map).
    InitialConditions = 1,
    /// Markov error-parameter processes (initial draws and driving noise).
    Parameters = 2,
    /// Actuator white noise and random accelerations.
    Actuators = 3,
    /// IMU noise.
    Imu = 4,
    /// Star-tracker noise.
    StarTracker = 5,
    /// Altimeter noise.
    Altimeter = 6,
    /// TRN noise.
    Trn = 7,
    /// Velocimeter noise.
    Velocimeter = 8,
    /// The map errors' driving noise (their initial draws are initial conditions).
    Map = 9,
    /// HDA imager noise.
    Hda = 10,
    /// HDA imager error parameters (initial draws and driving noise): a stream of their own, so
    /// that fitting the imager leaves every other source's numbers as they were.
    HdaParameters = 11,
}

/// SplitMix64 finalizer: decorrelates nearby seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A normal-variate stream.
#[derive(Clone, Debug)]
pub struct Stream(ChaCha8Rng);

impl Stream {
    /// The stream `id` of run `run` of a campaign seeded with `seed`.
    pub fn new(seed: u64, run: u64, id: StreamId) -> Stream {
        let s = mix(mix(mix(seed) ^ run.wrapping_mul(0xD6E8_FEB8_6659_FD93)) ^ (id as u64));
        Stream(ChaCha8Rng::seed_from_u64(s))
    }

    /// A standard normal variate.
    pub fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.0)
    }

    /// Three independent standard normal variates.
    pub fn normal3(&mut self) -> Vec3 {
        Vec3::new(self.normal(), self.normal(), self.normal())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f64> = (0..5).map(|_| 0.0).scan(Stream::new(7, 3, StreamId::Imu), |s, _| Some(s.normal())).collect();
        let b: Vec<f64> = (0..5).map(|_| 0.0).scan(Stream::new(7, 3, StreamId::Imu), |s, _| Some(s.normal())).collect();
        let c: Vec<f64> = (0..5).map(|_| 0.0).scan(Stream::new(7, 4, StreamId::Imu), |s, _| Some(s.normal())).collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut s = Stream::new(1, 0, StreamId::Parameters);
        let n = 200_000;
        let (mut m, mut v) = (0.0, 0.0);
        for _ in 0..n {
            let x = s.normal();
            m += x;
            v += x * x;
        }
        m /= n as f64;
        v = v / n as f64 - m * m;
        // Sample mean σ/√n = 0.0022, sample variance σ²√(2/n) = 0.0032: 5σ bounds.
        assert!(m.abs() < 0.011 && (v - 1.0).abs() < 0.016, "{m} {v}");
    }
}
