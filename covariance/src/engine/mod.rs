//! The LinCov run (thesis section 5.3): along the noise-free reference flown by the real
//! partition on the noise-free plant, the augmented covariance `C_A` of true and navigation
//! dispersions and the guidance memory is propagated with the closed loop's exact per-frame
//! linearization, updated where the flight software updates (Eq. 2.59), shaped at a range-
//! triggered PDI (Eqs. 6.1-6.11, β = 0), and the onboard covariance `P̂` is carried alongside by
//! the flight software's own filter code on the flight software's rate groups.
//!
//! Per frame `k−1 → k` the map is, in the order the closed loop runs it: the command of frame
//! `k−1` (a linear function of the estimate and the held guidance), the plant's RK4 step under
//! it (truth, with thrust and torque errors and white accelerations), the IMU increments the plant
//! produces, the gyro correction and the filter's midpoint propagation on them; at a covariance
//! epoch `C_A` is propagated with the product of the frames' maps and the measurement updates of
//! the frame applied; then the guidance memory (on the guidance rate group). Within an interval
//! the fast block (35 states) is composed exactly frame by frame; sites rotate and parameters
//! decay exactly; the frames' white noise is accumulated exactly through the same products.
//!
//! The parts:
//! * `options`: what a run computes ([`Options`]) and how ([`Numerics`]);
//! * `recording`: the partition flies the noise-free plant and a listener to it emits the steps
//!   along the reference, applied, streamed to a replay thread or kept;
//! * `maps`: one frame's linearization, the frame maps and their composition per interval, held
//!   coast and powered frames;
//! * `noise`: the maps' white process noise, by kind;
//! * `replay`: the steps and the replay that applies them with one case's error levels;
//! * `propagate`: the arithmetic on `C_A` (propagation, update, shaping, the semi-definiteness
//!   check);
//! * `records`: what a run reports ([`Record`], [`LinCov`]);
//! * `tape`: a kept recording, and which scenarios share one.
//!
//! This module holds [`run`].

use crate::engine::recording::{Msg, Out, Queue, Recorded, ReplayStopped, STREAM_BATCH, Sink, record};
use crate::engine::replay::Replay;
use anyhow::{Result, bail};
use fsw::partition::PartitionConfig;
use interfaces::scenario::Scenario;

mod maps;
mod noise;
mod options;
mod propagate;
mod recording;
mod records;
mod replay;
mod tape;
#[cfg(test)]
mod tests;

pub use options::{BRAKING_CYCLES, BRAKING_TGO_PER_BLOCK, COAST_BLOCK, Numerics, Options};
pub use propagate::{PSD_TOL, psd_within};
pub use recording::{ReferenceFlight, reference_flight, reference_pdi_time};
pub use records::{Cov3, Event, LandingBlocks, LinCov, Record};
pub use tape::{Tape, same_error_levels, same_map_noise, shares_reference, widen_windows};

pub(crate) fn finish(r: Replay, rec: &Recorded, same_filter: bool) -> LinCov {
    LinCov {
        records: r.records,
        t_pdi_s: rec.t_pdi_s,
        pdi_time_sigma_s: r.pdi_sigma,
        shaped: r.shaped,
        p_hat_vs_fsw_max_rel: same_filter.then_some(r.phat_vs_fsw),
        frames: rec.frames,
        min_rel_eigenvalue: r.min_eig,
    }
}

/// Runs LinCov on scenario `s`: the reference flown and its covariance steps applied as they
/// come, by a replay on its own thread while the maps are composed in parallel (or all on the
/// calling thread, in order, with `sequential` or `dense`; the results are the same bit for bit).
pub fn run(s: &Scenario, opts: &Options) -> Result<LinCov> {
    let dt = PartitionConfig::from_scenario(s).gnc.frame_ns as f64 * 1e-9;
    let n = &opts.numerics;
    if n.sequential || n.dense {
        let live = Out::Live { replay: Box::new(Replay::new(s, opts, dt)), queue: Queue::default() };
        let mut sink = Sink::new(live, None, n);
        let rec = rayon::scope(|sc| record(s, opts, &mut sink, sc))?;
        let Sink { out: Out::Live { replay, queue }, .. } = sink else { bail!("the live sink changed") };
        queue.finish()?;
        return Ok(finish(*replay, &rec, true));
    }
    let (tx, rx) = std::sync::mpsc::channel::<Msg>();
    let replay = Replay::new(s, opts, dt);
    std::thread::scope(|ts| {
        let consumer = ts.spawn(move || -> Result<Replay> {
            let mut r = replay;
            let mut q = Queue::default();
            for m in rx {
                q.take(m);
                q.drain(&mut r)?;
            }
            q.finish()?;
            Ok(r)
        });
        let mut sink = Sink::new(Out::Stream { batch: Vec::with_capacity(STREAM_BATCH) }, Some(tx), n);
        let rec = rayon::scope(|sc| record(s, opts, &mut sink, sc));
        // The channel closes with the last sender: the sink's here, the map tasks' at the end of
        // the scope.
        drop(sink);
        let replayed = consumer.join().map_err(|_| anyhow::anyhow!("the replay thread panicked"))?;
        match (rec, replayed) {
            (Ok(rec), Ok(r)) => Ok(finish(r, &rec, true)),
            // A replay that failed stopped the recording: its error is the cause.
            (Err(e), Err(why)) if e.is::<ReplayStopped>() => Err(why),
            (Err(e), _) | (Ok(_), Err(e)) => Err(e),
        }
    })
}
