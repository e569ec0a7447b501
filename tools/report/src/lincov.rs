//! Text, CSV and JSON output of a LinCov run (`lander lincov`).

use covariance::engine::{Cov3, Event, LinCov, Record};
use std::fmt::Write as _;

/// 3σ of each axis of a covariance block.
pub fn sigma3(c: &Cov3) -> [f64; 3] {
    [3.0 * c[0][0].max(0.0).sqrt(), 3.0 * c[1][1].max(0.0).sqrt(), 3.0 * c[2][2].max(0.0).sqrt()]
}

fn fmt3(v: [f64; 3]) -> String {
    format!("{:>10.2} {:>10.2} {:>10.2}", v[0], v[1], v[2])
}

/// Event table: 3σ per axis (downrange, crossrange, altitude) of the true dispersion, the true
/// navigation error and the filter's own covariance, position relative to the site and velocity.
pub fn event_table(l: &LinCov) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "LinCov 3σ (LVLH: downrange, crossrange, altitude)");
    if l.t_pdi_s.is_finite() {
        let _ = writeln!(
            out,
            "PDI at {:.2} s; shaped: {}; time slip 3σ {:.3} s",
            l.t_pdi_s,
            l.shaped,
            3.0 * l.pdi_time_sigma_s
        );
    } else {
        let _ = writeln!(out, "PDI: the reference never triggered it");
    }
    for e in [Event::Pdi, Event::TerminalDescent, Event::Touchdown] {
        let name = e.name();
        let Some(r) = l.event(e) else {
            let _ = writeln!(out, "\n{name}: not reached");
            continue;
        };
        let _ = writeln!(out, "\n{name} (t = {:.2} s)", r.t_s);
        let _ = writeln!(out, "  {:<44} {:>10} {:>10} {:>10}", "", "DR", "CR", "ALT");
        let rows: [(&str, [f64; 3]); 8] = [
            ("true dispersion, position rel. site [m]", sigma3(&r.d_true_rel)),
            ("true dispersion, velocity [m/s]", sigma3(&r.d_true_vel)),
            ("nav error (true), position rel. site [m]", sigma3(&r.p_true_rel)),
            ("nav error (filter), position rel. site [m]", sigma3(&r.p_hat_rel)),
            ("nav error (true), velocity [m/s]", sigma3(&r.p_true_vel)),
            ("nav error (filter), velocity [m/s]", sigma3(&r.p_hat_vel)),
            ("nav error (true), attitude [arcsec]", sigma3(&r.p_true_att).map(|x| x / 4.8481368e-6)),
            ("nav error (filter), attitude [arcsec]", sigma3(&r.p_hat_att).map(|x| x / 4.8481368e-6)),
        ];
        for (n, v) in rows {
            let _ = writeln!(out, "  {n:<44} {}", fmt3(v));
        }
        let at_contact = if r.landing_frame.is_some() {
            format!(" (at contact {:.3})", 3.0 * r.dv_true_var.max(0.0).sqrt())
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "  ΔV dispersion 3σ {:.3} m/s at this time{at_contact}; ΔV estimate error 3σ {:.3} m/s (filter {:.3})",
            3.0 * r.dv_true_var_fixed_time.max(0.0).sqrt(),
            3.0 * r.dv_nav_err_var.max(0.0).sqrt(),
            3.0 * r.dv_hat_var.max(0.0).sqrt()
        );
        if let Some(lf) = &r.landing_frame {
            let _ = writeln!(out, "  landing frame (downrange, crossrange, up at the site):");
            let _ = writeln!(out, "  {:<44} {}", "true position rel. site [m]", fmt3(sigma3(&lf.position)));
            let _ = writeln!(out, "  {:<44} {}", "true surface velocity [m/s]", fmt3(sigma3(&lf.velocity)));
            let _ = writeln!(out, "  {:<44} {}", "relative nav error [m]", fmt3(sigma3(&lf.relative_nav_error)));
        }
    }
    if let Some(d) = l.p_hat_vs_fsw_max_rel {
        let _ = writeln!(
            out,
            "\nonboard covariance vs flight software: max relative difference of the diagonal {d:.2e} (every epoch, \
             update and reset of {} frames)",
            l.frames
        );
    }
    out
}

/// Selects one covariance block of a record.
type Block = fn(&Record) -> &Cov3;

/// CSV of the records: 3σ per axis of every block (LVLH downrange, crossrange, altitude; attitude
/// in body axes, radians).
pub fn csv(l: &LinCov) -> String {
    let blocks: [(&str, Block); 12] = [
        ("d_true_pos", |r| &r.d_true_pos),
        ("d_true_vel", |r| &r.d_true_vel),
        ("d_true_att", |r| &r.d_true_att),
        ("d_true_rel", |r| &r.d_true_rel),
        ("d_nav_pos", |r| &r.d_nav_pos),
        ("d_nav_vel", |r| &r.d_nav_vel),
        ("p_true_pos", |r| &r.p_true_pos),
        ("p_true_vel", |r| &r.p_true_vel),
        ("p_true_att", |r| &r.p_true_att),
        ("p_true_rel", |r| &r.p_true_rel),
        ("p_hat_pos", |r| &r.p_hat_pos),
        ("p_hat_rel", |r| &r.p_hat_rel),
    ];
    let mut out = String::from("t_s,phase,event");
    for (n, _) in &blocks {
        // Attitude blocks are in body axes [rad]; the others in LVLH [m, m/s].
        let (axes, unit) = if n.ends_with("att") {
            (["body_x", "body_y", "body_z"], "rad")
        } else {
            (["downrange", "crossrange", "up"], if n.ends_with("vel") { "m_s" } else { "m" })
        };
        for ax in axes {
            let _ = write!(out, ",{n}_{ax}_3sigma_{unit}");
        }
    }
    // ΔV: along the reference at the record's time (where the thesis reads it), then as the
    // record has it (at touchdown: at contact), then the estimate's error.
    out.push_str(",dv_true_fixed_time_3sigma_m_s,dv_true_3sigma_m_s,dv_nav_err_3sigma_m_s\n");
    for r in &l.records {
        let _ = write!(out, "{:.3},{},{}", r.t_s, r.phase.name(), r.event.map_or("", |e| e.name()));
        for (_, f) in &blocks {
            for v in sigma3(f(r)) {
                let _ = write!(out, ",{v:.6e}");
            }
        }
        let _ = writeln!(
            out,
            ",{:.6e},{:.6e},{:.6e}",
            3.0 * r.dv_true_var_fixed_time.max(0.0).sqrt(),
            3.0 * r.dv_true_var.max(0.0).sqrt(),
            3.0 * r.dv_nav_err_var.max(0.0).sqrt()
        );
    }
    out
}
