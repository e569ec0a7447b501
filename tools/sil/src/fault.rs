//! Injected faults: what `--fault KIND@FRAME` asks for (a kill of one process once the checker
//! has seen a frame, or a malformed or non-finite message at a frame), parsed and printed in
//! that one form.

/// A fault to inject, `KIND@FRAME` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// At which frame (for kills: once the checker has seen this frame).
    pub frame: u64,
}

/// Kinds of injected faults.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// SIGKILL the plant.
    KillPlant,
    /// SIGKILL the flight-software host.
    KillFsw,
    /// SIGKILL the recorder.
    KillRecorder,
    /// The plant publishes the frame with an IMU presence flag of 7.
    MalformedFrame,
    /// The plant publishes the frame with a NaN accelerometer increment.
    NonFiniteFrame,
    /// The host publishes the command with a NaN thrust.
    NonFiniteCmd,
    /// The plant publishes the frame dated 1,000 s in the future (its index unchanged).
    FutureFrame,
}

impl FaultKind {
    const NAMES: [(&'static str, FaultKind); 7] = [
        ("kill-plant", FaultKind::KillPlant),
        ("kill-fsw", FaultKind::KillFsw),
        ("kill-recorder", FaultKind::KillRecorder),
        ("malformed-frame", FaultKind::MalformedFrame),
        ("nonfinite-frame", FaultKind::NonFiniteFrame),
        ("nonfinite-cmd", FaultKind::NonFiniteCmd),
        ("future-frame", FaultKind::FutureFrame),
    ];

    /// Command-line name.
    pub fn name(self) -> &'static str {
        Self::NAMES.iter().find(|(_, k)| *k == self).map_or("?", |(n, _)| n)
    }
}

impl std::str::FromStr for Fault {
    type Err = String;
    fn from_str(s: &str) -> core::result::Result<Fault, String> {
        let names = FaultKind::NAMES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ");
        let (kind, frame) = s.split_once('@').ok_or_else(|| format!("`{s}`: expected KIND@FRAME ({names})"))?;
        let kind = FaultKind::NAMES
            .iter()
            .find(|(n, _)| *n == kind)
            .map(|(_, k)| *k)
            .ok_or_else(|| format!("`{kind}`: unknown fault; expected one of {names}"))?;
        let frame = frame.parse::<u64>().map_err(|e| format!("`{frame}`: {e}"))?;
        if frame == 0 && matches!(kind, FaultKind::MalformedFrame | FaultKind::FutureFrame) {
            return Err("a refused frame 0 leaves the host nothing to hold; use a frame > 0".into());
        }
        Ok(Fault { kind, frame })
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}@{}", self.kind.name(), self.frame)
    }
}
