//! What a LinCov run is asked for ([`Options`]: the analysis' settings) and how its arithmetic is
//! carried out ([`Numerics`]: the numerical presets, which change its cost and, within stated
//! bounds, its last digits, never what it computes).

use crate::sources::Sources;

/// LinCov options: what the analysis computes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Model a range-triggered PDI by covariance shaping (ignored for the time trigger).
    pub shaping: bool,
    /// Spacing of the output grid \[s\].
    pub sample_every_s: f64,
    /// Error sources on in the truth model.
    pub sources: Sources,
    /// Assert that `C_A` stays symmetric positive semi-definite: at every event and every this
    /// many seconds (at every covariance epoch if it is at most the epoch; `None`: never).
    pub check_psd_every_s: Option<f64>,
    /// Report the smallest scaled eigenvalue of `C_A` at the events
    /// ([`LinCov::min_rel_eigenvalue`](crate::LinCov::min_rel_eigenvalue), NaN when off): a
    /// symmetric eigendecomposition of `C_A` per event, a diagnostic that a study of thousands
    /// of cases that reads only its records can leave off.
    pub min_eigenvalue: bool,
    /// How the arithmetic is carried out.
    pub numerics: Numerics,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            shaping: true,
            sample_every_s: 10.0,
            sources: Sources::all(),
            check_psd_every_s: Some(10.0),
            min_eigenvalue: true,
            numerics: Numerics::default(),
        }
    }
}

/// The numerical presets of a LinCov run: where frame maps are held instead of linearized frame
/// by frame, whether the arithmetic is the structured or the plain dense one, where it runs, and
/// how the recording keeps its noise. `lander bench --lincov` reports each preset's speed and its
/// difference from frame by frame, and the tests bound the default's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Numerics {
    /// Hold the coast frames of each covariance interval: the run's first and last frames are
    /// linearized and the mean of their maps is powered over the run (binary powering), instead
    /// of linearizing every frame. Second order in the maps' drift over the interval (1 s).
    pub hold_coast: bool,
    /// With `hold_coast`, consecutive covariance intervals of held coast frames alike (same
    /// frame count, same context) share one map, their middle one's, in blocks of up to this many
    /// (1: every interval its own map; an even block is split into an odd one and its last
    /// interval). Midpoint rule over the block (5 s by default).
    pub coast_block: usize,
    /// In powered flight, hold the frames between two guidance steps (`1`): the run's central
    /// frame is linearized (the two central ones, averaged, for an even count) and its map
    /// powered over the run; the guidance steps are composed as they come. With `k > 1`, runs of
    /// complete guidance cycles (frames, then the guidance step) within a covariance interval are
    /// held too, in blocks of up to `k` cycles, each block the power of its central cycle's map.
    /// `0`: frame by frame. Midpoint rule: second order in the maps' drift over a cycle (0.1 s)
    /// or a block.
    pub held_cycles: usize,
    /// In the braking phase, hold complete guidance cycles in blocks of up to this many (with
    /// `held_cycles` > 0; the larger of the two), each block spanning at most
    /// 1/[`BRAKING_TGO_PER_BLOCK`] of the guidance's time to go: the braking law's gains grow as
    /// 1/t_go², so its maps drift slowly early in the phase and fast at its end, where blocks
    /// shrink to `held_cycles`. An interval that reaches past braking takes `held_cycles`
    /// throughout.
    pub braking_cycles: usize,
    /// The plain dense implementation, for benchmarks and for checking the structured one: every
    /// frame's map is formed as a full `n × n` transition and applied as `Φ C Φᵀ + Q`.
    pub dense: bool,
    /// Compose every interval's map on the recording thread, in order, and apply it at once
    /// (always so for `dense`). Otherwise the maps are composed in parallel while the reference
    /// is flown, and a replay thread applies the steps as their maps arrive ([`crate::run`]) or a
    /// [`crate::Tape`] keeps them; the results are the same bit for bit.
    pub sequential: bool,
    /// Keep the white process noise of the maps apart by kind (thrust, torque, random
    /// translational and angular acceleration, angle and velocity random walk) and weight it in
    /// the replay by the run's sources and noise levels, instead of in the maps: one recording
    /// ([`crate::Tape`]) then serves runs with any sources and other white-noise levels. The
    /// maps' noise products are made six times over.
    pub split_noise: bool,
}

impl Default for Numerics {
    fn default() -> Numerics {
        Numerics {
            hold_coast: true,
            coast_block: COAST_BLOCK,
            held_cycles: 1,
            braking_cycles: BRAKING_CYCLES,
            dense: false,
            sequential: false,
            split_noise: false,
        }
    }
}

impl Numerics {
    /// Every frame linearized on its own (no held maps): what the held maps are checked against.
    pub fn frame_by_frame() -> Numerics {
        Numerics { hold_coast: false, held_cycles: 0, ..Numerics::default() }
    }

    /// These numerics with the maps' white noise kept apart by kind ([`Numerics::split_noise`]).
    pub fn split(self) -> Numerics {
        Numerics { split_noise: true, ..self }
    }
}

/// Intervals of held coast frames per block by default ([`Numerics::coast_block`]; odd: a block
/// has a middle interval).
pub const COAST_BLOCK: usize = 5;

/// Guidance cycles per held block in the braking phase by default ([`Numerics::braking_cycles`]):
/// a covariance interval's ten.
pub const BRAKING_CYCLES: usize = 10;

/// A held block in braking spans at most this fraction's inverse of the time to go
/// ([`Numerics::braking_cycles`]): with the laws' gains as 1/t_go², the maps drift by ~2/t_go per
/// second, so the midpoint rule's error over a block stays of order (2/200)² ≈ 1e-4. At the
/// baseline's 0.1 s cycle, ten-cycle blocks while more than 200 s are to go, down to single
/// cycles below 40 s.
pub const BRAKING_TGO_PER_BLOCK: f64 = 200.0;
