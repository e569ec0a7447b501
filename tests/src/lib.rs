//! Cross-crate integration tests live in `tests/tests/`; this library only holds shared helpers.

use interfaces::scenario::Scenario;

/// The embedded baseline scenario.
pub fn baseline() -> Scenario {
    sim::scenario::baseline()
}
