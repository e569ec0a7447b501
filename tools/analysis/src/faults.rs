//! The fault campaign (`lander faults`): a seeded schedule of faults per run, the in-process
//! flight with its frame faults injected between the plant and the flight software, and the
//! campaign's table per fault kind.
//!
//! A run's schedule is drawn from the campaign seed and the run index alone
//! ([`schedule`]): the same seed, run and commit give the same faults, the same flight and the
//! same outcome. The first fault drawn decides where the run flies: a process kill
//! ([`FaultKind::is_kill`]) is flown in SIL (the `lander sil` processes, by the command line's
//! orchestration), any other in process ([`fly`]), where [`Injector`] stands between the plant's
//! sensor frames and the partition as a faulty bus would:
//!
//! * a *dropout* removes one sensor's samples (the IMU's, or one aiding sensor's) for 0.1-60 s,
//!   log-uniformly;
//! * a *non-finite*, *malformed* or *outlier* fault changes the first sample of its sensor at or
//!   after its frame: one component NaN or ±inf; the presence word not 0 or 1; the sample moved by
//!   10σ or 1000σ of its sensor's white noise in a random direction (the IMU's σ per frame from
//!   its random walks, the altimeter's by the band the sample falls in);
//! * *stale* delivers, in a frame's place, the frame of 1-250 frames before (its time and index
//!   old); *duplicate* delivers a frame twice; *reordered* withholds a frame and delivers it after
//!   the next one; *future-dated* moves a frame's time ahead of its index by one frame to 10⁶ s,
//!   2⁶³ ns or to the end of time.
//!
//! A frame not delivered leaves the last command applied (the partition did not run, as a host
//! holds its last command); frames delivered together are stepped in order and the last answer
//! applied. Nothing here decides what a fault should do to the flight: the partition's own
//! counters, the run's finiteness and its verdict (`harness::verdict`) say what it did.

use anyhow::Result;
use harness::run::{PlantLoop, RunRecord, RunSummary};
use interfaces::constants::{ARCSEC_RAD, DEG_RAD};
use interfaces::msgs::{ActuatorCmd, SensorFrame, Telemetry};
use interfaces::scenario::Scenario;
use interfaces::wire::EndReason;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Kinds of faults.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// The IMU's samples absent for 0.1-60 s.
    DropoutImu,
    /// One aiding sensor's samples absent for 0.1-60 s.
    DropoutAiding,
    /// One component of a sample NaN, +inf or -inf.
    NonFinite,
    /// A sample's presence word neither present nor absent.
    Malformed,
    /// A sample 10σ of its noise off.
    #[serde(rename = "outlier-10sigma")]
    Outlier10Sigma,
    /// A sample 1000σ of its noise off.
    #[serde(rename = "outlier-1000sigma")]
    Outlier1000Sigma,
    /// An older frame delivered in a frame's place.
    Stale,
    /// A frame delivered twice.
    Duplicate,
    /// A frame delivered after the next one.
    Reordered,
    /// A frame whose time is ahead of its index.
    FutureDated,
    /// SIGKILL of the SIL recorder.
    KillRecorder,
    /// SIGKILL of the SIL flight-software host.
    KillFsw,
    /// SIGKILL of the SIL plant.
    KillPlant,
}

impl FaultKind {
    /// Every kind, in table order.
    pub const ALL: [FaultKind; 13] = [
        FaultKind::DropoutImu,
        FaultKind::DropoutAiding,
        FaultKind::NonFinite,
        FaultKind::Malformed,
        FaultKind::Outlier10Sigma,
        FaultKind::Outlier1000Sigma,
        FaultKind::Stale,
        FaultKind::Duplicate,
        FaultKind::Reordered,
        FaultKind::FutureDated,
        FaultKind::KillRecorder,
        FaultKind::KillFsw,
        FaultKind::KillPlant,
    ];

    /// Table name.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::DropoutImu => "dropout-imu",
            FaultKind::DropoutAiding => "dropout-aiding",
            FaultKind::NonFinite => "non-finite",
            FaultKind::Malformed => "malformed",
            FaultKind::Outlier10Sigma => "outlier-10sigma",
            FaultKind::Outlier1000Sigma => "outlier-1000sigma",
            FaultKind::Stale => "stale",
            FaultKind::Duplicate => "duplicate",
            FaultKind::Reordered => "reordered",
            FaultKind::FutureDated => "future-dated",
            FaultKind::KillRecorder => "kill-recorder",
            FaultKind::KillFsw => "kill-fsw",
            FaultKind::KillPlant => "kill-plant",
        }
    }

    /// A process kill (flown in SIL).
    pub fn is_kill(self) -> bool {
        matches!(self, FaultKind::KillRecorder | FaultKind::KillFsw | FaultKind::KillPlant)
    }

    /// The `lander sil --fault` name of a kind SIL can inject (kills, and the plant's
    /// non-finite, malformed and future-dated frames).
    pub fn sil_name(self) -> Option<&'static str> {
        Some(match self {
            FaultKind::KillRecorder => "kill-recorder",
            FaultKind::KillFsw => "kill-fsw",
            FaultKind::KillPlant => "kill-plant",
            FaultKind::NonFinite => "nonfinite-frame",
            FaultKind::Malformed => "malformed-frame",
            FaultKind::FutureDated => "future-frame",
            _ => return None,
        })
    }
}

/// Which sensor a sample fault hits (index into [`interfaces::msgs::Sensor::ALL`]).
pub type SensorIndex = usize;

/// One scheduled fault. In JSON: `kind`, `frame`, `sensor` by name, `frames`, `component`, the
/// value under the name of what it is (`offset_ns` future-dated, `presence_word` malformed,
/// `injected` non-finite: null, JSON has no NaN or infinity), `direction` as `{x, y, z}` (a unit
/// vector in the sensor's axes), `applied`.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// What.
    pub kind: FaultKind,
    /// The frame it starts at (a sample fault: the first frame at or after it where its sensor
    /// delivers a sample).
    pub frame: u64,
    /// The sensor (dropouts and sample faults).
    pub sensor: SensorIndex,
    /// Frames it lasts (dropouts) or how many frames old the delivered frame is (stale).
    pub frames: u64,
    /// The component changed (non-finite), or 0.
    pub component: usize,
    /// The value put in (non-finite), the offset \[ns\] (future-dated), the presence word
    /// (malformed), or 0.
    pub value: f64,
    /// Direction of an outlier (unit vector).
    pub direction: [f64; 3],
    /// Whether it happened (a sample fault whose sensor never delivered again did not).
    pub applied: bool,
}

impl Serialize for Event {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("kind", &self.kind)?;
        m.serialize_entry("frame", &self.frame)?;
        m.serialize_entry("sensor", interfaces::msgs::Sensor::ALL.get(self.sensor).map_or("none", |x| x.name()))?;
        m.serialize_entry("frames", &self.frames)?;
        m.serialize_entry("component", &self.component)?;
        match self.kind {
            FaultKind::FutureDated => m.serialize_entry("offset_ns", &self.value)?,
            FaultKind::Malformed => m.serialize_entry("presence_word", &self.value)?,
            FaultKind::NonFinite => m.serialize_entry("injected", &self.value)?,
            _ => {}
        }
        let [x, y, z] = self.direction;
        m.serialize_entry("direction", &serde_json_free::Xyz { x, y, z })?;
        m.serialize_entry("applied", &self.applied)?;
        m.end()
    }
}

mod serde_json_free {
    /// A unit vector's components.
    #[derive(serde::Serialize)]
    pub struct Xyz {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }
}

/// splitmix64: the campaign's seeded stream.
#[derive(Clone, Debug)]
struct Rng(u64);

impl Rng {
    fn new(seed: u64, run: u64) -> Rng {
        let mut r = Rng(seed ^ 0x6661_756c_7473_0000u64.wrapping_add(run.wrapping_mul(0x9e37_79b9_7f4a_7c15)));
        r.next();
        r
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }

    fn log_uniform(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + self.unit() * (hi.ln() - lo.ln())).exp()
    }

    fn direction(&mut self) -> [f64; 3] {
        let z = 2.0 * self.unit() - 1.0;
        let phi = std::f64::consts::TAU * self.unit();
        let r = (1.0 - z * z).max(0.0).sqrt();
        [r * phi.cos(), r * phi.sin(), z]
    }
}

/// Components of each sensor's sample (IMU: Δθ then Δv).
const COMPONENTS: [u64; 5] = [6, 4, 1, 3, 3];

/// The faults of run `run` of the campaign seeded `seed`, over a flight of about
/// `expected_frames` frames of `frame_s` seconds. The first is the run's *primary* fault, drawn
/// uniformly over every kind; a kill is alone with, half the time, one frame fault SIL can inject
/// before it; an in-process run has one to three faults, the others drawn over the in-process
/// kinds.
pub fn schedule(seed: u64, run: u64, expected_frames: u64, frame_s: f64) -> Vec<Event> {
    let mut rng = Rng::new(seed, run);
    let last = (expected_frames as f64 * 0.97) as u64;
    let primary = FaultKind::ALL[rng.below(FaultKind::ALL.len() as u64) as usize];
    if primary.is_kill() {
        let frame = 1 + rng.below(last.max(2));
        let mut events = vec![event(&mut rng, primary, frame, frame_s)];
        if rng.below(2) == 1 {
            let kinds = [FaultKind::NonFinite, FaultKind::Malformed, FaultKind::FutureDated];
            let kind = kinds[rng.below(3) as usize];
            let at = 1 + rng.below(frame.max(2) - 1);
            events.insert(0, event(&mut rng, kind, at, frame_s));
        }
        return events;
    }
    let in_process: Vec<FaultKind> = FaultKind::ALL.into_iter().filter(|k| !k.is_kill()).collect();
    let n = 1 + rng.below(3);
    let mut events = Vec::new();
    for i in 0..n {
        let kind = if i == 0 { primary } else { in_process[rng.below(in_process.len() as u64) as usize] };
        let frame = 1 + rng.below(last.max(2));
        events.push(event(&mut rng, kind, frame, frame_s));
    }
    events.sort_by_key(|e| e.frame);
    events
}

fn event(rng: &mut Rng, kind: FaultKind, frame: u64, frame_s: f64) -> Event {
    let mut e =
        Event { kind, frame, sensor: 0, frames: 0, component: 0, value: 0.0, direction: [0.0; 3], applied: false };
    match kind {
        FaultKind::DropoutImu | FaultKind::DropoutAiding => {
            e.sensor = if kind == FaultKind::DropoutImu { 0 } else { 1 + rng.below(4) as usize };
            e.frames = ((rng.log_uniform(0.1, 60.0) / frame_s).round() as u64).max(1);
        }
        FaultKind::NonFinite => {
            e.sensor = rng.below(5) as usize;
            e.component = rng.below(COMPONENTS[e.sensor]) as usize;
            e.value = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.below(3) as usize];
        }
        FaultKind::Malformed => {
            e.sensor = rng.below(5) as usize;
            e.value = f64::from(2 + (rng.next() as u32 % (u32::MAX - 2)));
        }
        FaultKind::Outlier10Sigma | FaultKind::Outlier1000Sigma => {
            e.sensor = rng.below(5) as usize;
            e.component = rng.below(2) as usize;
            e.direction = rng.direction();
        }
        FaultKind::Stale => e.frames = 1 + rng.below(250),
        FaultKind::FutureDated => {
            let frame_ns = frame_s * 1e9;
            e.value = match rng.below(4) {
                0 => (1 + rng.below(50)) as f64 * frame_ns,
                1 => rng.log_uniform(1.0, 1e6) * 1e9,
                2 => 2f64.powi(63),
                _ => f64::INFINITY,
            };
        }
        _ => {}
    }
    e
}

/// The white-noise 1σ of one sample of each sensor the outliers are scaled by.
#[derive(Clone, Copy, Debug)]
struct Sigmas {
    gyro_rad: f64,
    accel_m_s: f64,
    star_rad: f64,
    altimeter_m: [f64; 3],
    trn_m: f64,
    velocimeter_m_s: f64,
}

impl Sigmas {
    fn of(s: &Scenario) -> Sigmas {
        let dt = 1.0 / f64::from(s.time.minor_frame_hz);
        let n = &s.sensors;
        Sigmas {
            gyro_rad: n.gyro.angle_random_walk_deg_rtsec * DEG_RAD * dt.sqrt(),
            accel_m_s: n.accelerometer.velocity_random_walk_mm_s_rtsec * 1e-3 * dt.sqrt(),
            star_rad: n.star_tracker.noise_arcsec * ARCSEC_RAD,
            altimeter_m: [n.altimeter.noise_above_20km_m, n.altimeter.noise_2_to_20km_m, n.altimeter.noise_below_2km_m],
            trn_m: n.trn.noise_m,
            velocimeter_m_s: n.velocimeter.noise_mm_s * 1e-3,
        }
    }
}

/// Hamilton product of quaternions in `[x y z s]` order.
fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn add(v: &mut [f64; 3], d: [f64; 3], scale: f64) {
    for i in 0..3 {
        v[i] += d[i] * scale;
    }
}

/// The faulty bus between the plant and the partition.
#[derive(Debug)]
pub struct Injector {
    events: Vec<Event>,
    sigmas: Sigmas,
    history: VecDeque<SensorFrame>,
    withheld: Option<SensorFrame>,
}

/// Frames of history kept for stale deliveries (the longest age drawn is 250).
const HISTORY: usize = 256;

impl Injector {
    /// A bus with the in-process `events` of a schedule, for scenario `s`.
    pub fn new(s: &Scenario, events: &[Event]) -> Injector {
        Injector {
            events: events.iter().filter(|e| !e.kind.is_kill()).cloned().collect(),
            sigmas: Sigmas::of(s),
            history: VecDeque::with_capacity(HISTORY),
            withheld: None,
        }
    }

    /// The events, with whether each happened.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// What the partition receives in the slot of the plant's frame `sf`, in order (none to two
    /// frames), into `out`.
    pub fn deliver(&mut self, sf: SensorFrame, out: &mut Vec<SensorFrame>) {
        out.clear();
        let k = sf.frame;
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(sf);
        let mut f = sf;
        let sigmas = self.sigmas;
        let (mut stale, mut duplicate, mut withhold) = (None, false, false);
        for e in &mut self.events {
            match e.kind {
                FaultKind::DropoutImu | FaultKind::DropoutAiding
                    if k >= e.frame && k < e.frame.saturating_add(e.frames) =>
                {
                    e.applied = true;
                    set_present(&mut f, e.sensor, interfaces::msgs::ABSENT);
                }
                FaultKind::NonFinite
                | FaultKind::Malformed
                | FaultKind::Outlier10Sigma
                | FaultKind::Outlier1000Sigma
                    if !e.applied && k >= e.frame && (present(&f, e.sensor) || e.kind == FaultKind::Malformed) =>
                {
                    e.applied = true;
                    sample_fault(&mut f, e, &sigmas);
                }
                FaultKind::Stale if k == e.frame => {
                    let age = e.frames as usize;
                    if let Some(old) = self.history.len().checked_sub(age + 1).and_then(|i| self.history.get(i)) {
                        e.applied = true;
                        stale = Some(*old);
                    }
                }
                FaultKind::Duplicate if k == e.frame => {
                    e.applied = true;
                    duplicate = true;
                }
                FaultKind::Reordered if k == e.frame => {
                    e.applied = true;
                    withhold = true;
                }
                FaultKind::FutureDated if k == e.frame => {
                    e.applied = true;
                    let offset = if e.value >= u64::MAX as f64 { u64::MAX } else { e.value as u64 };
                    f.time = interfaces::conventions::TimeNs(f.time.0.saturating_add(offset));
                }
                _ => {}
            }
        }
        let late = self.withheld.take();
        if withhold {
            self.withheld = Some(f);
        } else if let Some(old) = stale {
            out.push(old);
        } else {
            out.push(f);
            if duplicate {
                out.push(f);
            }
        }
        if let Some(l) = late {
            out.push(l);
        }
    }
}

fn present(f: &SensorFrame, sensor: SensorIndex) -> bool {
    let p = match sensor {
        0 => f.imu.present,
        1 => f.star_tracker.present,
        2 => f.altimeter_m.present,
        3 => f.trn_body_m.present,
        _ => f.velocimeter_body_m_s.present,
    };
    p == interfaces::msgs::PRESENT
}

fn set_present(f: &mut SensorFrame, sensor: SensorIndex, word: u32) {
    match sensor {
        0 => f.imu.present = word,
        1 => f.star_tracker.present = word,
        2 => f.altimeter_m.present = word,
        3 => f.trn_body_m.present = word,
        _ => f.velocimeter_body_m_s.present = word,
    }
}

fn sample_fault(f: &mut SensorFrame, e: &Event, s: &Sigmas) {
    match e.kind {
        FaultKind::Malformed => set_present(f, e.sensor, e.value as u32),
        FaultKind::NonFinite => {
            let c = e.component;
            match e.sensor {
                0 if c < 3 => f.imu.value.delta_theta_body_rad[c] = e.value,
                0 => f.imu.value.delta_v_body_m_s[(c - 3).min(2)] = e.value,
                1 => f.star_tracker.value[c.min(3)] = e.value,
                2 => f.altimeter_m.value = e.value,
                3 => f.trn_body_m.value[c.min(2)] = e.value,
                _ => f.velocimeter_body_m_s.value[c.min(2)] = e.value,
            }
        }
        _ => {
            let n = if e.kind == FaultKind::Outlier10Sigma { 10.0 } else { 1000.0 };
            let d = e.direction;
            match e.sensor {
                0 if e.component == 0 => add(&mut f.imu.value.delta_theta_body_rad, d, n * s.gyro_rad),
                0 => add(&mut f.imu.value.delta_v_body_m_s, d, n * s.accel_m_s),
                1 => {
                    let half = 0.5 * n * s.star_rad;
                    let dq = [d[0] * half.sin(), d[1] * half.sin(), d[2] * half.sin(), half.cos()];
                    f.star_tracker.value = quat_mul(f.star_tracker.value, dq);
                }
                2 => {
                    let h = f.altimeter_m.value;
                    let band = if h > 20_000.0 {
                        0
                    } else if h > 2_000.0 {
                        1
                    } else {
                        2
                    };
                    f.altimeter_m.value += d[0].signum() * n * s.altimeter_m[band];
                }
                3 => add(&mut f.trn_body_m.value, d, n * s.trn_m),
                _ => add(&mut f.velocimeter_body_m_s.value, d, n * s.velocimeter_m_s),
            }
        }
    }
}

/// One in-process run flown with its faults.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaultRun {
    /// Its faults, with whether each happened.
    pub events: Vec<Event>,
    /// The run's summary (with its verdict).
    pub summary: RunSummary,
}

/// Flies run `run` of the campaign seeded `seed` with the frame faults of `events`: the dispersed
/// run of `lander run --seed SEED --run RUN`, its sensor frames through an [`Injector`].
pub fn fly(s: &Scenario, seed: u64, run: u64, events: &[Event]) -> Result<FaultRun> {
    let mut fsw = harness::flight_software(s)?;
    let mut plant = PlantLoop::new(s, seed, run, None);
    let mut record = RunRecord::new(plant.frame_s());
    let mut bus = Injector::new(s, events);
    let mut delivered = Vec::with_capacity(3);
    let mut last: Option<(ActuatorCmd, Telemetry)> = None;
    while let Some((sf, truth)) = plant.next_frame() {
        bus.deliver(sf, &mut delivered);
        for f in &delivered {
            let out = fsw.step(f);
            last = Some((out.cmd, out.telemetry));
        }
        // The partition has answered no frame yet (a schedule that withholds the first one): it
        // gets the plant's own, as a host with nothing to hold would have to.
        let (cmd, tel) = match last {
            Some(ct) => ct,
            None => {
                let out = fsw.step(&sf);
                *last.insert((out.cmd, out.telemetry))
            }
        };
        record.observe(&truth, &tel, &cmd);
        let end = plant.apply(&truth, &cmd, &tel);
        if end.is_some() || plant.frames_left() == 0 {
            let reason = end.unwrap_or(EndReason::FrameLimit);
            let r = record.finish(s, seed, run, &plant.end(reason), Some((&truth, &tel)))?;
            return Ok(FaultRun { events: bus.events().to_vec(), summary: r.summary });
        }
    }
    let r = record.finish(s, seed, run, &plant.end(EndReason::FrameLimit), None)?;
    Ok(FaultRun { events: bus.events().to_vec(), summary: r.summary })
}

/// What became of one run of the campaign, however it was flown.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outcome {
    /// Run index.
    pub run: u64,
    /// Its faults, with whether each happened.
    pub events: Vec<Event>,
    /// Flown in SIL.
    pub sil: bool,
    /// It panicked (in process: the flight panicked; SIL: a process exited with a panic's status).
    pub panicked: bool,
    /// It did not finish within the campaign's time limit (or SIL reported a hung process).
    pub hung: bool,
    /// Every truth and estimate value stayed finite (None: unknown, a SIL run without a summary).
    pub finite: Option<bool>,
    /// Covariance faults the partition counted.
    pub covariance_faults: u32,
    /// The run landed and passed its verdict.
    pub verdict_pass: bool,
    /// The run touched down (passed or not).
    pub landed: bool,
    /// A recording was made and is readable (complete, or incomplete as a kill leaves it): SIL
    /// runs; None in process.
    pub recording_readable: Option<bool>,
    /// For a kill: the supervisor detected and reported it as its exit code says (2 for a lost
    /// plant or host, 3 for a lost recorder).
    pub kill_detected: Option<bool>,
    /// What went wrong, when something did (an error, a panic's message, the verdict's failures).
    pub note: String,
}

impl Outcome {
    /// The outcome of an in-process flight.
    pub fn of_flight(run: u64, r: &FaultRun) -> Outcome {
        let v = &r.summary.verdict;
        Outcome {
            run,
            events: r.events.clone(),
            sil: false,
            panicked: false,
            hung: false,
            finite: Some(r.summary.all_finite),
            covariance_faults: r.summary.frame_health[2],
            verdict_pass: v.pass,
            landed: r.summary.landed,
            recording_readable: None,
            kill_detected: None,
            note: v.failures.iter().map(|f| f.text.clone()).collect::<Vec<_>>().join("; "),
        }
    }
}

/// One row of the campaign's table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KindRow {
    /// The fault kind (or "all runs").
    pub kind: String,
    /// Runs with at least one such fault applied.
    pub runs: u64,
    /// Such faults applied.
    pub applied: u64,
    /// Of those runs: panics.
    pub panics: u64,
    /// Hangs.
    pub hangs: u64,
    /// Runs with a non-finite truth or estimate value.
    pub non_finite: u64,
    /// Runs with at least one covariance fault.
    pub covariance_fault_runs: u64,
    /// Covariance faults counted in all.
    pub covariance_faults: u64,
    /// Runs that touched down.
    pub landed: u64,
    /// Runs that passed their verdict.
    pub verdict_pass: u64,
    /// Runs with a recording / with a readable one.
    pub recordings: u64,
    /// Readable recordings.
    pub recordings_readable: u64,
    /// Kills / kills detected and reported.
    pub kills: u64,
    /// Kills detected.
    pub kills_detected: u64,
}

impl KindRow {
    fn add(&mut self, o: &Outcome, applied: u64) {
        self.runs += 1;
        self.applied += applied;
        self.panics += u64::from(o.panicked);
        self.hangs += u64::from(o.hung);
        self.non_finite += u64::from(o.finite == Some(false));
        self.covariance_fault_runs += u64::from(o.covariance_faults > 0);
        self.covariance_faults += u64::from(o.covariance_faults);
        self.landed += u64::from(o.landed);
        self.verdict_pass += u64::from(o.verdict_pass);
        if let Some(r) = o.recording_readable {
            self.recordings += 1;
            self.recordings_readable += u64::from(r);
        }
        if let Some(d) = o.kill_detected {
            self.kills += 1;
            self.kills_detected += u64::from(d);
        }
    }
}

/// The campaign's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Campaign {
    /// Seed.
    pub seed: u64,
    /// Runs.
    pub runs: u64,
    /// One row per fault kind, then one for all runs.
    pub table: Vec<KindRow>,
    /// Every run's outcome.
    pub outcomes: Vec<Outcome>,
    /// Whether the campaign holds: no panic, no hang, no non-finite value, every recording
    /// readable, every kill detected. (Landing verdicts are reported, not required: a fault can
    /// make a landing fail its limits, and the verdict saying so is the software working.)
    pub holds: bool,
}

/// The campaign's table from its outcomes.
pub fn campaign(seed: u64, mut outcomes: Vec<Outcome>) -> Campaign {
    outcomes.sort_by_key(|o| o.run);
    let mut table: Vec<KindRow> =
        FaultKind::ALL.iter().map(|k| KindRow { kind: k.name().to_owned(), ..KindRow::default() }).collect();
    let mut all = KindRow { kind: "all runs".to_owned(), ..KindRow::default() };
    for o in &outcomes {
        for (i, k) in FaultKind::ALL.iter().enumerate() {
            let applied = o.events.iter().filter(|e| e.kind == *k && e.applied).count() as u64;
            if applied > 0 {
                table[i].add(o, applied);
            }
        }
        all.add(o, o.events.iter().filter(|e| e.applied).count() as u64);
    }
    let holds = all.panics == 0
        && all.hangs == 0
        && all.non_finite == 0
        && all.recordings_readable == all.recordings
        && all.kills_detected == all.kills;
    table.push(all);
    Campaign { seed, runs: outcomes.len() as u64, table, outcomes, holds }
}

/// The campaign as a text table.
pub fn campaign_text(c: &Campaign) -> String {
    let mut out = format!(
        "fault campaign: {} runs, seed {}: {}\n",
        c.runs,
        c.seed,
        if c.holds {
            "holds (0 panics, 0 hangs, 0 non-finite, every recording readable, every kill detected)"
        } else {
            "FAILS"
        }
    );
    out.push_str(&format!(
        "{:<18} {:>5} {:>7} {:>6} {:>5} {:>10} {:>9} {:>6} {:>6} {:>9} {:>8}\n",
        "fault",
        "runs",
        "applied",
        "panics",
        "hangs",
        "non-finite",
        "cov-fault",
        "landed",
        "pass",
        "rec read",
        "detected"
    ));
    for r in &c.table {
        let rec = if r.recordings > 0 { format!("{}/{}", r.recordings_readable, r.recordings) } else { "-".into() };
        let det = if r.kills > 0 { format!("{}/{}", r.kills_detected, r.kills) } else { "-".into() };
        out.push_str(&format!(
            "{:<18} {:>5} {:>7} {:>6} {:>5} {:>10} {:>9} {:>6} {:>6} {:>9} {:>8}\n",
            r.kind,
            r.runs,
            r.applied,
            r.panics,
            r.hangs,
            r.non_finite,
            r.covariance_fault_runs,
            r.landed,
            r.verdict_pass,
            rec,
            det
        ));
    }
    out.push_str(
        "(runs: runs with the fault applied; cov-fault: runs with a covariance fault; landed/pass: touched \
         down / passed the [verdict] limits; rec read: SIL recordings readable; detected: kills the supervisor \
         reported)\n",
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn baseline() -> Scenario {
        sim::scenario::baseline()
    }

    /// The JSON name of a kind is its table name.
    #[test]
    fn kinds_have_one_name() {
        for k in FaultKind::ALL {
            assert_eq!(serde_json::to_value(k).unwrap(), k.name());
        }
    }

    #[test]
    fn a_schedule_is_a_function_of_seed_and_run() {
        let a = schedule(7, 3, 198_000, 0.02);
        assert_eq!(a, schedule(7, 3, 198_000, 0.02));
        assert_ne!(a, schedule(7, 4, 198_000, 0.02));
        assert_ne!(a, schedule(8, 3, 198_000, 0.02));
    }

    /// Over many runs every kind is drawn, kills alone (with at most one SIL frame fault before),
    /// dropouts within 0.1-60 s.
    #[test]
    fn schedules_cover_every_kind_within_their_ranges() {
        let mut seen = std::collections::BTreeSet::new();
        for run in 0..2000 {
            let ev = schedule(1, run, 198_000, 0.02);
            assert!(!ev.is_empty() && ev.len() <= 3);
            if ev.iter().any(|e| e.kind.is_kill()) {
                assert!(ev.len() <= 2 && ev.last().unwrap().kind.is_kill());
                assert!(ev.iter().all(|e| e.kind.sil_name().is_some()));
                assert!(ev.windows(2).all(|w| w[0].frame < w[1].frame));
            }
            for e in &ev {
                seen.insert(e.kind);
                assert!(e.frame >= 1 && e.frame < 198_000);
                if matches!(e.kind, FaultKind::DropoutImu | FaultKind::DropoutAiding) {
                    assert!((5..=3000).contains(&e.frames), "{e:?}");
                }
            }
        }
        assert_eq!(seen.len(), FaultKind::ALL.len());
    }

    fn frames(n: u64) -> Vec<SensorFrame> {
        (0..n)
            .map(|k| SensorFrame {
                frame: k,
                time: interfaces::conventions::TimeNs(k * 20_000_000),
                ..SensorFrame::default()
            })
            .collect()
    }

    fn one(kind: FaultKind, frame: u64) -> Event {
        Event {
            kind,
            frame,
            sensor: 0,
            frames: 3,
            component: 0,
            value: 0.0,
            direction: [1.0, 0.0, 0.0],
            applied: false,
        }
    }

    fn delivered(events: &[Event]) -> Vec<u64> {
        let mut bus = Injector::new(&baseline(), events);
        let mut out = Vec::new();
        let mut seq = Vec::new();
        for f in frames(10) {
            bus.deliver(f, &mut out);
            seq.extend(out.iter().map(|f| f.frame));
        }
        assert!(bus.events().iter().all(|e| e.applied));
        seq
    }

    /// The sequence faults deliver what they say, nothing else.
    #[test]
    fn sequence_faults_deliver_what_they_say() {
        assert_eq!(delivered(&[]), (0..10).collect::<Vec<_>>());
        assert_eq!(delivered(&[one(FaultKind::Duplicate, 4)]), [0, 1, 2, 3, 4, 4, 5, 6, 7, 8, 9]);
        assert_eq!(delivered(&[one(FaultKind::Reordered, 4)]), [0, 1, 2, 3, 5, 4, 6, 7, 8, 9]);
        assert_eq!(delivered(&[one(FaultKind::Stale, 6)]), [0, 1, 2, 3, 4, 5, 3, 7, 8, 9]);
    }

    /// A future-dated frame keeps its index; at the end of time it saturates.
    #[test]
    fn a_future_dated_frame_keeps_its_index() {
        let mut e = one(FaultKind::FutureDated, 2);
        e.value = f64::INFINITY;
        let mut bus = Injector::new(&baseline(), &[e]);
        let mut out = Vec::new();
        for f in frames(3) {
            bus.deliver(f, &mut out);
        }
        assert_eq!((out[0].frame, out[0].time.0), (2, u64::MAX));
    }

    /// A 1000σ star-tracker outlier rotates the sample by 1000σ (the quaternion stays a unit one).
    #[test]
    fn an_outlier_moves_its_sample_by_its_sigmas() {
        let s = baseline();
        let mut f = frames(1)[0];
        f.star_tracker = interfaces::msgs::Sample::new(f.time, [0.0, 0.0, 0.0, 1.0]);
        let mut e = one(FaultKind::Outlier1000Sigma, 0);
        e.sensor = 1;
        let mut bus = Injector::new(&s, &[e]);
        let mut out = Vec::new();
        bus.deliver(f, &mut out);
        let q = out[0].star_tracker.value;
        let angle = 2.0 * q[0].atan2(q[3]);
        let expect = 1000.0 * s.sensors.star_tracker.noise_arcsec * ARCSEC_RAD;
        assert!((angle - expect).abs() < 1e-12 * expect, "{angle} vs {expect}");
        assert!(((q.iter().map(|c| c * c).sum::<f64>()) - 1.0).abs() < 1e-15);
    }
}
