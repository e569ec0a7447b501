//! `sim`: the plant. Everything the flight software does not know: the truth and its error
//! processes, the sensors and actuators that see the truth through them.
//!
//! * [`plant`]: the plant of one run: truth, error processes, sensors and actuators, seeded; its
//!   sensor frame and its step under a command.
//! * [`dynamics`]: truth 6-DOF dynamics about the rotating Moon and the RK4 frame step.
//! * [`linear`]: the exact Jacobian of the RK4 frame step (the tangent map LinCov composes).
//! * [`sensors`]: the sensor models as pure functions of the truth and the error parameters.
//! * [`processes`]: the Markov error processes (time- and distance-correlated, constants).
//! * [`random`]: seeded random streams, one per (seed, run, stream).
//! * [`orbit`]: Keplerian elements and the analytic propagation the integrator is checked with.
//! * [`site`]: the landing site on the rotating Moon.
//! * [`scenario`]: scenario files and the embedded presets.
//! * [`schedule`]: when each aiding sensor samples (its window opening on the truth, then its period).
//!
//! The plant never calls flight code: the closed loop is assembled in `tools/harness`.

pub mod dynamics;
pub mod linear;
pub mod orbit;
pub mod plant;
pub mod processes;
pub mod random;
pub mod scenario;
pub mod schedule;
pub mod sensors;
pub mod site;

pub use interfaces::{Mat3, Quat, Vec3};
