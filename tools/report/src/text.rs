//! Event tables and summaries of a reference run.

use harness::closed_loop::{Relative, Trajectory, relative};
use interfaces::msgs::Phase;
use interfaces::scenario::Scenario;
use serde::Serialize;

/// One row of the event table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    /// Event name.
    pub name: &'static str,
    /// Time since the epoch \[s\].
    pub t_s: f64,
    /// Time since PDI \[s\] (negative before).
    pub t_since_pdi_s: f64,
    /// Altitude above the mean sphere \[m\].
    pub altitude_m: f64,
    /// Height above the site \[m\].
    pub height_above_site_m: f64,
    /// Great-circle range to the site \[m\].
    pub range_to_site_m: f64,
    /// Downrange / crossrange / up position relative to the site, landing frame \[m\].
    #[serde(with = "harness::labels::lf_m")]
    pub position_lf_m: [f64; 3],
    /// Surface-relative speed \[m/s\].
    pub speed_m_s: f64,
    /// Horizontal surface-relative speed \[m/s\].
    pub horizontal_speed_m_s: f64,
    /// Vertical surface-relative velocity, up positive \[m/s\].
    pub vertical_velocity_m_s: f64,
    /// Flight-path angle above the local horizontal \[deg\].
    pub flight_path_deg: f64,
    /// Commanded thrust acceleration magnitude \[m/s²\].
    pub thrust_accel_m_s2: f64,
    /// ΔV spent since the start (= since PDI) \[m/s\].
    pub dv_m_s: f64,
}

/// Summary of a reference run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Events in flight order.
    pub events: Vec<Event>,
    /// Phase durations: braking, pitch-up, approach, terminal \[s\] (in JSON an object keyed by
    /// phase).
    #[serde(serialize_with = "phase_durations_json")]
    pub phase_durations_s: [f64; 4],
    /// Mean descent rate over the terminal phase \[m/s\].
    pub terminal_mean_descent_rate_m_s: f64,
    /// Touchdown position relative to the site, landing frame \[m\].
    #[serde(with = "harness::labels::lf_m")]
    pub touchdown_position_lf_m: [f64; 3],
    /// Horizontal miss distance at touchdown \[m\].
    pub touchdown_miss_m: f64,
    /// Surface-relative velocity at touchdown, landing frame \[m/s\].
    #[serde(with = "harness::labels::lf_m_s")]
    pub touchdown_velocity_lf_m_s: [f64; 3],
    /// Total ΔV from PDI to touchdown \[m/s\].
    pub dv_total_m_s: f64,
    /// Maximum commanded thrust acceleration \[m/s²\].
    pub thrust_accel_max_m_s2: f64,
    /// Minimum commanded thrust acceleration during powered flight \[m/s²\].
    pub thrust_accel_min_powered_m_s2: f64,
    /// Maximum body rate magnitude during powered flight \[deg/s\].
    pub body_rate_max_deg_s: f64,
    /// Maximum angle between engine axis and desired thrust during powered flight \[deg\].
    pub pointing_error_max_deg: f64,
    /// Glide slope flown: mean line-of-sight elevation from the approach-end point over the first
    /// 70 % of the approach (the rest is the flare to the vertical) \[deg\].
    pub approach_glide_slope_deg: f64,
    /// Largest deviation of that elevation from its mean over the same window \[deg\].
    pub approach_glide_slope_max_dev_deg: f64,
    /// Angle of the chord from the approach start to the approach-end point \[deg\].
    pub approach_chord_deg: f64,
    /// Whether the run reached touchdown.
    pub landed: bool,
}

fn event(s: &Scenario, traj: &Trajectory, name: &'static str, idx: usize) -> Event {
    let smp = &traj.samples[idx];
    let t = smp.time.as_secs_f64();
    let rel: Relative = relative(s, t, &smp.x, &smp.r_site_mci);
    Event {
        name,
        t_s: t,
        t_since_pdi_s: t - traj.t_pdi_s.unwrap_or(f64::NAN),
        altitude_m: rel.altitude_m,
        height_above_site_m: rel.height_m,
        range_to_site_m: rel.range_m,
        position_lf_m: rel.pos_lf_m.into(),
        speed_m_s: rel.speed_m_s,
        horizontal_speed_m_s: rel.horizontal_speed_m_s,
        vertical_velocity_m_s: rel.vertical_velocity_m_s,
        flight_path_deg: rel.flight_path_deg,
        thrust_accel_m_s2: smp.thrust_cmd_body.norm(),
        dv_m_s: smp.x.dv_m_s,
    }
}

/// The phase durations as `{"braking_s": .., "pitch_up_s": .., "approach_s": ..,
/// "terminal_descent_s": ..}`.
fn phase_durations_json<S: serde::Serializer>(d: &[f64; 4], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let phases = [Phase::Braking, Phase::PitchUp, Phase::Approach, Phase::TerminalDescent];
    let mut m = s.serialize_map(Some(4))?;
    for (p, v) in phases.iter().zip(d) {
        m.serialize_entry(&format!("{}_s", p.name()), v)?;
    }
    m.end()
}

/// Builds the summary and event table.
pub fn summarize(s: &Scenario, traj: &Trajectory) -> Summary {
    let mut events = phase_events(s, traj);
    let (td_event, td_pos, td_vel, miss, dv_total) = touchdown(s, traj);
    events.extend(td_event);
    let phase_durations_s = phase_durations(traj);
    let (thrust_max, thrust_min, rate_max, point_max) = powered_extremes(traj);
    let terminal_rate = terminal_descent_rate(s, traj);
    let (glide, glide_dev, chord) = approach_geometry(s, traj);
    Summary {
        scenario: s.name.to_string(),
        events,
        phase_durations_s,
        terminal_mean_descent_rate_m_s: terminal_rate,
        touchdown_position_lf_m: td_pos,
        touchdown_miss_m: miss,
        touchdown_velocity_lf_m_s: td_vel,
        dv_total_m_s: dv_total,
        thrust_accel_max_m_s2: thrust_max,
        thrust_accel_min_powered_m_s2: thrust_min,
        body_rate_max_deg_s: rate_max,
        pointing_error_max_deg: point_max,
        approach_glide_slope_deg: glide,
        approach_glide_slope_max_dev_deg: glide_dev,
        approach_chord_deg: chord,
        landed: traj.touchdown.is_some(),
    }
}

/// The start and the phase-change events reached: PDI and the ends of braking, pitch-up and approach.
fn phase_events(s: &Scenario, traj: &Trajectory) -> Vec<Event> {
    let mut events = vec![event(s, traj, "start", 0)];
    let names = [
        (Phase::Braking, "pdi"),
        (Phase::PitchUp, "end_of_braking"),
        (Phase::Approach, "end_of_pitch_up"),
        (Phase::TerminalDescent, "end_of_approach"),
    ];
    for (phase, name) in names {
        if let Some(i) = traj.phase_start[phase as usize] {
            events.push(event(s, traj, name, i));
        }
    }
    events
}

/// The touchdown event, and the touchdown position and velocity (landing frame), miss distance
/// and total ΔV (NaN without a touchdown).
fn touchdown(s: &Scenario, traj: &Trajectory) -> (Option<Event>, [f64; 3], [f64; 3], f64, f64) {
    let mut td_pos = [f64::NAN; 3];
    let mut td_vel = [f64::NAN; 3];
    let mut dv_total = f64::NAN;
    let mut miss = f64::NAN;
    let mut td_event = None;
    if let Some(td) = &traj.touchdown {
        let rel = relative(s, td.t_s, &td.x, &td.r_site_mci);
        td_pos = rel.pos_lf_m.into();
        td_vel = rel.vel_lf_m_s.into();
        miss = rel.pos_lf_m.xy().norm();
        dv_total = td.x.dv_m_s;
        td_event = Some(Event {
            name: "touchdown",
            t_s: td.t_s,
            t_since_pdi_s: td.t_s - traj.t_pdi_s.unwrap_or(f64::NAN),
            altitude_m: rel.altitude_m,
            height_above_site_m: rel.height_m,
            range_to_site_m: rel.range_m,
            position_lf_m: td_pos,
            speed_m_s: rel.speed_m_s,
            horizontal_speed_m_s: rel.horizontal_speed_m_s,
            vertical_velocity_m_s: rel.vertical_velocity_m_s,
            flight_path_deg: rel.flight_path_deg,
            thrust_accel_m_s2: traj.samples.last().map_or(f64::NAN, |x| x.thrust_cmd_body.norm()),
            dv_m_s: td.x.dv_m_s,
        });
    }
    (td_event, td_pos, td_vel, miss, dv_total)
}

/// Phase durations: braking, pitch-up, approach, terminal \[s\] (NaN for a phase not ended).
fn phase_durations(traj: &Trajectory) -> [f64; 4] {
    let t_of = |p: Phase| traj.phase_start[p as usize].map(|i| traj.samples[i].time.as_secs_f64());
    let dur = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    let t_td = traj.touchdown.map(|t| t.t_s);
    [
        dur(t_of(Phase::Braking), t_of(Phase::PitchUp)),
        dur(t_of(Phase::PitchUp), t_of(Phase::Approach)),
        dur(t_of(Phase::Approach), t_of(Phase::TerminalDescent)),
        dur(t_of(Phase::TerminalDescent), t_td),
    ]
}

/// Over powered flight: the maximum and minimum commanded thrust acceleration \[m/s²\], the
/// maximum body rate \[deg/s\] and the maximum pointing error \[deg\] (after the first 25 samples).
fn powered_extremes(traj: &Trajectory) -> (f64, f64, f64, f64) {
    let powered: Vec<_> = traj.samples.iter().filter(|x| !matches!(x.phase, Phase::Coast | Phase::Touchdown)).collect();
    let thrust_max = powered.iter().map(|x| x.thrust_cmd_body.norm()).fold(0.0, f64::max);
    let thrust_min = powered.iter().map(|x| x.thrust_cmd_body.norm()).fold(f64::INFINITY, f64::min);
    let rate_max = powered.iter().map(|x| x.x.omega_body.norm()).fold(0.0, f64::max).to_degrees();
    let point_max = powered.iter().skip(25).map(|x| x.pointing_error_rad).fold(0.0, f64::max).to_degrees();
    (thrust_max, thrust_min, rate_max, point_max)
}

/// Mean descent rate over the terminal phase \[m/s\] (NaN without one or a touchdown).
fn terminal_descent_rate(s: &Scenario, traj: &Trajectory) -> f64 {
    match (traj.phase_start[Phase::TerminalDescent as usize], &traj.touchdown) {
        (Some(i), Some(td)) => {
            let h0 = relative(s, traj.samples[i].time.as_secs_f64(), &traj.samples[i].x, &traj.samples[i].r_site_mci)
                .height_m;
            h0 / (td.t_s - traj.samples[i].time.as_secs_f64())
        }
        _ => f64::NAN,
    }
}

/// The approach's glide slope over its first 70 %, that slope's largest deviation and the chord
/// angle \[deg\] (see [`Summary`]; NaN without an approach).
fn approach_geometry(s: &Scenario, traj: &Trajectory) -> (f64, f64, f64) {
    let (mut glide, mut glide_dev, mut chord) = (f64::NAN, f64::NAN, f64::NAN);
    if let (Some(a), Some(b)) =
        (traj.phase_start[Phase::Approach as usize], traj.phase_start[Phase::TerminalDescent as usize])
    {
        let pos = |i: usize| {
            relative(s, traj.samples[i].time.as_secs_f64(), &traj.samples[i].x, &traj.samples[i].r_site_mci).pos_lf_m
        };
        let end = pos(b);
        let el: Vec<f64> = (a..a + (b - a) * 7 / 10)
            .map(|i| {
                let p = pos(i) - end;
                p.z.atan2(-p.x).to_degrees()
            })
            .collect();
        glide = el.iter().sum::<f64>() / el.len() as f64;
        glide_dev = el.iter().map(|e| (e - glide).abs()).fold(0.0, f64::max);
        let c = pos(a) - end;
        chord = c.z.atan2(-c.x).to_degrees();
    }
    (glide, glide_dev, chord)
}

/// The event table as fixed-width text.
pub fn event_table(sum: &Summary) -> String {
    let mut out = String::new();
    out.push_str(&format!(
        "{:<16} {:>9} {:>9} {:>11} {:>10} {:>12} {:>9} {:>8} {:>8} {:>8} {:>8}\n",
        "event",
        "t [s]",
        "t-PDI [s]",
        "alt [m]",
        "h_site [m]",
        "range [m]",
        "spd [m/s]",
        "vh [m/s]",
        "fpa [deg]",
        "a_thr",
        "dV [m/s]"
    ));
    for e in &sum.events {
        out.push_str(&format!(
            "{:<16} {:>9.2} {:>9.2} {:>11.1} {:>10.1} {:>12.1} {:>9.2} {:>8.2} {:>8.2} {:>8.3} {:>8.1}\n",
            e.name,
            e.t_s,
            e.t_since_pdi_s,
            e.altitude_m,
            e.height_above_site_m,
            e.range_to_site_m,
            e.speed_m_s,
            e.horizontal_speed_m_s,
            e.flight_path_deg,
            e.thrust_accel_m_s2,
            e.dv_m_s
        ));
    }
    out
}

/// The scalar results under the table, as text.
pub fn summary_text(sum: &Summary) -> String {
    let d = sum.phase_durations_s;
    format!(
        "phase durations [s]: braking {:.2}, pitch-up {:.2}, approach {:.2}, terminal {:.2}\n\
         approach glide slope {:.2} deg (first 70 %, max deviation {:.2} deg; chord {:.2} deg); terminal mean descent rate {:.3} m/s\n\
         touchdown: miss {:.3} m (downrange {:.3}, crossrange {:.3}), velocity [{:.3}, {:.3}, {:.3}] m/s (landing frame)\n\
         total dV (PDI to touchdown) {:.1} m/s; thrust acceleration max {:.3} m/s^2, min (powered) {:.3} m/s^2\n\
         max body rate {:.3} deg/s; max thrust pointing error (after the first 0.5 s of each run) {:.3} deg\n",
        d[0],
        d[1],
        d[2],
        d[3],
        sum.approach_glide_slope_deg,
        sum.approach_glide_slope_max_dev_deg,
        sum.approach_chord_deg,
        sum.terminal_mean_descent_rate_m_s,
        sum.touchdown_miss_m,
        sum.touchdown_position_lf_m[0],
        sum.touchdown_position_lf_m[1],
        sum.touchdown_velocity_lf_m_s[0],
        sum.touchdown_velocity_lf_m_s[1],
        sum.touchdown_velocity_lf_m_s[2],
        sum.dv_total_m_s,
        sum.thrust_accel_max_m_s2,
        sum.thrust_accel_min_powered_m_s2,
        sum.body_rate_max_deg_s,
        sum.pointing_error_max_deg,
    )
}

/// The full time history, one row per minor frame.
pub fn write_csv(s: &Scenario, traj: &Trajectory, path: &std::path::Path) -> std::io::Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        w,
        "t_s,phase,r_mci_x_m,r_mci_y_m,r_mci_z_m,v_mci_x_m_s,v_mci_y_m_s,v_mci_z_m_s,\
         q_body_to_mci_x,q_body_to_mci_y,q_body_to_mci_z,q_body_to_mci_s,\
         omega_body_x_rad_s,omega_body_y_rad_s,omega_body_z_rad_s,altitude_m,height_above_site_m,range_to_site_m,\
         position_lf_downrange_m,position_lf_crossrange_m,position_lf_up_m,\
         velocity_lf_downrange_m_s,velocity_lf_crossrange_m_s,velocity_lf_up_m_s,flight_path_deg,\
         thrust_cmd_body_x_m_s2,thrust_cmd_body_y_m_s2,thrust_cmd_body_z_m_s2,torque_body_x_n_m,torque_body_y_n_m,torque_body_z_n_m,\
         pointing_error_deg,dv_m_s"
    )?;
    for smp in &traj.samples {
        let t = smp.time.as_secs_f64();
        let rel = relative(s, t, &smp.x, &smp.r_site_mci);
        let q = interfaces::conventions::to_thesis(&smp.x.q_body_to_mci);
        let (r, v, w_) = (smp.x.r_mci, smp.x.v_mci, smp.x.omega_body);
        writeln!(
            w,
            "{t:.3},{},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6},{:.12},{:.12},{:.12},{:.12},{:.9e},{:.9e},{:.9e},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.6},{:.6},{:.6},{:.5},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:.5},{:.6}",
            smp.phase.name(),
            r.x,
            r.y,
            r.z,
            v.x,
            v.y,
            v.z,
            q[0],
            q[1],
            q[2],
            q[3],
            w_.x,
            w_.y,
            w_.z,
            rel.altitude_m,
            rel.height_m,
            rel.range_m,
            rel.pos_lf_m.x,
            rel.pos_lf_m.y,
            rel.pos_lf_m.z,
            rel.vel_lf_m_s.x,
            rel.vel_lf_m_s.y,
            rel.vel_lf_m_s.z,
            rel.flight_path_deg,
            smp.thrust_cmd_body.x,
            smp.thrust_cmd_body.y,
            smp.thrust_cmd_body.z,
            smp.torque_cmd_body.x,
            smp.torque_cmd_body.y,
            smp.torque_cmd_body.z,
            smp.pointing_error_rad.to_degrees(),
            smp.x.dv_m_s
        )?;
    }
    w.flush()
}

/// A design as TOML fragments to paste into a scenario.
pub fn design_toml(d: &analysis::design::Design) -> String {
    let v = |a: [f64; 3]| format!("[{:?}, {:?}, {:?}]", a[0], a[1], a[2]);
    let mut out = format!(
        "[site]\nlatitude_deg = {:?}\nlongitude_deg = {:?}\napproach_azimuth_deg = {:?}\n\n[control]\ncoast_pitch_deg = {:?}\n",
        d.site_latitude_deg, d.site_longitude_deg, d.approach_azimuth_deg, d.coast_pitch_deg
    );
    for (name, t) in ["braking", "pitch_up", "approach"].iter().zip(d.targets) {
        out.push_str(&format!(
            "\n[guidance.{name}]\ntarget_position_lf_m = {}\ntarget_velocity_lf_m_s = {}\ntarget_acceleration_lf_m_s2 = {}\n",
            v(t[0]), v(t[1]), v(t[2])
        ));
    }
    out
}

/// A dispersed run's summary as text.
pub fn run_text(r: &harness::run::RunSummary) -> String {
    let p = r.touchdown_position_lf_m;
    let v = r.touchdown_velocity_lf_m_s;
    let n = r.nav_error_relative_position_lf_m;
    let nv = r.nav_error_velocity_lf_m_s;
    let mut out = format!(
        "seed {} run {}: {}\n\
         PDI at t = {:.2} s; touchdown at t = {:.2} s\n\
         touchdown (truth, landing frame): position [{:.2}, {:.2}, {:.2}] m (miss {:.2} m), velocity [{:.3}, {:.3}, {:.3}] m/s (horizontal {:.3} m/s), tilt {:.2} deg\n\
         navigation error at touchdown: site-relative position [{:.2}, {:.2}, {:.2}] m, velocity [{:.3}, {:.3}, {:.3}] m/s, attitude {:.1} arcsec\n\
         dV (PDI to touchdown): true {:.1} m/s, estimated {:.1} m/s\n\
         frames: refused (time) {}, missed {}; time re-synchronisations {}; covariance faults {}; guidance rejects {}; all values finite: {}\n\
         {:<13} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        r.seed,
        r.run,
        if r.landed { "landed".to_owned() } else { format!("DID NOT LAND ({} at t = {:.2} s)", r.end, r.end_time_s) },
        r.pdi_time_s,
        r.touchdown_time_s,
        p[0],
        p[1],
        p[2],
        r.touchdown_miss_m,
        v[0],
        v[1],
        v[2],
        r.touchdown_horizontal_speed_m_s,
        r.touchdown_tilt_deg,
        n[0],
        n[1],
        n[2],
        nv[0],
        nv[1],
        nv[2],
        r.nav_error_attitude_arcsec,
        r.dv_true_m_s,
        r.dv_estimated_m_s,
        r.frame_health[0],
        r.frame_health[1],
        r.time_resyncs,
        r.frame_health[2],
        r.frame_health[3],
        r.all_finite,
        "sensor",
        "accepted",
        "invalid",
        "time",
        "gate",
        "silences",
        "ambiguous"
    );
    for (name, c) in &r.counters {
        out.push_str(&format!(
            "{:<13} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
            name, c.accepted, c.rejected_invalid, c.rejected_time, c.rejected_gate, c.silences, c.unused_ambiguous
        ));
    }
    out.push_str(&r.verdict.text());
    out
}
