//! The recording of a reference: the partition flies the noise-free plant once and a listener
//! turns what it reports into the covariance steps along the reference ([`recorder`]), emitted
//! into a sink that applies, keeps or streams them ([`sink`]); the truth sensitivities of the
//! measurements ([`sensitivity`]); the reference flown on its own ([`reference`]).

mod recorder;
mod reference;
mod sensitivity;
mod sink;

pub(crate) use recorder::{Recorded, record};
pub use reference::{ReferenceFlight, reference_flight, reference_pdi_time};
#[cfg(test)]
pub(crate) use sensitivity::{TruthParams, truth_sensitivity};
pub(crate) use sink::{Msg, Out, Queue, ReplayStopped, STREAM_BATCH, Sink};
