//! Where the recording's steps go ([`Sink`]): applied on the recording thread, kept on a tape, or
//! streamed in batches to a replay thread, with the maps composed in parallel tasks and numbered
//! by the slots they fill ([`Queue`] puts them back in order). The sink owns the order of the
//! steps: every step is emitted through it, after the open interval's map ([`Sink::flush`]).

use crate::engine::Numerics;
use crate::engine::maps::{Block, Interval};
use crate::engine::replay::{MapOp, Op, Replay};
use anyhow::{Result, bail};

/// The streamed replay has stopped (on an error of its own, which it reports).
#[derive(Debug)]
pub(crate) struct ReplayStopped;

impl std::fmt::Display for ReplayStopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the replay stopped")
    }
}

impl std::error::Error for ReplayStopped {}

/// A message to a replay: a step in order, or a composed map for its slot.
pub(crate) enum Msg {
    Op(Op),
    /// Consecutive steps, sent together (one wake-up of the replay per batch).
    Ops(Vec<Op>),
    Map(usize, std::sync::Arc<MapOp>),
}

/// Steps per [`Msg::Ops`] batch of a streamed recording.
pub(crate) const STREAM_BATCH: usize = 64;

/// Steps waiting for their maps, applied in order as the maps arrive.
#[derive(Default)]
pub(crate) struct Queue {
    pub(crate) ops: std::collections::VecDeque<Op>,
    pub(crate) maps: std::collections::HashMap<usize, std::sync::Arc<MapOp>>,
}

impl Queue {
    pub(crate) fn take(&mut self, m: Msg) {
        match m {
            Msg::Op(op) => self.ops.push_back(op),
            Msg::Ops(ops) => self.ops.extend(ops),
            Msg::Map(i, map) => {
                self.maps.insert(i, map);
            }
        }
    }

    /// Applies the steps up to the first whose map has not arrived.
    pub(crate) fn drain(&mut self, r: &mut Replay) -> Result<()> {
        loop {
            let ready = match self.ops.front() {
                None => return Ok(()),
                Some(Op::MapSlot(i)) => self.maps.contains_key(i),
                Some(_) => true,
            };
            if !ready {
                return Ok(());
            }
            let op = match self.ops.pop_front() {
                Some(Op::MapSlot(i)) => match self.maps.remove(&i) {
                    Some(m) => Op::Map(m),
                    None => bail!("map {i} went missing"),
                },
                Some(op) => op,
                None => return Ok(()),
            };
            r.apply(&op)?;
        }
    }

    /// Fails if a step is left waiting for a map that never came.
    pub(crate) fn finish(&self) -> Result<()> {
        match self.ops.front() {
            Some(Op::MapSlot(i)) => bail!("map {i} of the recording was never composed"),
            Some(_) => bail!("the recording's steps were left unapplied"),
            None => Ok(()),
        }
    }
}

/// Where the recording's steps go.
pub(crate) enum Out {
    /// Applied on the recording thread, each map composed there, in order.
    Live { replay: Box<Replay>, queue: Queue },
    /// Kept; the maps are composed in parallel and arrive on the channel.
    Tape { ops: Vec<Op> },
    /// Sent, in batches, to a replay that applies them as they arrive, the maps composed in
    /// parallel.
    Stream { batch: Vec<Op> },
}

/// The recording's output, the numbering of its maps and the open block of held coast intervals.
pub(crate) struct Sink {
    pub(crate) out: Out,
    /// Where the parallel tasks send the maps (and a stream its steps); `None` for `Live`.
    pub(crate) tx: Option<std::sync::mpsc::Sender<Msg>>,
    pub(crate) maps: usize,
    pub(crate) block: Option<Block>,
    /// Intervals per block (1: no blocks).
    block_len: usize,
}

impl Sink {
    pub(crate) fn new(out: Out, tx: Option<std::sync::mpsc::Sender<Msg>>, n: &Numerics) -> Sink {
        let block_len = if n.hold_coast && !n.dense { n.coast_block.max(1) } else { 1 };
        Sink { out, tx, maps: 0, block: None, block_len }
    }

    pub(crate) fn emit(&mut self, op: Op) -> Result<()> {
        match &mut self.out {
            Out::Live { replay, queue } => {
                queue.take(Msg::Op(op));
                queue.drain(replay)
            }
            Out::Tape { ops } => {
                ops.push(op);
                Ok(())
            }
            Out::Stream { batch } => {
                batch.push(op);
                if batch.len() >= STREAM_BATCH { self.send_batch() } else { Ok(()) }
            }
        }
    }

    /// Sends a streamed recording's pending steps.
    pub(crate) fn send_batch(&mut self) -> Result<()> {
        let Out::Stream { batch } = &mut self.out else { return Ok(()) };
        if batch.is_empty() {
            return Ok(());
        }
        let ops = std::mem::replace(batch, Vec::with_capacity(STREAM_BATCH));
        match &self.tx {
            Some(tx) if tx.send(Msg::Ops(ops)).is_ok() => Ok(()),
            _ => Err(ReplayStopped.into()),
        }
    }

    /// Numbers the next map and emits its place among the steps.
    pub(crate) fn slot(&mut self) -> Result<usize> {
        let slot = self.maps;
        self.maps += 1;
        self.emit(Op::MapSlot(slot))?;
        Ok(slot)
    }

    /// Composes `iv`'s map for `slots`: here (`Live`) or in a parallel task.
    pub(crate) fn compose<'s>(&mut self, slots: Vec<usize>, iv: Interval, scope: &rayon::Scope<'s>) -> Result<()> {
        match (&mut self.out, &self.tx) {
            (Out::Live { replay, queue }, _) => {
                if let Some(m) = iv.compose() {
                    let m = std::sync::Arc::new(m);
                    for s in slots {
                        queue.take(Msg::Map(s, m.clone()));
                    }
                }
                queue.drain(replay)
            }
            (_, Some(tx)) => {
                let tx = tx.clone();
                scope.spawn(move |_| {
                    if let Some(m) = iv.compose() {
                        let m = std::sync::Arc::new(m);
                        for s in slots {
                            // A replay that stopped has its error; the recording sees it too.
                            let _ = tx.send(Msg::Map(s, m.clone()));
                        }
                    }
                });
                Ok(())
            }
            _ => bail!("the recording has nowhere to send its maps"),
        }
    }

    /// Ends the interval: its map (if any frame or guidance step entered it) is emitted; a run of
    /// held coast frames joins the open block.
    pub(crate) fn flush<'s>(&mut self, iv: &mut Interval, scope: &rayon::Scope<'s>) -> Result<()> {
        let iv = std::mem::take(iv);
        if iv.jobs.is_empty() {
            return Ok(());
        }
        let held = if self.block_len > 1 { iv.held_key() } else { None };
        let Some(key) = held else {
            self.close_block(scope)?;
            let slot = self.slot()?;
            return self.compose(vec![slot], iv, scope);
        };
        let fits = self.block.as_ref().is_some_and(|b| b.ivs.first().and_then(Interval::held_key) == Some(key));
        if !fits {
            self.close_block(scope)?;
        }
        let slot = self.slot()?;
        let b = self.block.get_or_insert_with(Block::default);
        b.slots.push(slot);
        b.ivs.push(iv);
        if b.slots.len() >= self.block_len {
            self.close_block(scope)?;
        }
        Ok(())
    }

    /// Composes the open block: its middle interval's map for all of its intervals (an even block
    /// is its first intervals, odd in number, and its last on its own).
    pub(crate) fn close_block<'s>(&mut self, scope: &rayon::Scope<'s>) -> Result<()> {
        let Some(Block { mut slots, mut ivs }) = self.block.take() else { return Ok(()) };
        if ivs.len().is_multiple_of(2)
            && let (Some(s), Some(iv)) = (slots.pop(), ivs.pop())
        {
            self.compose(vec![s], iv, scope)?;
        }
        let mid = ivs.len() / 2;
        match ivs.into_iter().nth(mid) {
            Some(iv) => self.compose(slots, iv, scope),
            None => Ok(()),
        }
    }
}
