//! The plant's truth on the wire: a frame's truth and the end of the run (which carries the final
//! truth and the touchdown) converted to and from their [`interfaces::wire`] messages, bit for
//! bit.

use anyhow::{Result, anyhow, bail};
use harness::run::{FrameTruth, PlantEnd, Touchdown};
use interfaces::conventions::TimeNs;
use interfaces::wire::{EndReason, PlantEndMsg, TruthMsg, TruthStateWire};
use interfaces::{Quat, Vec3};
use sim::dynamics::TruthState;

fn state_wire(x: &TruthState) -> TruthStateWire {
    let q = x.q_body_to_mci;
    TruthStateWire {
        r_mci_m: x.r_mci.into(),
        v_mci_m_s: x.v_mci.into(),
        q_body_to_mci: [q.i, q.j, q.k, q.w],
        omega_body_rad_s: x.omega_body.into(),
        dv_m_s: x.dv_m_s,
    }
}

fn state(w: &TruthStateWire) -> TruthState {
    let [x, y, z, s] = w.q_body_to_mci;
    TruthState {
        r_mci: Vec3::from(w.r_mci_m),
        v_mci: Vec3::from(w.v_mci_m_s),
        // The plant's own unit quaternion, bit for bit: no renormalization on the way.
        q_body_to_mci: Quat::new_unchecked(nalgebra::Quaternion::new(s, x, y, z)),
        omega_body: Vec3::from(w.omega_body_rad_s),
        dv_m_s: w.dv_m_s,
    }
}

/// The truth message of a frame.
pub fn truth_msg(t: &FrameTruth) -> TruthMsg {
    TruthMsg {
        frame: t.k,
        time_ns: t.time.0,
        x: state_wire(&t.x),
        site_mci_m: t.site_mci.into(),
        thrust_body_m_s2: t.thrust_body.into(),
    }
}

/// The frame truth of a message.
pub fn frame_truth(m: &TruthMsg) -> FrameTruth {
    FrameTruth {
        k: m.frame,
        time: TimeNs(m.time_ns),
        x: state(&m.x),
        site_mci: Vec3::from(m.site_mci_m),
        thrust_body: Vec3::from(m.thrust_body_m_s2),
    }
}

/// The end message.
pub fn end_msg(e: &PlantEnd, commands_refused: u32) -> PlantEndMsg {
    let td = e.touchdown;
    let z = [0.0; 3];
    PlantEndMsg {
        frames: e.frames,
        reason: e.reason as u32,
        landed: u32::from(td.is_some()),
        touchdown_t_s: td.map_or(0.0, |t| t.t_s),
        touchdown_r_mci_m: td.map_or(z, |t| t.r_mci.into()),
        touchdown_v_mci_m_s: td.map_or(z, |t| t.v_mci.into()),
        touchdown_site_mci_m: td.map_or(z, |t| t.site_mci.into()),
        touchdown_dv_m_s: td.map_or(0.0, |t| t.dv_m_s),
        final_x: state_wire(&e.final_x),
        site_mcmf_m: e.site_mcmf.into(),
        commands_refused,
        reserved: 0,
    }
}

/// The plant end of a message.
pub fn plant_end(m: &PlantEndMsg) -> Result<PlantEnd> {
    let reason = EndReason::from_u32(m.reason).ok_or_else(|| anyhow!("end message: unknown reason {}", m.reason))?;
    let touchdown = match m.landed {
        0 => None,
        1 => Some(Touchdown {
            t_s: m.touchdown_t_s,
            r_mci: Vec3::from(m.touchdown_r_mci_m),
            v_mci: Vec3::from(m.touchdown_v_mci_m_s),
            site_mci: Vec3::from(m.touchdown_site_mci_m),
            dv_m_s: m.touchdown_dv_m_s,
        }),
        v => bail!("end message: landed flag {v}"),
    };
    Ok(PlantEnd {
        frames: m.frames,
        reason,
        touchdown,
        final_x: state(&m.final_x),
        site_mcmf: Vec3::from(m.site_mcmf_m),
    })
}
