//! The partition's time base: which frames it accepts by their time, and how it re-synchronises
//! when the source's clock moves.
//!
//! Every sensor frame carries two witnesses of when it was taken: its time, and its index k (the
//! frame source's sequence count, one per 20 ms minor frame). The partition's time is its own: it
//! starts at the first frame and advances only by the frames it accepts, and every time inside the
//! partition (the estimate's, the guidance's, the samples') is on this base. The rule:
//!
//! * A frame is accepted if its index is after the last accepted frame's and its time is after
//!   it by exactly the frames its index says (a gap of frames that never came is bridged: both
//!   witnesses agree that the time passed). Any other frame is refused, counted, and does not move
//!   the clock: a repeated or earlier time, a time ahead of its index (a corrupted or future-dated
//!   timestamp), an index that does not advance. The next frame on time is accepted as if the
//!   refused one had not come.
//! * A sustained disagreement is a source whose clock (or counter) moved: when [`RESYNC_FRAMES`]
//!   consecutive frames are refused while each agrees with the one before it (index and time
//!   advance together), the partition takes the run as having started one frame after its last
//!   accepted frame, adopts the offsets between the source's index and time and its own from then
//!   on (applied to the frame's and every sample's time), counts a re-synchronisation, and
//!   bridges the frames the run spanned as any gap.
//!
//! A single future-dated frame therefore costs one frame; a clock that really moved costs
//! [`RESYNC_FRAMES`] frames of IMU coasting. All arithmetic on times and indices is checked,
//! saturating or wrapping: no value, however absurd, overflows.

use interfaces::conventions::TimeNs;
use interfaces::msgs::SensorFrame;

/// Most propagation steps spent bridging a gap (20 s at 50 Hz): a longer gap is bridged in this
/// many equal, longer steps, so the work stays bounded and the estimate stays on time.
pub const MAX_GAP_FRAMES: u64 = 1000;

/// Consecutive refused but mutually consistent frames after which the partition concludes the
/// source's clock moved and re-synchronises to it (1 s at 50 Hz).
pub const RESYNC_FRAMES: u32 = 50;

/// What the clock makes of a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Admission {
    /// The first frame: the clock starts at its index and time.
    First,
    /// Accepted `frames` frames (`elapsed_ns`) after the last accepted frame.
    Accepted {
        /// Frames since the last accepted frame (1: the next frame).
        frames: u64,
        /// Time since the last accepted frame \[ns\].
        elapsed_ns: u64,
    },
    /// Accepted after a re-synchronisation, `frames` frames (`elapsed_ns`) after the last frame
    /// accepted before the run of refused frames.
    Resynchronised {
        /// Frames bridged: one, plus the run's span.
        frames: u64,
        /// Time bridged \[ns\].
        elapsed_ns: u64,
    },
    /// Refused: its index or time does not follow the last accepted frame's.
    Refused,
}

/// A frame's index and time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Stamp {
    k: u64,
    t: TimeNs,
}

/// A run of refused frames, each agreeing with the one before it (source stamps).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Run {
    first: Stamp,
    latest: Stamp,
    frames: u32,
}

/// The partition's time base.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameClock {
    frame_ns: u64,
    /// The last accepted frame, on the partition's base.
    last: Option<Stamp>,
    /// Source index and time minus the partition's (wrapping): zero until a re-synchronisation.
    index_offset: u64,
    time_offset_ns: u64,
    run: Option<Run>,
    resyncs: u32,
}

impl FrameClock {
    /// A clock for minor frames of `frame_ns`.
    pub fn new(frame_ns: u64) -> FrameClock {
        FrameClock { frame_ns, last: None, index_offset: 0, time_offset_ns: 0, run: None, resyncs: 0 }
    }

    /// Frames and time from `a` to `b` if `b` follows `a`: a later index, and a time later by
    /// exactly as many frames.
    fn follows(&self, a: Stamp, b: Stamp) -> Option<(u64, u64)> {
        let frames = b.k.checked_sub(a.k).filter(|n| *n > 0)?;
        let elapsed = b.t.0.checked_sub(a.t.0)?;
        (frames.checked_mul(self.frame_ns) == Some(elapsed)).then_some((frames, elapsed))
    }

    /// The partition's time of a source time.
    pub fn internal(&self, source: TimeNs) -> TimeNs {
        TimeNs(source.0.wrapping_sub(self.time_offset_ns))
    }

    fn internal_stamp(&self, k: u64, t: TimeNs) -> Stamp {
        Stamp { k: k.wrapping_sub(self.index_offset), t: self.internal(t) }
    }

    /// The last accepted frame's time (partition base).
    pub fn last(&self) -> Option<TimeNs> {
        self.last.map(|s| s.t)
    }

    /// Re-synchronisations so far.
    pub fn resyncs(&self) -> u32 {
        self.resyncs
    }

    /// Admits (or refuses) frame `k` dated `t` by its source.
    pub fn admit(&mut self, k: u64, t: TimeNs) -> Admission {
        let now = self.internal_stamp(k, t);
        let Some(last) = self.last else {
            self.last = Some(now);
            return Admission::First;
        };
        if let Some((frames, elapsed_ns)) = self.follows(last, now) {
            self.run = None;
            self.last = Some(now);
            return Admission::Accepted { frames, elapsed_ns };
        }
        let source = Stamp { k, t };
        let run = match self.run {
            Some(r) if self.follows(r.latest, source).is_some() => {
                Run { first: r.first, latest: source, frames: r.frames.saturating_add(1) }
            }
            _ => Run { first: source, latest: source, frames: 1 },
        };
        if run.frames < RESYNC_FRAMES {
            self.run = Some(run);
            return Admission::Refused;
        }
        // The run's first frame is taken as the frame after the last accepted one.
        let first = Stamp { k: last.k.wrapping_add(1), t: TimeNs(last.t.0.wrapping_add(self.frame_ns)) };
        self.index_offset = run.first.k.wrapping_sub(first.k);
        self.time_offset_ns = run.first.t.0.wrapping_sub(first.t.0);
        let now = self.internal_stamp(k, t);
        self.run = None;
        self.last = Some(now);
        self.resyncs = self.resyncs.saturating_add(1);
        Admission::Resynchronised { frames: now.k.wrapping_sub(last.k), elapsed_ns: now.t.0.wrapping_sub(last.t.0) }
    }

    /// `f` with its frame time and every sample's time on the partition's base.
    pub fn to_internal(&self, f: &SensorFrame) -> SensorFrame {
        let mut g = *f;
        g.time = self.internal(f.time);
        g.imu.time = self.internal(f.imu.time);
        g.star_tracker.time = self.internal(f.star_tracker.time);
        g.altimeter_m.time = self.internal(f.altimeter_m.time);
        g.trn_body_m.time = self.internal(f.trn_body_m.time);
        g.velocimeter_body_m_s.time = self.internal(f.velocimeter_body_m_s.time);
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const F: u64 = 20_000_000;

    fn clock_at(k: u64) -> FrameClock {
        let mut c = FrameClock::new(F);
        assert_eq!(c.admit(0, TimeNs(0)), Admission::First);
        for i in 1..=k {
            assert_eq!(c.admit(i, TimeNs(i * F)), Admission::Accepted { frames: 1, elapsed_ns: F });
        }
        c
    }

    #[test]
    fn a_future_dated_frame_is_refused_and_the_next_frame_on_time_is_accepted() {
        let mut c = clock_at(10);
        assert_eq!(c.admit(11, TimeNs(11 * F + 1_000_000_000_000)), Admission::Refused);
        assert_eq!(c.admit(12, TimeNs(12 * F)), Admission::Accepted { frames: 2, elapsed_ns: 2 * F });
        assert_eq!(c.last(), Some(TimeNs(12 * F)));
        assert_eq!(c.resyncs(), 0);
    }

    #[test]
    fn absurd_times_and_indices_are_refused_without_overflow() {
        let mut c = clock_at(3);
        for (k, t) in [(4, u64::MAX), (4, 1 << 63), (4, 0), (4, 3 * F), (u64::MAX, 4 * F), (3, 4 * F), (5, 4 * F)] {
            assert_eq!(c.admit(k, TimeNs(t)), Admission::Refused, "frame {k} at {t}");
        }
        assert_eq!(c.admit(4, TimeNs(4 * F)), Admission::Accepted { frames: 1, elapsed_ns: F });
    }

    #[test]
    fn a_gap_both_witnesses_agree_on_is_bridged() {
        let mut c = clock_at(1);
        assert_eq!(c.admit(2001, TimeNs(2001 * F)), Admission::Accepted { frames: 2000, elapsed_ns: 2000 * F });
    }

    #[test]
    fn a_clock_that_moved_is_followed_after_the_resync_frames() {
        // Forward 1,000 s, and back 37 s (from 60 s into the flight).
        for jump in [1_000_000_000_000i64, -37_000_000_000] {
            let mut c = clock_at(3000);
            let src = |k: u64| TimeNs(((k * F) as i64 + jump) as u64);
            for k in 3001..(3001 + u64::from(RESYNC_FRAMES) - 1) {
                assert_eq!(c.admit(k, src(k)), Admission::Refused, "jump {jump}, frame {k}");
            }
            let k = 3001 + u64::from(RESYNC_FRAMES) - 1;
            let n = u64::from(RESYNC_FRAMES);
            assert_eq!(c.admit(k, src(k)), Admission::Resynchronised { frames: n, elapsed_ns: n * F }, "jump {jump}");
            assert_eq!(c.resyncs(), 1);
            // On the partition's base the run continues the old clock without a jump.
            assert_eq!(c.internal(src(k)), TimeNs(k * F));
            assert_eq!(c.admit(k + 1, src(k + 1)), Admission::Accepted { frames: 1, elapsed_ns: F });
        }
    }

    #[test]
    fn inconsistent_refused_frames_never_resynchronise() {
        let mut c = clock_at(5);
        // Frames whose times jump about against their indices: never a consistent run.
        for i in 6..(6 + 3 * u64::from(RESYNC_FRAMES)) {
            let t = 1_000_000_000_000 + if i % 2 == 0 { i * F } else { 1_000_000 * F };
            assert_eq!(c.admit(i, TimeNs(t)), Admission::Refused);
        }
        assert_eq!(c.resyncs(), 0);
        let k = 6 + 3 * u64::from(RESYNC_FRAMES);
        assert_eq!(c.admit(k, TimeNs(k * F)), Admission::Accepted { frames: k - 5, elapsed_ns: (k - 5) * F });
    }
}
