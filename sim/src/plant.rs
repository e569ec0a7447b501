//! The plant: truth dynamics plus every error source of the thesis, producing one sensor frame per
//! minor frame and applying the flight software's commands through imperfect actuators.
//!
//! Frame protocol: at frame time t_k the plant delivers [`Plant::sensor_frame`] (IMU increments
//! over [t_{k−1}, t_k] and the aiding sensors due at t_k); the flight software answers with a
//! command, which [`Plant::step`] applies over [t_k, t_{k+1}].
//!
//! Modelling choices the thesis leaves open (`docs/thesis-notes.md`, "Gaps"), documented here and in the
//! scenario file:
//! * the accelerometer senses the thrust acceleration only (Eq. 3.44); the random accelerations
//!   w_v are unsensed;
//! * thrust and torque "noise" (Table 8.2 gives accelerations and torques, not densities) is a
//!   white sequence with that 1σ, held over each minor frame;
//! * star tracker: `q_tracker = q_body · exp(ε) · exp(η)`;
//! * altimeter: `(1 + s) h + b + b_terr + η`, h the altitude above the mean sphere, and inside the
//!   near-site range the height above the site with a per-run terrain constant of
//!   `near_site_fraction` of the terrain σ;
//! * TRN: `e(T_bi (r − (r_site + e_map)), ξ_trn) + η`; the map error is a Markov process in
//!   surface distance per map (far map above the switch range to the site, near map inside, each
//!   its own process), horizontal/vertical in the site's local axes;
//! * velocimeter: `e(T_bi (v − ω_moon × r), ξ_vel) + η`;
//! * HDA imager: `e(T_bi (r − r_site), ξ_hda) + η`, inside its slant-range window (Table 7.4); its
//!   parameters and noise draw from streams of their own.

use crate::dynamics::{StepInputs, TruthState, Vehicle, rk4_step_applied};
use crate::orbit::Elements;
use crate::processes::{Correlation, Markov3};
use crate::random::{Stream, StreamId};
use crate::schedule::Schedules;
use crate::sensors;
use crate::site::Site;
use crate::{Mat3, Quat, Vec3};
use interfaces::constants::R_MOON_M;
use interfaces::conventions::{
    LandingFrame, TimeNs, coast_direction, enu_axes, lvlh_to_mci, mcmf_to_mci, omega_moon_mci, to_thesis,
};
use interfaces::errmodel::{ErrorParams, apply_errors_rotated, misalignment_dcm};
use interfaces::errspec::{Corr, DeviceSpec, ErrorSpec, MarkovSpec};
use interfaces::msgs::{ActuatorCmd, ImuSample, Sample, SensorFrame};
use interfaces::scenario::{Scenario, StartConfig};

/// The plant's correlation model of an error specification's correlation.
pub fn corr(c: Corr) -> Correlation {
    match c {
        Corr::Time(t) => Correlation::Time(t),
        Corr::Distance(d) => Correlation::Distance(d),
        Corr::Constant => Correlation::Constant,
    }
}

fn markov(spec: &MarkovSpec, dispersed: bool, rng: &mut Stream) -> Markov3 {
    let sigma = Vec3::repeat(spec.sigma);
    if dispersed { Markov3::stationary(sigma, corr(spec.corr), rng) } else { Markov3::zero(sigma, corr(spec.corr)) }
}

/// Scale, misalignment and bias processes of one device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceErrors {
    /// Scale factors.
    pub scale: Markov3,
    /// Misalignment.
    pub misalignment: Markov3,
    /// Bias.
    pub bias: Markov3,
}

impl DeviceErrors {
    fn new(spec: &DeviceSpec, dispersed: bool, rng: &mut Stream) -> DeviceErrors {
        DeviceErrors {
            scale: markov(&spec.scale, dispersed, rng),
            misalignment: markov(&spec.misalignment, dispersed, rng),
            bias: markov(&spec.bias, dispersed, rng),
        }
    }

    /// Current ξ.
    pub fn params(&self) -> ErrorParams {
        ErrorParams { scale: self.scale.value, misalignment: self.misalignment.value, bias: self.bias.value }
    }

    fn step(&mut self, dt: f64, ds: f64, rng: &mut Stream) {
        self.scale.step(dt, ds, rng);
        self.misalignment.step(dt, ds, rng);
        self.bias.step(dt, ds, rng);
    }
}

/// Every true error parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthErrors {
    /// Gyro ξ.
    pub gyro: DeviceErrors,
    /// Accelerometer ξ.
    pub accel: DeviceErrors,
    /// Star-tracker alignment.
    pub star_tracker_alignment: Markov3,
    /// Torquer ξ.
    pub torquer: DeviceErrors,
    /// Main-engine ξ.
    pub thrust: DeviceErrors,
    /// Velocimeter ξ.
    pub velocimeter: DeviceErrors,
    /// TRN ξ.
    pub trn: DeviceErrors,
    /// HDA imager ξ.
    pub hda: DeviceErrors,
    /// Altimeter scale (x component used).
    pub alt_scale: Markov3,
    /// Altimeter bias (x component used).
    pub alt_bias: Markov3,
    /// Terrain bias (x component used), distance-correlated.
    pub terrain: Markov3,
    /// Near-site terrain constant \[m\].
    pub terrain_near_m: f64,
    /// Gravity disturbance, MCI, distance-correlated.
    pub g_d: Markov3,
    /// Far-map error in the map's local axes (east, north, up: [`Plant::map_axes`]) \[m\],
    /// distance-correlated.
    pub map_far: Markov3,
    /// Near-map error in the map's local axes \[m\], distance-correlated.
    pub map_near: Markov3,
}

/// The truth state at t0, before dispersion: on the scenario orbit with the coast attitude, or,
/// when the scenario gives a `[start]` on the final approach, at that state relative to the site.
pub fn nominal_initial_state(s: &Scenario) -> TruthState {
    if let Some(st) = &s.start {
        return start_state(s, st);
    }
    let el = Elements::from_config(&s.orbit);
    let (r, v) = el.state_at_true_anomaly(s.orbit.start_true_anomaly_deg.to_radians());
    let (d, rate) = coast_direction(&r, &v, s.control.coast_pitch_deg.to_radians());
    let e = s.vehicle.engine_axis_body;
    let axis = Vec3::new(e[0], e[1], e[2]).normalize();
    let q = Quat::rotation_between(&axis, &d).unwrap_or_else(Quat::identity);
    TruthState { r_mci: r, v_mci: v, q_body_to_mci: q, omega_body: q.inverse() * rate, dv_m_s: 0.0 }
}

/// The truth state of a `[start]` at t = 0 with the conventions of the guidance targets
/// (`fsw::guidance::target_mci`): `p` the site plus the landing-frame offset (MCMF),
/// `r = R p`, `v = R (v_M + ω × p)`; the engine axis along `engine_axis_lf` (rotated the shortest
/// way from the body's engine axis, as the coast attitude is), turning with the surface.
fn start_state(s: &Scenario, st: &StartConfig) -> TruthState {
    let site = Site::from_scenario(s);
    let lf = LandingFrame::new(&site.r_mcmf, s.site.approach_azimuth_deg.to_radians());
    let v3 = |a: [f64; 3]| Vec3::new(a[0], a[1], a[2]);
    let p = site.r_mcmf + lf.lf_to_mcmf * v3(st.position_lf_m);
    let v_m = lf.lf_to_mcmf * v3(st.velocity_lf_m_s);
    let w = omega_moon_mci();
    let rot = mcmf_to_mci(0.0, site.initial_meridian_rad);
    let d = rot * (lf.lf_to_mcmf * v3(st.engine_axis_lf).normalize());
    let axis = v3(s.vehicle.engine_axis_body).normalize();
    let q = Quat::rotation_between(&axis, &d).unwrap_or_else(Quat::identity);
    TruthState {
        r_mci: rot * p,
        v_mci: rot * (v_m + w.cross(&p)),
        q_body_to_mci: q,
        omega_body: q.inverse() * w,
        dv_m_s: 0.0,
    }
}

pub use interfaces::conventions::horizontal_surface_speed;

/// The DCM of a misalignment that is held over many frames (the error processes advance once
/// every [`PARAM_STEP_S`]), formed again only when the misalignment's bits change: the same
/// matrix [`misalignment_dcm`] gives, without the per-frame evaluation.
#[derive(Clone, Copy, Debug)]
struct HeldDcm {
    eps: [u64; 3],
    t: Mat3,
}

impl HeldDcm {
    fn new(eps: &Vec3) -> HeldDcm {
        HeldDcm { eps: eps.map(f64::to_bits).into(), t: misalignment_dcm(eps) }
    }

    /// The DCM of `eps`.
    fn of(&mut self, eps: &Vec3) -> &Mat3 {
        let bits: [u64; 3] = eps.map(f64::to_bits).into();
        if bits != self.eps {
            *self = HeldDcm::new(eps);
        }
        &self.t
    }
}

/// The held DCMs of the per-frame error applications: the gyro's, the accelerometer's, the
/// torquers' and the main engine's misalignments.
#[derive(Clone, Copy, Debug)]
struct HeldDcms {
    gyro: HeldDcm,
    accel: HeldDcm,
    torquer: HeldDcm,
    thrust: HeldDcm,
}

impl HeldDcms {
    fn new(e: &TruthErrors) -> HeldDcms {
        HeldDcms {
            gyro: HeldDcm::new(&e.gyro.misalignment.value),
            accel: HeldDcm::new(&e.accel.misalignment.value),
            torquer: HeldDcm::new(&e.torquer.misalignment.value),
            thrust: HeldDcm::new(&e.thrust.misalignment.value),
        }
    }
}

/// The plant.
#[derive(Clone, Debug)]
pub struct Plant {
    spec: ErrorSpec,
    vehicle: Vehicle,
    site: Site,
    /// The true site in MCI at the current time (recomputed when the time advances).
    site_now: Vec3,
    frame_ns: u64,
    frame_s: f64,
    k: u64,
    x: TruthState,
    errors: TruthErrors,
    dispersed: bool,
    pending_imu: Option<ImuSample>,
    rng_params: Stream,
    rng_act: Stream,
    rng_imu: Stream,
    rng_st: Stream,
    rng_alt: Stream,
    rng_trn: Stream,
    rng_vel: Stream,
    rng_map: Stream,
    rng_hda: Stream,
    rng_hda_params: Stream,
    schedules: Schedules,
    last_thrust_body: Vec3,
    param_frames: u64,
    param_dt: f64,
    param_ds: f64,
    dcms: HeldDcms,
}

/// Period at which the error parameters are advanced \[s\]. CHOICE: their shortest correlation
/// (100 s in time; the 10 km terrain bias, ~6 s at orbital speed) is far longer, and the exact
/// transition over the period keeps their statistics exact; the value is held in between.
pub const PARAM_STEP_S: f64 = 1.0;

/// The aiding sensors' schedules of scenario `s` ([`Schedules`]): sampling epochs on the flight
/// software's covariance epochs.
pub fn schedules(s: &Scenario) -> Schedules {
    let frame_s = 1.0 / f64::from(s.time.minor_frame_hz.max(1));
    Schedules::new(&ErrorSpec::from_scenario(s), frame_s, u64::from(s.navigation.covariance_divider.max(1)))
}

impl Plant {
    /// A plant for run `run` of a campaign seeded `seed`. With `dispersed` false every error and
    /// noise source is off and the initial state is nominal (the reference run).
    pub fn new(s: &Scenario, seed: u64, run: u64, dispersed: bool) -> Plant {
        let spec = ErrorSpec::from_scenario(s);
        let i = s.vehicle.inertia_kg_m2;
        let vehicle =
            Vehicle::new(Mat3::new(i[0][0], i[0][1], i[0][2], i[1][0], i[1][1], i[1][2], i[2][0], i[2][1], i[2][2]));
        let frame_ns = 1_000_000_000 / u64::from(s.time.minor_frame_hz.max(1));
        let frame_s = frame_ns as f64 * 1e-9;
        let mut rng_ic = Stream::new(seed, run, StreamId::InitialConditions);
        let mut rng_params = Stream::new(seed, run, StreamId::Parameters);
        let mut rng_hda_params = Stream::new(seed, run, StreamId::HdaParameters);
        let mut site = Site::from_scenario(s);
        let mut x = nominal_initial_state(s);
        let local_cov = |h: f64, v: f64, up: &Vec3, rng: &mut Stream| {
            let enu = enu_axes(up);
            enu * Vec3::new(h * rng.normal(), h * rng.normal(), v * rng.normal())
        };
        // The maps' errors in their local axes, started from their stationary distribution.
        let map_corr = corr(spec.map_corr);
        let map_sigma = |hv: [f64; 2]| Vec3::new(hv[0], hv[0], hv[1]);
        let mut map_far = Markov3::zero(map_sigma(spec.map_far_m), map_corr);
        let mut map_near = Markov3::zero(map_sigma(spec.map_near_m), map_corr);
        let mut terrain_near = 0.0;
        if dispersed {
            // Vehicle translational state: DSN covariance in LVLH, rotated to MCI.
            let l = lvlh_to_mci(&x.r_mci, &x.v_mci);
            let chol = spec.dsn_covariance_lvlh().cholesky().map(|c| c.l()).unwrap_or_else(nalgebra::Matrix6::zeros);
            let n = nalgebra::Vector6::from_iterator((0..6).map(|_| rng_ic.normal()));
            let d = chol * n;
            x.r_mci += l * Vec3::new(d[0], d[1], d[2]);
            x.v_mci += l * Vec3::new(d[3], d[4], d[5]);
            x.q_body_to_mci *= Quat::from_scaled_axis(rng_ic.normal3() * spec.ic_attitude_rad);
            x.omega_body += rng_ic.normal3() * spec.ic_rate_rad_s;
            let up = site.r_mcmf.normalize();
            site.r_mcmf += local_cov(spec.ic_site_m[0], spec.ic_site_m[1], &up, &mut rng_ic);
            map_far.value = rng_ic.normal3().component_mul(&map_far.sigma);
            map_near.value = rng_ic.normal3().component_mul(&map_near.sigma);
            terrain_near = spec.terrain.sigma * spec.terrain_near_fraction * rng_ic.normal();
        }
        let errors = TruthErrors {
            gyro: DeviceErrors::new(&spec.gyro, dispersed, &mut rng_params),
            accel: DeviceErrors::new(&spec.accel, dispersed, &mut rng_params),
            star_tracker_alignment: markov(&spec.star_tracker_alignment, dispersed, &mut rng_params),
            torquer: DeviceErrors::new(&spec.torquer, dispersed, &mut rng_params),
            thrust: DeviceErrors::new(&spec.thrust, dispersed, &mut rng_params),
            velocimeter: DeviceErrors::new(&spec.velocimeter, dispersed, &mut rng_params),
            trn: DeviceErrors::new(&spec.trn, dispersed, &mut rng_params),
            hda: DeviceErrors::new(&spec.hda, dispersed, &mut rng_hda_params),
            alt_scale: markov(&spec.alt_scale, dispersed, &mut rng_params),
            alt_bias: markov(&spec.alt_bias, dispersed, &mut rng_params),
            terrain: markov(&spec.terrain, dispersed, &mut rng_params),
            terrain_near_m: terrain_near,
            g_d: markov(&spec.g_d, dispersed, &mut rng_params),
            map_far,
            map_near,
        };
        Plant {
            schedules: schedules(s),
            spec,
            vehicle,
            site_now: site.r_mci(0.0),
            site,
            frame_ns,
            frame_s,
            k: 0,
            x,
            errors,
            dispersed,
            pending_imu: None,
            rng_params,
            rng_act: Stream::new(seed, run, StreamId::Actuators),
            rng_imu: Stream::new(seed, run, StreamId::Imu),
            rng_st: Stream::new(seed, run, StreamId::StarTracker),
            rng_alt: Stream::new(seed, run, StreamId::Altimeter),
            rng_trn: Stream::new(seed, run, StreamId::Trn),
            rng_vel: Stream::new(seed, run, StreamId::Velocimeter),
            rng_map: Stream::new(seed, run, StreamId::Map),
            rng_hda: Stream::new(seed, run, StreamId::Hda),
            rng_hda_params,
            last_thrust_body: Vec3::zeros(),
            param_frames: ((PARAM_STEP_S / frame_s).round() as u64).max(1),
            param_dt: 0.0,
            param_ds: 0.0,
            dcms: HeldDcms::new(&errors),
        }
    }

    /// Current time.
    pub fn time(&self) -> TimeNs {
        TimeNs(self.k * self.frame_ns)
    }

    /// Minor frame \[s\].
    pub fn frame_s(&self) -> f64 {
        self.frame_s
    }

    /// Vehicle mass properties.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The error specification the plant draws from.
    pub fn spec(&self) -> &ErrorSpec {
        &self.spec
    }

    /// Truth state.
    pub fn truth(&self) -> &TruthState {
        &self.x
    }

    /// True error parameters.
    pub fn errors(&self) -> &TruthErrors {
        &self.errors
    }

    /// True site position, MCI, now.
    pub fn site_mci(&self) -> Vec3 {
        self.site_now
    }

    /// The true site.
    pub fn site(&self) -> &Site {
        &self.site
    }

    /// True thrust acceleration applied over the last frame, body \[m/s²\].
    pub fn last_thrust_body(&self) -> Vec3 {
        self.last_thrust_body
    }

    /// Truth altitude above the mean sphere \[m\].
    pub fn altitude_m(&self) -> f64 {
        self.x.r_mci.norm() - R_MOON_M
    }

    /// Slant range from the vehicle to the true site \[m\] (the HDA imager's window).
    pub fn slant_range_m(&self) -> f64 {
        (self.x.r_mci - self.site_now).norm()
    }

    /// Great-circle range from the vehicle to the true site \[m\].
    pub fn range_to_site_m(&self) -> f64 {
        let s = self.site_mci();
        R_MOON_M * self.x.r_mci.cross(&s).norm().atan2(self.x.r_mci.dot(&s))
    }

    /// Whether the altimeter measures against the site's terrain now (the error model's rule on
    /// the true range: [`ErrorSpec::altimeter_site_relative`]).
    pub fn altimeter_site_relative(&self) -> bool {
        self.spec.altimeter_site_relative(self.range_to_site_m())
    }

    /// Whether the TRN sees the near map's error now (the error model's rule on the true range:
    /// [`ErrorSpec::near_map`]).
    pub fn near_map(&self) -> bool {
        self.spec.near_map(self.range_to_site_m())
    }

    /// The local axes (east, north, up; MCI) the map errors are drawn in: at the true site's
    /// position at t = 0.
    pub fn map_axes(&self) -> Mat3 {
        enu_axes(&self.site.r_mci(0.0).normalize())
    }

    /// The map error the TRN sees now (the near map's inside the switch range, else the far
    /// map's), MCI \[m\].
    pub fn map_error_mci(&self) -> Vec3 {
        let m = if self.near_map() { &self.errors.map_near } else { &self.errors.map_far };
        self.map_axes() * m.value
    }

    /// The sensor frame at the current time.
    pub fn sensor_frame(&mut self) -> SensorFrame {
        let time = self.time();
        let t_s = time.as_secs_f64();
        let mut f = SensorFrame { frame: self.k, time, ..SensorFrame::default() };
        if let Some(imu) = self.pending_imu {
            f.imu = Sample::new(time, imu);
        }
        let x = self.x;
        let noisy = self.dispersed;
        let alt = self.altitude_m();
        // Each sensor's own schedule, windows included.
        let due = self.schedules.sample(self.k, alt, self.slant_range_m());
        if due[0] {
            let eta = if noisy { self.rng_st.normal3() * self.spec.star_tracker_noise_rad } else { Vec3::zeros() };
            let q = sensors::star_tracker(&x, &self.errors.star_tracker_alignment.value, &eta);
            f.star_tracker = Sample::new(time, to_thesis(&q));
        }
        if due[1] {
            let site = self.site.r_mci(t_s);
            let sigma = self.spec.altimeter_noise_m(alt);
            let eta = if noisy { self.rng_alt.normal() * sigma } else { 0.0 };
            let e = &self.errors;
            let near = self.altimeter_site_relative();
            let terr = if near { e.terrain_near_m } else { e.terrain.value.x };
            let value = sensors::altimeter(&x, &site, near, e.alt_scale.value.x, e.alt_bias.value.x, terr, eta);
            f.altimeter_m = Sample::new(time, value);
        }
        if due[2] {
            let map = self.map_error_mci();
            let eta = if noisy { self.rng_trn.normal3() * self.spec.trn.noise } else { Vec3::zeros() };
            let z = sensors::trn(&x, &self.site.r_mci(t_s), &map, &self.errors.trn.params(), &eta);
            f.trn_body_m = Sample::new(time, z.into());
        }
        if due[3] {
            let eta = if noisy { self.rng_vel.normal3() * self.spec.velocimeter.noise } else { Vec3::zeros() };
            let z = sensors::velocimeter(&x, &self.errors.velocimeter.params(), &eta);
            f.velocimeter_body_m_s = Sample::new(time, z.into());
        }
        if due[4] {
            let eta = if noisy { self.rng_hda.normal3() * self.spec.hda.noise } else { Vec3::zeros() };
            let z = sensors::hda(&x, &self.site_now, &self.errors.hda.params(), &eta);
            f.hda_body_m = Sample::new(time, z.into());
        }
        f
    }

    /// Applies `cmd` over one minor frame and advances every error process.
    pub fn step(&mut self, cmd: &ActuatorCmd) {
        let dt = self.frame_s;
        let noisy = self.dispersed;
        let e = self.errors;
        let thrust_noise = if noisy { self.rng_act.normal3() * self.spec.thrust.noise } else { Vec3::zeros() };
        let torque_noise = if noisy { self.rng_act.normal3() * self.spec.torquer.noise } else { Vec3::zeros() };
        let [wg, wa] = self.spec.random_accel_m_s_rtsec;
        let w_v = if noisy { self.rng_act.normal3() * ((wg * wg + wa * wa).sqrt() / dt.sqrt()) } else { Vec3::zeros() };
        let w_w = if noisy {
            self.rng_act.normal3() * (self.spec.random_angular_rad_s_rtsec / dt.sqrt())
        } else {
            Vec3::zeros()
        };
        let mut torque_errors = e.torquer.params();
        // Torquer noise is an additive torque: fold it into the bias slot for this frame.
        torque_errors.bias += torque_noise;
        let inputs = StepInputs {
            thrust_cmd_body: Vec3::from(cmd.thrust_accel_body_m_s2),
            torque_cmd_body: Vec3::from(cmd.torque_body_n_m),
            g_d_mci: e.g_d.value,
            thrust_errors: e.thrust.params(),
            torque_errors,
            thrust_noise_body: thrust_noise,
            accel_noise_mci: w_v,
            angular_noise_body: w_w,
        };
        // A zero command is no thrust at all: scale and misalignment vanish with it, but a bias
        // on a dead engine would be unphysical, so the engine errors apply only while firing.
        let firing = inputs.thrust_cmd_body.norm() > 0.0;
        let inputs = if firing {
            inputs
        } else {
            StepInputs { thrust_errors: ErrorParams::ZERO, thrust_noise_body: Vec3::zeros(), ..inputs }
        };
        // What `rk4_step` would form from `inputs` (`true_thrust_body` and the true torque), with
        // the held misalignment DCMs: the same values.
        // (The engine's errors are zero while it is off: its held DCM is then the identity's.)
        let t_thr = self.dcms.thrust.of(&inputs.thrust_errors.misalignment);
        let a_thr_body =
            apply_errors_rotated(&inputs.thrust_cmd_body, &inputs.thrust_errors, t_thr) + inputs.thrust_noise_body;
        let torque = apply_errors_rotated(
            &inputs.torque_cmd_body,
            &inputs.torque_errors,
            self.dcms.torquer.of(&inputs.torque_errors.misalignment),
        );
        let next = rk4_step_applied(&self.vehicle, &self.x, &inputs, dt, &a_thr_body, &torque);
        // IMU increments over this frame.
        let arw = if noisy { self.rng_imu.normal3() * (self.spec.gyro.noise * dt.sqrt()) } else { Vec3::zeros() };
        let vrw = if noisy { self.rng_imu.normal3() * (self.spec.accel.noise * dt.sqrt()) } else { Vec3::zeros() };
        let (xi_g, xi_a) = (e.gyro.params(), e.accel.params());
        let t_g = self.dcms.gyro.of(&xi_g.misalignment);
        let dtheta = sensors::imu_delta_theta_rotated(&self.x.q_body_to_mci, &next.q_body_to_mci, &xi_g, t_g, dt, &arw);
        let dv = sensors::imu_delta_v_rotated(&a_thr_body, &xi_a, self.dcms.accel.of(&xi_a.misalignment), dt, &vrw);
        self.pending_imu = Some(ImuSample { delta_theta_body_rad: dtheta.into(), delta_v_body_m_s: dv.into() });
        self.last_thrust_body = a_thr_body;
        // Error processes: advanced every `PARAM_STEP_S` with the exact transition over the time
        // and surface distance covered (Eq. 3.40) since the last step.
        if noisy {
            let v_surf = horizontal_surface_speed(&self.x.r_mci, &self.x.v_mci);
            self.param_dt += dt;
            self.param_ds += v_surf * dt;
        }
        if noisy && (self.k + 1).is_multiple_of(self.param_frames) {
            let (dt, ds) = (self.param_dt, self.param_ds);
            self.param_dt = 0.0;
            self.param_ds = 0.0;
            let rng = &mut self.rng_params;
            let er = &mut self.errors;
            er.gyro.step(dt, ds, rng);
            er.accel.step(dt, ds, rng);
            er.star_tracker_alignment.step(dt, ds, rng);
            er.torquer.step(dt, ds, rng);
            er.thrust.step(dt, ds, rng);
            er.velocimeter.step(dt, ds, rng);
            er.trn.step(dt, ds, rng);
            er.alt_scale.step(dt, ds, rng);
            er.alt_bias.step(dt, ds, rng);
            er.terrain.step(dt, ds, rng);
            er.g_d.step(dt, ds, rng);
            er.map_far.step(dt, ds, &mut self.rng_map);
            er.map_near.step(dt, ds, &mut self.rng_map);
            er.hda.step(dt, ds, &mut self.rng_hda_params);
        }
        self.x = next;
        self.k += 1;
        self.site_now = self.site.r_mci(self.time().as_secs_f64());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::conventions::height_above_site;

    /// A held DCM is the one `misalignment_dcm` gives for the misalignment asked, bit for bit,
    /// whatever was asked before (the plant's IMU and actuator errors go through it every frame):
    /// the same, a changed, a zero, a negative-zero and a large misalignment.
    #[test]
    fn a_held_misalignment_dcm_is_the_misalignment_dcm_of_what_is_asked() {
        let bits = |m: &Mat3| m.as_slice().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let a = Vec3::new(2e-3, -1e-3, 5e-4);
        let b = Vec3::new(-7e-4, 3e-3, 1e-3);
        let mut held = HeldDcm::new(&a);
        for eps in [a, a, b, b, Vec3::zeros(), -Vec3::zeros(), a, Vec3::new(0.3, 0.0, -0.2)] {
            assert_eq!(bits(held.of(&eps)), bits(&misalignment_dcm(&eps)), "{eps:?}");
        }
    }

    /// A `[start]`'s truth state, taken back to the rotating landing frame with the inverse of
    /// its own conventions, is the configured offset and surface velocity; the engine axis points
    /// along the configured direction; and the body turns with the Moon.
    #[test]
    fn a_start_on_the_final_approach_is_the_site_relative_state() {
        let mut s = crate::scenario::baseline();
        let (dr, dv, axis_lf) = ([-1200.0, 30.0, 400.0], [25.0, -1.0, -8.0], [-0.3, 0.0, 0.9539392014169456]);
        s.start = Some(StartConfig { position_lf_m: dr, velocity_lf_m_s: dv, engine_axis_lf: axis_lf });
        let x = nominal_initial_state(&s);
        let site = Site::from_scenario(&s);
        let lf = LandingFrame::new(&site.r_mcmf, s.site.approach_azimuth_deg.to_radians());
        let rot = mcmf_to_mci(0.0, site.initial_meridian_rad);
        let p = rot.transpose() * x.r_mci;
        let v_m = rot.transpose() * x.v_mci - omega_moon_mci().cross(&p);
        let to_lf = lf.lf_to_mcmf.transpose();
        let v3 = |a: [f64; 3]| Vec3::new(a[0], a[1], a[2]);
        assert!((to_lf * (p - site.r_mcmf) - v3(dr)).norm() < 1e-6);
        assert!((to_lf * v_m - v3(dv)).norm() < 1e-9);
        // The height above the site is z (the landing frame's up is the site's radius).
        assert!((height_above_site(&x.r_mci, &site.r_mci(0.0)) - dr[2]).abs() < 1e-6);
        let axis = x.q_body_to_mci * v3(s.vehicle.engine_axis_body);
        assert!((to_lf * (rot.transpose() * axis) - v3(axis_lf)).norm() < 1e-12);
        assert!((x.q_body_to_mci * x.omega_body - omega_moon_mci()).norm() < 1e-15);
    }
}
