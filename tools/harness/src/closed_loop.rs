//! The in-process closed loop: truth state → navigation state → `fsw` partition → actuator command
//! → plant, one minor frame at a time. In this issue the navigation state is the truth (perfect
//! navigation) and every error source is off: that loop produces the reference trajectory.

use anyhow::{Result, bail};
use fsw::config::GncConfig;
use fsw::gnc::Gnc;
use fsw::reference::{Knot, ReferenceTable};
use interfaces::Vec3;
use interfaces::constants::R_MOON_M;
use interfaces::conventions::{TimeNs, mcmf_to_mci, omega_moon_mci, to_thesis};
use interfaces::msgs::{NavState, Phase};
use interfaces::scenario::Scenario;
use sim::dynamics::{StepInputs, TruthState, Vehicle, rk4_step};
use sim::site::Site;

/// One recorded frame (state at the start of the frame and the command applied over it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time since the epoch \[ns\].
    pub time: TimeNs,
    /// Phase of the command.
    pub phase: Phase,
    /// Truth state at the frame start.
    pub x: TruthState,
    /// Site position, MCI \[m\].
    pub r_site_mci: Vec3,
    /// Commanded thrust acceleration, body \[m/s²\].
    pub thrust_cmd_body: Vec3,
    /// Commanded torque, body \[N·m\].
    pub torque_cmd_body: Vec3,
    /// Guidance total-acceleration command, MCI \[m/s²\].
    pub a_guid_mci: Vec3,
    /// Guidance jerk feed-forward, MCI \[m/s³\].
    pub jerk_guid_mci: Vec3,
    /// Angle between the engine axis and the desired thrust direction \[rad\].
    pub pointing_error_rad: f64,
}

/// The touchdown crossing, interpolated inside the frame where the truth height above the site
/// went through zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Touchdown {
    /// Time since the epoch \[s\].
    pub t_s: f64,
    /// Truth state at touchdown (linear interpolation within the frame).
    pub x: TruthState,
    /// Site position, MCI \[m\].
    pub r_site_mci: Vec3,
}

/// A closed-loop run.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// Minor-frame period \[s\].
    pub frame_s: f64,
    /// Every frame.
    pub samples: Vec<Sample>,
    /// Index of the first sample of each phase, in flight order (absent phases are `None`).
    pub phase_start: [Option<usize>; 6],
    /// PDI time \[s\].
    pub t_pdi_s: Option<f64>,
    /// Touchdown, if reached.
    pub touchdown: Option<Touchdown>,
}

/// The navigation message built from the truth (perfect navigation).
pub fn perfect_nav(time: TimeNs, x: &TruthState, r_site: &Vec3) -> NavState {
    NavState {
        time,
        r_mci_m: x.r_mci.into(),
        v_mci_m_s: x.v_mci.into(),
        q_body_to_mci: to_thesis(&x.q_body_to_mci),
        omega_body_rad_s: x.omega_body.into(),
        r_site_mci_m: (*r_site).into(),
        ..NavState::default()
    }
}

/// Flies the scenario with perfect navigation and no errors. With `reference`, PD phases correct
/// about it; `use_reference_laws` flies every phase's reference law instead (to make that table).
pub fn fly(s: &Scenario, use_reference_laws: bool, reference: Option<&ReferenceTable>) -> Result<Trajectory> {
    let cfg = GncConfig::from_scenario(s, use_reference_laws);
    let mut gnc = match Gnc::new(cfg, reference) {
        Ok(g) => g,
        Err(e) => bail!("flight software refused its configuration: {e:?}"),
    };
    let vehicle = Vehicle::new(cfg.inertia_body);
    let site = Site::from_scenario(s);
    let frame_s = cfg.frame_ns as f64 * 1e-9;
    let max_frames = (s.time.max_flight_time_s / frame_s).ceil() as u64;
    let mut x = sim::plant::nominal_initial_state(s);
    let mut traj = Trajectory { frame_s, samples: Vec::new(), phase_start: [None; 6], t_pdi_s: None, touchdown: None };
    for k in 0..max_frames {
        let time = TimeNs(k * cfg.frame_ns);
        let t_s = time.as_secs_f64();
        let r_site = site.r_mci(t_s);
        let out = match gnc.step(&perfect_nav(time, &x, &r_site)) {
            Ok(o) => o,
            Err(e) => bail!("flight software rejected a perfect navigation frame at t = {t_s} s: {e:?}"),
        };
        let phase = out.telemetry.phase;
        let slot = &mut traj.phase_start[phase as usize];
        if slot.is_none() {
            *slot = Some(traj.samples.len());
        }
        if phase == Phase::Braking && traj.t_pdi_s.is_none() {
            traj.t_pdi_s = gnc.t_pdi().map(|t| t.as_secs_f64());
        }
        let thrust = Vec3::from(out.cmd.thrust_accel_body_m_s2);
        let torque = Vec3::from(out.cmd.torque_body_n_m);
        traj.samples.push(Sample {
            time,
            phase,
            x,
            r_site_mci: r_site,
            thrust_cmd_body: thrust,
            torque_cmd_body: torque,
            a_guid_mci: out.telemetry.guidance.a_mci,
            jerk_guid_mci: out.telemetry.guidance.jerk_mci,
            pointing_error_rad: out.telemetry.pointing_error_rad,
        });
        let next = rk4_step(&vehicle, &x, &StepInputs::ideal(thrust, torque), frame_s);
        // Touchdown: the truth height above the site crosses zero during this frame.
        let h0 = height_above_site(&x.r_mci, &r_site);
        let r_site_next = site.r_mci(t_s + frame_s);
        let h1 = height_above_site(&next.r_mci, &r_site_next);
        if traj.t_pdi_s.is_some() && crate::contact(h0, h1) {
            let f = h0 / (h0 - h1);
            let lerp = |a: &Vec3, b: &Vec3| a + (b - a) * f;
            traj.touchdown = Some(Touchdown {
                t_s: t_s + f * frame_s,
                x: TruthState {
                    r_mci: lerp(&x.r_mci, &next.r_mci),
                    v_mci: lerp(&x.v_mci, &next.v_mci),
                    q_body_to_mci: x.q_body_to_mci.slerp(&next.q_body_to_mci, f),
                    omega_body: lerp(&x.omega_body, &next.omega_body),
                    dv_m_s: x.dv_m_s + (next.dv_m_s - x.dv_m_s) * f,
                },
                r_site_mci: lerp(&r_site, &r_site_next),
            });
            break;
        }
        if !next.r_mci.iter().chain(next.v_mci.iter()).all(|c| c.is_finite()) {
            bail!("truth state became non-finite at t = {t_s} s");
        }
        x = next;
    }
    Ok(traj)
}

pub use interfaces::conventions::height_above_site;

/// Flies the scenario as specified: if any phase uses PD guidance, first flies the reference laws
/// to build the onboard reference table, then flies PD about it.
pub fn fly_reference(s: &Scenario) -> Result<Trajectory> {
    let cfg = GncConfig::from_scenario(s, false);
    if !cfg.needs_reference() {
        return fly(s, false, None);
    }
    let nominal = fly(s, true, None)?;
    let table = reference_table(&nominal, 1.0)?;
    fly(s, false, Some(&table))
}

/// Why a reference that did not touch down did not, naming the real cause (for the message of
/// a command that needs a landed reference).
pub fn not_landed_cause(s: &Scenario, traj: &Trajectory) -> String {
    let max_t = s.time.max_flight_time_s;
    let Some(last) = traj.samples.last() else { return "the reference flew no frame".to_owned() };
    let pdi = match traj.t_pdi_s {
        Some(t) => format!("PDI at {t:.2} s"),
        None if s.pdi.trigger == interfaces::scenario::PdiTrigger::Time => {
            format!("PDI never triggered (pdi.time_s = {} s)", s.pdi.time_s)
        }
        None => format!("PDI never triggered (pdi.range_km = {} km not reached)", s.pdi.range_km),
    };
    let r = last.x.r_mci;
    let finite = r.iter().chain(last.x.v_mci.iter()).all(|c| c.is_finite());
    let why = if finite {
        format!("no contact within time.max_flight_time_s = {max_t} s")
    } else {
        "a truth value became non-finite".to_owned()
    };
    format!(
        "the reference did not touch down: {why}; at its last frame (t = {:.2} s, phase {}): altitude {:.1} m, \
         {:.3} km from the site; {pdi}",
        last.time.as_secs_f64(),
        last.phase.name(),
        r.norm() - interfaces::constants::R_MOON_M,
        interfaces::constants::R_MOON_M * r.angle(&last.r_site_mci) * 1e-3,
    )
}

/// Onboard reference table from a trajectory: knots every `spacing_s` after PDI (the knot times
/// must fall on frames), holding position, velocity, guidance acceleration and site.
pub fn reference_table(traj: &Trajectory, spacing_s: f64) -> Result<Box<ReferenceTable>> {
    let Some(i_pdi) = traj.phase_start[Phase::Braking as usize] else { bail!("trajectory never reached PDI") };
    let step = (spacing_s / traj.frame_s).round() as usize;
    if step == 0 || ((step as f64) * traj.frame_s - spacing_s).abs() > 1e-9 {
        bail!("knot spacing {spacing_s} s is not a whole number of frames");
    }
    let mut table = Box::new(ReferenceTable::new(spacing_s).map_err(|e| anyhow::anyhow!("{e:?}"))?);
    let mut i = i_pdi;
    while i < traj.samples.len() {
        let smp = &traj.samples[i];
        table
            .push(Knot { r_mci: smp.x.r_mci, v_mci: smp.x.v_mci, a_mci: smp.a_guid_mci, r_site_mci: smp.r_site_mci })
            .map_err(|e| anyhow::anyhow!("reference table: {e:?}"))?;
        i += step;
    }
    Ok(table)
}

/// Site-relative kinematics of a truth state, for reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relative {
    /// Altitude above the mean sphere \[m\].
    pub altitude_m: f64,
    /// Height above the site along its vertical \[m\].
    pub height_m: f64,
    /// Great-circle range to the site on R_moon \[m\].
    pub range_m: f64,
    /// Position relative to the site in the landing frame (downrange, crossrange, up) \[m\].
    pub pos_lf_m: Vec3,
    /// Surface-relative velocity in the landing frame \[m/s\].
    pub vel_lf_m_s: Vec3,
    /// Surface-relative speed \[m/s\].
    pub speed_m_s: f64,
    /// Horizontal surface-relative speed (local horizontal at the vehicle) \[m/s\].
    pub horizontal_speed_m_s: f64,
    /// Vertical surface-relative velocity, up positive (local vertical at the vehicle) \[m/s\].
    pub vertical_velocity_m_s: f64,
    /// Flight-path angle of the surface-relative velocity above the local horizontal \[deg\].
    pub flight_path_deg: f64,
}

/// Kinematics relative to the site and the rotating surface.
pub fn relative(s: &Scenario, t_s: f64, x: &TruthState, r_site: &Vec3) -> Relative {
    let cfg = GncConfig::from_scenario(s, false);
    let rot = mcmf_to_mci(t_s, cfg.initial_meridian_rad);
    let lf = cfg.landing_frame.lf_to_mcmf;
    let v_surf_mci = x.v_mci - omega_moon_mci().cross(&x.r_mci);
    let up = x.r_mci.normalize();
    let vv = v_surf_mci.dot(&up);
    let vh = (v_surf_mci - up * vv).norm();
    Relative {
        altitude_m: x.r_mci.norm() - R_MOON_M,
        height_m: height_above_site(&x.r_mci, r_site),
        range_m: fsw::trigger::great_circle(&x.r_mci, r_site, R_MOON_M).rho_m,
        pos_lf_m: lf.transpose() * rot.transpose() * (x.r_mci - r_site),
        vel_lf_m_s: lf.transpose() * rot.transpose() * v_surf_mci,
        speed_m_s: v_surf_mci.norm(),
        horizontal_speed_m_s: vh,
        vertical_velocity_m_s: vv,
        flight_path_deg: vv.atan2(vh).to_degrees(),
    }
}
