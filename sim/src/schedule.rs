//! When the aiding sensors sample: each sensor owns its schedule.
//!
//! A windowed sensor (altimeter, TRN, velocimeter on altitude; the HDA imager on the slant range
//! to the site) is switched on when its window opens on the truth: its first sample is at the
//! first sampling epoch (a covariance epoch of the flight software, so that every update falls on
//! one) at which the truth is inside the window, then one per period for as long as it stays
//! inside; leaving the window switches it off, and a window entered again starts again. A sensor
//! with a sample limit (the HDA's single scan) stops after that many. A sensor given a phase samples instead on the time grid
//! `phase + k · period` from t = 0 while inside its window (the star tracker, always inside, on
//! the grid from 0).
//!
//! A global grid for every sensor would make a cycle study measure the grid's phase: in the 31 s
//! the baseline reference spends between 6 and 4 km, a 30 s and a 60 s TRN cycle would both put
//! their one fix at the same grid point.
//!
//! The same state machine decides the plant's samples and, in LinCov, which recorded samples a
//! case's plant would have made (the recording marks every sampling epoch with the plant's
//! altitude), so the two cannot drift apart.

use interfaces::errspec::{ErrorSpec, WindowSpec};
use interfaces::msgs::Sensor;

/// The aiding sensors in schedule order (index `Sensor as usize - 1`).
pub const AIDING: [Sensor; 5] = [Sensor::StarTracker, Sensor::Altimeter, Sensor::Trn, Sensor::Velocimeter, Sensor::Hda];

/// One sensor's schedule and its state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorSchedule {
    /// Period \[frames\].
    pub period: u64,
    /// Phase of the time grid \[frames\], if the sensor is on one.
    pub phase: Option<u64>,
    /// Operating window (altitude or slant range on the truth).
    pub window: WindowSpec,
    /// The epoch of the first sample since the window last opened.
    started: Option<u64>,
    /// Samples taken so far.
    taken: u32,
}

impl SensorSchedule {
    /// Whether the sensor samples at sampling epoch `k` with the truth at `altitude_m` and
    /// `slant_range_m` from the site (advances the window's state; call once per sampling epoch,
    /// in order).
    pub fn sample(&mut self, k: u64, altitude_m: f64, slant_range_m: f64) -> bool {
        if !self.window.contains(self.window.quantity(altitude_m, slant_range_m)) {
            self.started = None;
            return false;
        }
        if self.window.max_samples != 0 && self.taken >= self.window.max_samples {
            return false;
        }
        let from = match self.phase {
            Some(p) if k < p => return false,
            Some(p) => p,
            None => *self.started.get_or_insert(k),
        };
        let due = (k - from).is_multiple_of(self.period);
        self.taken = self.taken.saturating_add(u32::from(due));
        due
    }

    /// Whether its samples at some sampling epochs are a subset of `other`'s at the same epochs
    /// for any truth, as far as the schedules alone can tell: both on grids whose points include
    /// this one's, or `other` sampling at every epoch inside a window that contains this one.
    pub fn subset_of(&self, other: &SensorSchedule, grid: u64) -> bool {
        let inside = self.window.on == other.window.on
            && self.window.min_m >= other.window.min_m
            && self.window.max_m <= other.window.max_m
            // A limited sensor's samples are the first of the unlimited one's.
            && (other.window.max_samples == 0 || self.window.max_samples.wrapping_sub(1) < other.window.max_samples);
        let every_epoch = other.period == grid && other.phase.is_none_or(|p| p.is_multiple_of(grid));
        let same_start = match (self.phase, other.phase) {
            (Some(a), Some(b)) => a >= b && (a - b).is_multiple_of(other.period),
            // Both start when the same window opens.
            (None, None) => {
                self.window
                    == WindowSpec {
                        period_s: self.window.period_s,
                        max_samples: self.window.max_samples,
                        ..other.window
                    }
            }
            _ => false,
        };
        inside && (every_epoch || (same_start && self.period.is_multiple_of(other.period)))
    }
}

/// The five aiding sensors' schedules (star tracker, altimeter, TRN, velocimeter, HDA).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedules {
    /// Sampling epochs are the frames that are multiples of `grid`.
    pub grid: u64,
    /// Per sensor, in [`AIDING`] order.
    pub sensors: [SensorSchedule; 5],
}

impl Schedules {
    /// The schedules of `spec` for minor frames of `frame_s` and sampling epochs every `grid`
    /// frames (the covariance interval; the scenario's periods and phases are multiples of it).
    pub fn new(spec: &ErrorSpec, frame_s: f64, grid: u64) -> Schedules {
        let frames = |s: f64| ((s / frame_s).round() as u64).max(1);
        let one = |w: &WindowSpec| SensorSchedule {
            period: frames(w.period_s),
            phase: w.phase_s.map(|p| (p / frame_s).round() as u64),
            window: *w,
            started: None,
            taken: 0,
        };
        Schedules {
            grid: grid.max(1),
            sensors: [
                one(&spec.star_tracker),
                one(&spec.altimeter_window),
                one(&spec.trn_window),
                one(&spec.velocimeter_window),
                one(&spec.hda_window),
            ],
        }
    }

    /// Which sensors sample at frame `k` with the truth at `altitude_m` and `slant_range_m` from
    /// the site (none off the sampling epochs; call once per frame or once per sampling epoch, in
    /// order).
    pub fn sample(&mut self, k: u64, altitude_m: f64, slant_range_m: f64) -> [bool; 5] {
        if !k.is_multiple_of(self.grid) {
            return [false; 5];
        }
        let mut out = [false; 5];
        for (o, s) in out.iter_mut().zip(self.sensors.iter_mut()) {
            *o = s.sample(k, altitude_m, slant_range_m);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(period_s: f64, lo: f64, hi: f64, phase_s: Option<f64>) -> SensorSchedule {
        let w = WindowSpec::altitude(period_s, lo, hi, phase_s);
        SensorSchedule { period: period_s as u64, phase: phase_s.map(|p| p as u64), window: w, started: None, taken: 0 }
    }

    /// Epochs (frames of 1 s here) at which a sensor samples along a descent of 100 m/s from
    /// 10 km.
    fn samples(mut s: SensorSchedule, epochs: u64) -> Vec<u64> {
        (0..epochs).filter(|&k| s.sample(k, 10_000.0 - 100.0 * k as f64, f64::NAN)).collect()
    }

    #[test]
    fn the_first_sample_is_when_the_window_opens() {
        // The window 6-4 km opens at 40 s (6 km) and closes after 60 s (4 km).
        assert_eq!(samples(window(10.0, 4000.0, 6000.0, None), 100), [40, 50, 60]);
        assert_eq!(samples(window(30.0, 4000.0, 6000.0, None), 100), [40]);
        assert_eq!(samples(window(7.0, 4000.0, 6000.0, None), 100), [40, 47, 54]);
        // A phase puts it on the time grid instead (the old rule: phase 0).
        assert_eq!(samples(window(30.0, 4000.0, 6000.0, Some(0.0)), 100), [60]);
        assert_eq!(samples(window(10.0, 4000.0, 6000.0, Some(5.0)), 100), [45, 55]);
    }

    #[test]
    fn a_window_entered_again_starts_again() {
        let mut s = window(10.0, 0.0, 5000.0, None);
        let alt = |k: u64| if (20..30).contains(&k) { 6000.0 } else { 1000.0 };
        let got: Vec<u64> = (0..45).filter(|&k| s.sample(k, alt(k), f64::NAN)).collect();
        assert_eq!(got, [0, 10, 30, 40]);
    }

    #[test]
    fn off_epoch_frames_never_sample_nor_change_the_state() {
        let spec = ErrorSpec::from_scenario(&crate::scenario::baseline());
        let mut a = Schedules::new(&spec, 0.02, 50);
        let mut b = a;
        for k in 0..100_000u64 {
            let alt = 25_000.0 - 0.25 * k as f64;
            let da = a.sample(k, alt, alt);
            if k.is_multiple_of(50) {
                assert_eq!(da, b.sample(k, alt, alt), "frame {k}");
            } else {
                assert_eq!(da, [false; 5]);
            }
        }
    }

    #[test]
    fn the_imager_scans_in_its_slant_range_window_and_stops_at_its_limit() {
        // Slant range 2100 m falling by 10 m per epoch; altitude irrelevant (NaN would fail any
        // altitude window).
        let mut w = window(10.0, 30.0, 2000.0, None);
        w.window.on = interfaces::errspec::WindowOn::SlantRange;
        let range = |k: u64| 2100.0 - 10.0 * k as f64;
        let mut s = w;
        let got: Vec<u64> = (0..300).filter(|&k| s.sample(k, f64::NAN, range(k))).collect();
        // Opens at k = 10 (2000 m), closes after k = 207 (30 m).
        assert_eq!(got.first(), Some(&10));
        assert_eq!(got.last(), Some(&200));
        assert_eq!(got.len(), 20);
        // Case 1 of Table 7.4: one scan, at the first epoch inside the window.
        let mut once = w;
        once.window.max_samples = 1;
        let mut s = once;
        let got: Vec<u64> = (0..300).filter(|&k| s.sample(k, f64::NAN, range(k))).collect();
        assert_eq!(got, [10]);
        // The single scan is the first of the unlimited schedule's: a subset of its epochs.
        assert!(once.subset_of(&w, 1));
        assert!(!w.subset_of(&once, 1));
    }

    #[test]
    fn subsets_are_what_the_schedules_guarantee() {
        let base = window(10.0, 4000.0, 6000.0, None);
        assert!(window(30.0, 4000.0, 6000.0, None).subset_of(&base, 1));
        assert!(!window(15.0, 4000.0, 6000.0, None).subset_of(&base, 1));
        // Another window opens at another epoch: only a base sampling every epoch serves it.
        assert!(!window(10.0, 4000.0, 5000.0, None).subset_of(&base, 1));
        assert!(window(10.0, 4000.0, 5000.0, None).subset_of(&window(1.0, 0.0, 9000.0, None), 1));
        assert!(window(20.0, 4000.0, 6000.0, Some(10.0)).subset_of(&window(10.0, 0.0, 6000.0, Some(0.0)), 1));
        assert!(!window(20.0, 4000.0, 6000.0, Some(5.0)).subset_of(&window(10.0, 0.0, 6000.0, Some(0.0)), 1));
        assert!(!window(10.0, 4000.0, 7000.0, None).subset_of(&window(1.0, 4000.0, 6000.0, None), 1));
    }
}
