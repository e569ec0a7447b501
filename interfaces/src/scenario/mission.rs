//! The run's setting: rates and run limits, the Moon's orientation at the epoch, the landing site,
//! the descent orbit, the vehicle and the powered-descent-initiation trigger.

use serde::{Deserialize, Serialize};

/// Rates and run limits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// Minor-frame rate: IMU, state propagation, attitude control, plant integration \[Hz\].
    /// Must divide 1e9 so that the frame is a whole number of nanoseconds.
    pub minor_frame_hz: u32,
    /// Guidance runs every this many minor frames.
    pub guidance_divider: u32,
    /// The run is stopped (and reported as not landed) after this much flight time \[s\].
    pub max_flight_time_s: f64,
    /// The UTC instant of flight time zero, `YYYY-MM-DDTHH:MM:SSZ`: recordings stamp every
    /// message with it plus the flight time. It labels time only (the Moon's orientation is
    /// `moon.initial_meridian_deg`). Optional: [`super::UtcEpoch::DEFAULT`].
    #[serde(default)]
    pub epoch_utc: super::UtcEpoch,
}

/// Moon orientation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoonConfig {
    /// Inertial longitude θ0 of the lunar prime meridian at the epoch (Eq. 3.1) \[deg\].
    pub initial_meridian_deg: f64,
}

/// Landing site (on the mean sphere, Eq. 3.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteConfig {
    /// Selenocentric latitude \[deg\].
    pub latitude_deg: f64,
    /// Moon-fixed longitude \[deg\].
    pub longitude_deg: f64,
    /// Approach azimuth, from local north toward east; the landing frame's downrange axis \[deg\].
    pub approach_azimuth_deg: f64,
}

/// Keplerian descent orbit at the start of the run (MCI). Unused when the scenario gives a
/// `[start]` on the final approach ([`StartConfig`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitConfig {
    /// Periapsis altitude above R_moon \[km\].
    pub periapsis_altitude_km: f64,
    /// Apoapsis altitude above R_moon \[km\].
    pub apoapsis_altitude_km: f64,
    /// Inclination to the MCI equator \[deg\].
    pub inclination_deg: f64,
    /// Right ascension of the ascending node \[deg\].
    pub raan_deg: f64,
    /// Argument of periapsis \[deg\].
    pub arg_periapsis_deg: f64,
    /// True anomaly at the start of the run (180 = apoapsis) \[deg\].
    pub start_true_anomaly_deg: f64,
}

/// Vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// Inertia tensor about the centre of mass, body axes, rows \[kg·m²\]. Not given by the
    /// thesis: an Altair-class value (`docs/thesis-notes.md`, "Gaps").
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// Unit vector of the fixed main-engine thrust direction, body axes (Eq. 4.4) \[-\].
    pub engine_axis_body: [f64; 3],
}

/// Which quantity triggers powered descent initiation (Eqs. 6.21-6.31).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PdiTrigger {
    /// Estimated slant range to the site ρ₁ (Eq. 6.21).
    Slant,
    /// Estimated great-circle range ρ₂ = R_moon α (Eq. 6.23).
    GreatCircle,
    /// Estimated site-horizontal range ρ₃ = r sin α (Eq. 6.27).
    Horizontal,
    /// A fixed time after the epoch.
    Time,
}

/// PDI trigger.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdiConfig {
    /// Trigger quantity.
    pub trigger: PdiTrigger,
    /// Range at which PDI fires, for the range triggers \[km\].
    pub range_km: f64,
    /// Time after the epoch at which PDI fires, for the time trigger \[s\].
    pub time_s: f64,
}

/// The engine axis of a [`StartConfig`] that gives none: the local vertical.
fn local_vertical() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// A run that starts on the final approach instead of on the descent orbit: the vehicle's state
/// at flight time 0, relative to the landing site (section 7.2 of the thesis starts its
/// trajectories at the last hazard-detection scan, 100 m to 2 km from the site).
///
/// The plant builds the initial truth state from it (`sim::plant::nominal_initial_state`) with
/// the conventions of the guidance targets (`fsw::guidance::target_mci`): the site at t = 0 on
/// the rotating Moon, `r = R p`, `v = R (v_M + ω × p)` with `p` the site plus the offset in the
/// Moon-fixed landing frame and `v_M` the velocity over the rotating surface. With it the
/// `[orbit]` section is still required (the file format does not change) but unused, and PDI must
/// be triggered by time (validation): a range trigger arms only once it has seen the range above
/// its threshold, which a start near the site never shows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartConfig {
    /// Position relative to the site, landing frame (x downrange, y crossrange, z up) \[m\].
    pub position_lf_m: [f64; 3],
    /// Velocity relative to the rotating surface, landing frame \[m/s\].
    pub velocity_lf_m_s: [f64; 3],
    /// Direction of the engine axis (the thrust) at t = 0, landing frame, a unit vector \[-\];
    /// the body rotates with the surface (ω_body = ω_moon). Optional: the local vertical. A
    /// designed final approach (`analysis::design::final_approach`) gives the direction of the
    /// thrust its guidance commands at t = 0, so that the approach starts without a steering
    /// transient.
    #[serde(default = "local_vertical")]
    pub engine_axis_lf: [f64; 3],
}
