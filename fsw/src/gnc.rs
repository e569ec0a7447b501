//! The guidance-and-control partition: phase sequencer, PDI trigger, guidance at its rate group,
//! thrust command and steering every minor frame. One [`Gnc::step`] per minor frame.
//!
//! Phase times are counted from the actual PDI time (the frame at which the trigger fired), never
//! from the clock. The guidance law runs every `guidance_divider` frames and at every phase change;
//! the thrust command and the steering law run every frame with the held guidance acceleration and
//! the current attitude estimate.

use crate::Vec3;
use crate::config::{GncConfig, PhaseSpec};
use crate::control::{ideal_direction_rate_mci, steering_torque, thrust_command};
use crate::guidance::{self, GuidanceCmd};
use crate::reference::ReferenceTable;
use crate::trigger;
pub use interfaces::conventions::coast_direction;
use interfaces::conventions::{TimeNs, from_thesis, mcmf_to_mci};
use interfaces::errmodel::ErrorParams;
use interfaces::msgs::{ActuatorCmd, NavState, Phase, PhaseCode};
use interfaces::scenario::{GuidanceLaw, PdiTrigger};

/// Why a frame's input was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepError {
    /// A navigation value was NaN or infinite; the previous command is held.
    NonFiniteNav,
    /// The navigation time did not advance; the previous command is held.
    TimeNotIncreasing,
    /// The attitude quaternion's norm differs from 1 by more than 1e-6; the previous command is held.
    QuaternionNotUnit,
    /// PD guidance is selected but no reference table was provided, or it is too short.
    NoReference,
}

/// What the partition reports each frame besides the command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GncTelemetry {
    /// Phase after this frame's transitions.
    pub phase: Phase,
    /// Time PDI fired, if it has.
    pub t_pdi: Option<TimeNs>,
    /// The range the trigger fired on, with its partials, at the frame PDI fired (`None` at every
    /// other frame, and for the time trigger).
    pub trigger: Option<trigger::Range>,
    /// Whether the guidance law ran this frame (its rate group or a phase change).
    pub guidance_ran: bool,
    /// Held guidance command (total acceleration, MCI).
    pub guidance: GuidanceCmd,
    /// Ideal thrust acceleration, body \[m/s²\].
    pub a_ideal_body: Vec3,
    /// Angle between the engine axis and the desired thrust direction \[rad\].
    pub pointing_error_rad: f64,
    /// Commanded body rate \[rad/s\].
    pub omega_cmd_body: Vec3,
    /// Frames whose input was rejected so far.
    pub rejected_frames: u32,
}

/// Output of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutput {
    /// Actuator command for the coming frame.
    pub cmd: ActuatorCmd,
    /// Telemetry.
    pub telemetry: GncTelemetry,
}

/// The thrust command and steering of one frame ([`Gnc::command_at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Ideal thrust acceleration, body \[m/s²\].
    pub a_ideal_body: Vec3,
    /// Commanded thrust acceleration (compensated for the estimated engine errors), body \[m/s²\].
    pub a_cmd_body: Vec3,
    /// Desired thrust direction, body.
    pub d_body: Vec3,
    /// Commanded body rate \[rad/s\].
    pub omega_cmd_body: Vec3,
    /// Commanded torque, body \[N m\].
    pub torque_body: Vec3,
}

/// The partition's state.
#[derive(Clone, Debug)]
pub struct Gnc<'r> {
    cfg: GncConfig,
    reference: Option<&'r ReferenceTable>,
    phase: Phase,
    t_pdi: Option<TimeNs>,
    last_time: Option<TimeNs>,
    frames: u64,
    guidance: GuidanceCmd,
    last_output: Option<StepOutput>,
    rejected_frames: u32,
    /// Thrust acceleration commanded last frame, body (for the acceleration estimate).
    last_thrust_body: Vec3,
    /// The range trigger is armed once the range has been seen above the threshold.
    trigger_armed: bool,
}

impl<'r> Gnc<'r> {
    /// A partition in the coast phase. `reference` is required when any phase flies PD guidance.
    pub fn new(cfg: GncConfig, reference: Option<&'r ReferenceTable>) -> Result<Gnc<'r>, StepError> {
        if cfg.needs_reference() && reference.is_none_or(|r| r.len() < 2) {
            return Err(StepError::NoReference);
        }
        Ok(Gnc {
            cfg,
            reference,
            phase: Phase::Coast,
            t_pdi: None,
            last_time: None,
            frames: 0,
            guidance: GuidanceCmd { a_mci: Vec3::zeros(), jerk_mci: Vec3::zeros(), tgo_s: 0.0 },
            last_output: None,
            rejected_frames: 0,
            last_thrust_body: Vec3::zeros(),
            trigger_armed: false,
        })
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Time PDI fired.
    pub fn t_pdi(&self) -> Option<TimeNs> {
        self.t_pdi
    }

    /// The last accepted frame's output, which a host holds when a frame is rejected.
    pub fn last_output(&self) -> Option<&StepOutput> {
        self.last_output.as_ref()
    }

    /// Configuration in use.
    pub fn config(&self) -> &GncConfig {
        &self.cfg
    }

    /// End times of the targeted phases relative to PDI \[ns\]: braking, pitch-up, approach.
    fn phase_ends_ns(&self) -> [u64; 3] {
        let b = self.cfg.braking.duration_ns;
        let p = b.saturating_add(self.cfg.pitch_up.duration_ns);
        [b, p, p.saturating_add(self.cfg.approach.duration_ns)]
    }

    /// Start of the current targeted phase relative to PDI \[ns\] and its spec.
    fn phase_spec(&self) -> Option<(u64, &PhaseSpec)> {
        let [b, p, _] = self.phase_ends_ns();
        match self.phase {
            Phase::Braking => Some((0, &self.cfg.braking)),
            Phase::PitchUp => Some((b, &self.cfg.pitch_up)),
            Phase::Approach => Some((p, &self.cfg.approach)),
            _ => None,
        }
    }

    /// One minor frame: sequence phases, run guidance on its rate group, command thrust and torque.
    pub fn step(&mut self, nav: &NavState) -> Result<StepOutput, StepError> {
        if let Some(prev) = self.last_time
            && nav.time <= prev
        {
            self.rejected_frames = self.rejected_frames.saturating_add(1);
            return Err(StepError::TimeNotIncreasing);
        }
        if !nav_is_finite(nav) {
            self.rejected_frames = self.rejected_frames.saturating_add(1);
            return Err(StepError::NonFiniteNav);
        }
        let qn = nav.q_body_to_mci.iter().map(|x| x * x).sum::<f64>();
        if (libm::sqrt(qn) - 1.0).abs() > 1e-6 {
            self.rejected_frames = self.rejected_frames.saturating_add(1);
            return Err(StepError::QuaternionNotUnit);
        }
        self.last_time = Some(nav.time);
        let r = Vec3::from(nav.r_mci_m);
        let site = Vec3::from(nav.r_site_mci_m);

        // --- Sequencer -------------------------------------------------------------------------
        let mut phase_changed = false;
        let mut fired_on = None;
        if self.phase == Phase::Coast {
            // The range alone (not its gradients), and only while the trigger can fire.
            let range = trigger::range_m(self.cfg.pdi_trigger, &r, &site, self.cfg.range_radius_m);
            // A range trigger fires on the downward crossing of its threshold: it is armed once the
            // range has been seen above it. The horizontal range r sin α is also small on the far
            // side of the Moon (α near 180°), so it only counts in the site's hemisphere.
            let fire = match (self.cfg.pdi_trigger, range) {
                (PdiTrigger::Time, _) => nav.time.0 >= self.cfg.pdi_time_ns,
                (kind, Some(rho_m)) => {
                    let valid = kind != PdiTrigger::Horizontal || r.dot(&site) > 0.0;
                    if valid && rho_m > self.cfg.pdi_range_m {
                        self.trigger_armed = true;
                    }
                    valid && self.trigger_armed && rho_m <= self.cfg.pdi_range_m
                }
                (_, None) => false,
            };
            if fire {
                fired_on = trigger::range(self.cfg.pdi_trigger, &r, &site, self.cfg.range_radius_m);
                self.t_pdi = Some(nav.time);
                self.phase = Phase::Braking;
                phase_changed = true;
            }
        }
        if let Some(t_pdi) = self.t_pdi {
            let since = nav.time.0 - t_pdi.0;
            let [b, p, a] = self.phase_ends_ns();
            // Bounded: at most four transitions in one frame (a zero-length phase is skipped).
            for _ in 0..4 {
                let next = match self.phase {
                    Phase::Braking if since >= b => Phase::PitchUp,
                    Phase::PitchUp if since >= p => Phase::Approach,
                    Phase::Approach if since >= a => Phase::TerminalDescent,
                    Phase::TerminalDescent if self.height_above_site(&r, &site) <= self.cfg.cutoff_height_m => {
                        Phase::Touchdown
                    }
                    _ => break,
                };
                self.phase = next;
                phase_changed = true;
            }
        }

        // --- Guidance (rate group, and at every phase change) ---------------------------------
        let guidance_frame = self.frames.is_multiple_of(u64::from(self.cfg.guidance_divider));
        let guidance_ran = guidance_frame || phase_changed;
        if guidance_ran {
            self.guidance = self.guidance_at(nav, &self.last_thrust_body)?;
        }
        self.frames = self.frames.wrapping_add(1);

        // --- Thrust command and steering (every frame) -----------------------------------------
        let c = self.command_at(nav, &self.guidance);
        let (a_ideal_body, a_cmd_body, d_body, omega_cmd_body, torque) =
            (c.a_ideal_body, c.a_cmd_body, c.d_body, c.omega_cmd_body, c.torque_body);
        let axis = self.cfg.engine_axis_body;
        let pointing = libm::acos(axis.dot(&d_body).clamp(-1.0, 1.0));
        let out = StepOutput {
            cmd: ActuatorCmd {
                time: nav.time,
                thrust_accel_body_m_s2: a_cmd_body.into(),
                torque_body_n_m: torque.into(),
                phase: PhaseCode::of(self.phase),
                ..ActuatorCmd::default()
            },
            telemetry: GncTelemetry {
                phase: self.phase,
                t_pdi: self.t_pdi,
                trigger: fired_on,
                guidance_ran,
                guidance: self.guidance,
                a_ideal_body,
                pointing_error_rad: pointing,
                omega_cmd_body,
                rejected_frames: self.rejected_frames,
            },
        };
        self.last_output = Some(out);
        self.last_thrust_body = a_cmd_body;
        Ok(out)
    }

    /// The guidance law of the current phase on `nav`, with the estimated acceleration built from
    /// `last_thrust_body` (the thrust commanded in the previous frame): what [`Gnc::step`] computes
    /// on a guidance frame. A pure function of its inputs and the sequencer state (for
    /// linearization by the covariance analysis).
    pub fn guidance_at(&self, nav: &NavState, last_thrust_body: &Vec3) -> Result<GuidanceCmd, StepError> {
        let r = Vec3::from(nav.r_mci_m);
        let v = Vec3::from(nav.v_mci_m_s);
        let q = from_thesis(nav.q_body_to_mci);
        let site = Vec3::from(nav.r_site_mci_m);
        let g_d = Vec3::from(nav.g_d_mci_m_s2);
        // Estimated acceleration: gravity model plus the thrust last commanded.
        let a_est = crate::control::gravity(&r) + g_d + q * last_thrust_body;
        self.guide(&r, &v, &site, nav.time.as_secs_f64(), nav.time, &a_est)
    }

    /// Thrust command and steering torque of the current phase on `nav` with the held guidance
    /// `guidance`: what [`Gnc::step`] computes every frame. A pure function of its inputs and the
    /// sequencer state.
    pub fn command_at(&self, nav: &NavState, guidance: &GuidanceCmd) -> Command {
        let r = Vec3::from(nav.r_mci_m);
        let v = Vec3::from(nav.v_mci_m_s);
        let q = from_thesis(nav.q_body_to_mci);
        let omega = Vec3::from(nav.omega_body_rad_s);
        let g_d = Vec3::from(nav.g_d_mci_m_s2);
        let xi_thr = ErrorParams {
            scale: Vec3::from(nav.thrust_scale),
            misalignment: Vec3::from(nav.thrust_misalignment_rad),
            bias: Vec3::from(nav.thrust_bias_m_s2),
        };
        let axis = self.cfg.engine_axis_body;
        let (a_ideal_body, a_cmd_body, d_body, omega_cmd_body) = match self.phase {
            Phase::Touchdown => (Vec3::zeros(), Vec3::zeros(), axis, Vec3::zeros()),
            Phase::Coast => {
                let (d_mci, rate_mci) = coast_direction(&r, &v, self.cfg.coast_pitch_rad);
                let d_body = q.inverse() * d_mci;
                (Vec3::zeros(), Vec3::zeros(), d_body, q.inverse() * rate_mci)
            }
            _ => {
                let tc = thrust_command(&guidance.a_mci, &r, &g_d, &q, &xi_thr, &axis);
                let a_ideal_mci = q * tc.a_ideal_body;
                let rate_mci = ideal_direction_rate_mci(&a_ideal_mci, &guidance.jerk_mci, &r, &v);
                let n = tc.a_ideal_body.norm();
                let d_body = if n > 1e-9 { tc.a_ideal_body / n } else { axis };
                (tc.a_ideal_body, tc.a_cmd_body, d_body, q.inverse() * rate_mci)
            }
        };
        let torque_body = if self.phase == Phase::Touchdown {
            Vec3::zeros()
        } else {
            steering_torque(&d_body, &omega_cmd_body, &omega, &self.cfg.inertia_body, &self.cfg.attitude, &axis)
        };
        Command { a_ideal_body, a_cmd_body, d_body, omega_cmd_body, torque_body }
    }

    /// The held guidance command.
    pub fn guidance(&self) -> GuidanceCmd {
        self.guidance
    }

    /// The thrust acceleration commanded in the last frame, body \[m/s²\].
    pub fn last_thrust_body(&self) -> Vec3 {
        self.last_thrust_body
    }

    /// Whether the next [`Gnc::step`] is on the guidance rate group (phase changes also run it).
    pub fn next_is_guidance_frame(&self) -> bool {
        self.frames.is_multiple_of(u64::from(self.cfg.guidance_divider))
    }

    /// Estimated height above the estimated site along the site's vertical \[m\].
    fn height_above_site(&self, r: &Vec3, site: &Vec3) -> f64 {
        let n = site.norm();
        if n <= 0.0 {
            return f64::INFINITY;
        }
        (r - site).dot(&(site / n))
    }

    fn guide(
        &self,
        r: &Vec3,
        v: &Vec3,
        site: &Vec3,
        t_s: f64,
        now: TimeNs,
        a_est: &Vec3,
    ) -> Result<GuidanceCmd, StepError> {
        let zero = GuidanceCmd { a_mci: Vec3::zeros(), jerk_mci: Vec3::zeros(), tgo_s: 0.0 };
        let Some(t_pdi) = self.t_pdi else { return Ok(zero) };
        let since_pdi_s = now.secs_since(t_pdi);
        let pd = |this: &Self| -> Result<GuidanceCmd, StepError> {
            let sample = this.reference.and_then(|t| t.sample(since_pdi_s)).ok_or(StepError::NoReference)?;
            Ok(guidance::pd(r, v, site, &sample, &this.cfg.pd, a_est))
        };
        if let Some((start_ns, spec)) = self.phase_spec() {
            let phase_t0_s = t_pdi.plus_ns(start_ns).as_secs_f64();
            let t_target_s = phase_t0_s + spec.target_time_s;
            let tgo = (t_target_s - t_s).max(self.cfg.tgo_min_s);
            let target = guidance::target_mci(
                site,
                t_s,
                t_target_s,
                self.cfg.initial_meridian_rad,
                &self.cfg.landing_frame,
                &spec.dr_lf,
                &spec.dv_lf,
                &spec.da_lf,
            );
            return match spec.law {
                GuidanceLaw::Linear => Ok(guidance::linear(r, v, &target, tgo)),
                GuidanceLaw::Quadratic => Ok(guidance::quadratic(r, v, &target, tgo)),
                GuidanceLaw::Pd => pd(self),
                GuidanceLaw::Terminal => Ok(zero),
            };
        }
        match (self.phase, self.cfg.terminal_law) {
            (Phase::TerminalDescent, GuidanceLaw::Pd) => pd(self),
            (Phase::TerminalDescent, _) => Ok(guidance::terminal(
                r,
                v,
                site,
                t_s,
                self.cfg.initial_meridian_rad,
                &self.cfg.landing_frame,
                self.cfg.descent_rate_m_s,
                self.cfg.k_vz,
                &self.cfg.terminal_horizontal,
                self.cfg.max_horizontal_speed_m_s,
                a_est,
            )),
            _ => Ok(zero),
        }
    }
}

fn nav_is_finite(n: &NavState) -> bool {
    let arrays: [&[f64]; 9] = [
        &n.r_mci_m,
        &n.v_mci_m_s,
        &n.q_body_to_mci,
        &n.omega_body_rad_s,
        &n.r_site_mci_m,
        &n.g_d_mci_m_s2,
        &n.thrust_scale,
        &n.thrust_misalignment_rad,
        &n.thrust_bias_m_s2,
    ];
    arrays.iter().all(|a| a.iter().all(|x| x.is_finite()))
}

/// Site position MCI at `t_s` for the configured nominal site (used by tools and tests).
pub fn nominal_site_mci(cfg: &GncConfig, t_s: f64) -> Vec3 {
    mcmf_to_mci(t_s, cfg.initial_meridian_rad) * cfg.site_mcmf
}
