//! Error-source groups, switched on or off in the truth model for error budgets. The onboard
//! filter (its covariance and gains) is the same whichever groups are on: a budget asks what each
//! group of real errors does to the flight software as designed.

use fsw::nav::idx;
use serde::{Deserialize, Serialize};

/// One group of error sources.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Group {
    /// Gyro and accelerometer: scale, misalignment, bias, angle and velocity random walk.
    Imu,
    /// Star-tracker alignment and noise.
    StarTracker,
    /// Altimeter scale, bias, terrain bias and noise.
    Altimeter,
    /// TRN scale, misalignment, bias and noise.
    Trn,
    /// The map errors the TRN sees (far and near map, distance-correlated).
    Map,
    /// Velocimeter scale, misalignment, bias and noise.
    Velocimeter,
    /// Main engine and torquers: scale, misalignment, bias, noise.
    Actuators,
    /// Gravity disturbance and the random translational and angular accelerations.
    Gravity,
    /// Initial position, velocity (DSN), attitude and rate.
    Initial,
    /// Landing-site position.
    Site,
    /// HDA imager scale, misalignment, bias and noise.
    Hda,
}

impl Group {
    /// Every group, in budget order.
    pub const ALL: [Group; 11] = [
        Group::Imu,
        Group::StarTracker,
        Group::Altimeter,
        Group::Trn,
        Group::Map,
        Group::Velocimeter,
        Group::Actuators,
        Group::Gravity,
        Group::Initial,
        Group::Site,
        Group::Hda,
    ];

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Group::Imu => "imu",
            Group::StarTracker => "star-tracker",
            Group::Altimeter => "altimeter",
            Group::Trn => "trn",
            Group::Map => "map",
            Group::Velocimeter => "velocimeter",
            Group::Actuators => "actuators",
            Group::Gravity => "gravity",
            Group::Initial => "initial",
            Group::Site => "site",
            Group::Hda => "hda",
        }
    }

    /// Whether scenario `s` has the group's sources at all (the HDA imager is fitted only on the
    /// final approach): a budget lists the groups that are.
    pub fn fitted(self, s: &interfaces::scenario::Scenario) -> bool {
        self != Group::Hda || s.sensors.hda.is_some()
    }

    /// The group owning truth error-state component `i` (layout [`fsw::nav::idx`]).
    pub fn of_state(i: usize) -> Group {
        match i {
            _ if i < idx::POS => Group::Site,
            _ if i < idx::MAP => Group::Initial,
            _ if i < idx::GYRO => Group::Map,
            _ if i < idx::STAR => Group::Imu,
            _ if i < idx::TORQ => Group::StarTracker,
            _ if i < idx::THR + 9 => Group::Actuators,
            _ if i < idx::TRN => Group::Velocimeter,
            _ if i < idx::ACC => Group::Trn,
            _ if i < idx::ALT_SCALE => Group::Imu,
            _ if i < idx::GD => Group::Altimeter,
            _ if i < idx::HDA => Group::Gravity,
            _ => Group::Hda,
        }
    }
}

/// Which groups are on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sources {
    on: [bool; Group::ALL.len()],
}

impl Default for Sources {
    fn default() -> Sources {
        Sources::all()
    }
}

impl Sources {
    /// Every group on.
    pub fn all() -> Sources {
        Sources { on: [true; Group::ALL.len()] }
    }

    /// Only `g` on.
    pub fn only(g: Group) -> Sources {
        let mut on = [false; Group::ALL.len()];
        on[g as usize] = true;
        Sources { on }
    }

    /// Whether `g` is on.
    pub fn has(&self, g: Group) -> bool {
        self.on[g as usize]
    }

    /// 1 if `g` is on, else 0 (a variance factor).
    pub fn factor(&self, g: Group) -> f64 {
        if self.has(g) { 1.0 } else { 0.0 }
    }

    /// Whether every group is on.
    pub fn is_all(&self) -> bool {
        self.on.iter().all(|&b| b)
    }
}
