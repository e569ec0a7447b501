//! SVG figures of a reference run, in the manner of the thesis' Figs. 8.1-8.2: altitude against
//! range to the site (whole descent and the final 2 km), and thrust acceleration and pitch against
//! time from PDI, with the phase changes marked.

use crate::closed_loop::{Trajectory, relative};
use anyhow::{Context, Result};
use interfaces::msgs::Phase;
use interfaces::scenario::Scenario;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One curve.
pub(crate) struct Series {
    pub(crate) name: &'static str,
    pub(crate) points: Vec<(f64, f64)>,
    pub(crate) color: RGBColor,
}

/// A line chart of `series` with vertical `marks`, as SVG.
pub(crate) fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    marks: &[(f64, &str)],
) -> Result<()> {
    let root = SVGBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(x, y) in &s.points {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    let pad = (y1 - y0).abs().max(1e-9) * 0.05;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw()?;
    for s in series {
        let c = s.color;
        chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))?
            .label(s.name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
    }
    for &(x, label) in marks {
        if x >= x0 && x <= x1 {
            chart.draw_series(LineSeries::new(vec![(x, y0 - pad), (x, y1 + pad)], BLACK.mix(0.3)))?;
            chart.draw_series(std::iter::once(Text::new(label.to_owned(), (x, y1), ("sans-serif", 13))))?;
        }
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

/// Writes the reference figures into `dir`; returns the files written.
pub fn reference_plots(s: &Scenario, traj: &Trajectory, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let t_pdi = traj.t_pdi_s.unwrap_or(0.0);
    let powered: Vec<_> = traj.samples.iter().filter(|x| x.phase != Phase::Coast).step_by(10).collect();
    let rel: Vec<_> = powered
        .iter()
        .map(|x| (x.time.as_secs_f64(), relative(s, x.time.as_secs_f64(), &x.x, &x.r_site_mci), x))
        .collect();
    let marks: Vec<(f64, &str)> =
        [(Phase::PitchUp, "pitch-up"), (Phase::Approach, "approach"), (Phase::TerminalDescent, "terminal")]
            .iter()
            .filter_map(|(p, n)| {
                traj.phase_start[*p as usize].map(|i| (traj.samples[i].time.as_secs_f64() - t_pdi, *n))
            })
            .collect();
    let mut out = Vec::new();
    let p = dir.join("altitude_vs_range.svg");
    line_plot(
        &p,
        "Reference descent: altitude against range to the site",
        "range to site [km]",
        "altitude [km]",
        &[Series {
            name: "reference",
            points: rel.iter().map(|(_, r, _)| (r.range_m / 1e3, r.altitude_m / 1e3)).collect(),
            color: BLUE,
        }],
        &[],
    )?;
    out.push(p);
    let p = dir.join("final_approach.svg");
    line_plot(
        &p,
        "Pitch-up, approach and terminal descent: height against downrange",
        "downrange relative to the site [m]",
        "height above the site [m]",
        &[Series {
            name: "reference",
            points: rel
                .iter()
                .filter(|(_, r, _)| r.pos_lf_m.x > -2000.0 && r.height_m < 600.0)
                .map(|(_, r, _)| (r.pos_lf_m.x, r.height_m))
                .collect(),
            color: BLUE,
        }],
        &[],
    )?;
    out.push(p);
    let p = dir.join("thrust_and_pitch.svg");
    let thrust: Vec<(f64, f64)> = rel.iter().map(|(t, _, x)| (t - t_pdi, x.thrust_cmd_body.norm())).collect();
    // Pitch: angle of the engine axis above the local horizontal.
    let pitch: Vec<(f64, f64)> = rel
        .iter()
        .map(|(t, _, x)| {
            let e = s.vehicle.engine_axis_body;
            let axis = x.x.q_body_to_mci * interfaces::Vec3::new(e[0], e[1], e[2]);
            let up = x.x.r_mci.normalize();
            (t - t_pdi, axis.dot(&up).clamp(-1.0, 1.0).asin().to_degrees() / 10.0)
        })
        .collect();
    line_plot(
        &p,
        "Thrust acceleration and pitch from PDI",
        "time from PDI [s]",
        "thrust acceleration [m/s²]; engine-axis elevation [10 deg]",
        &[
            Series { name: "thrust acceleration [m/s²]", points: thrust, color: RED },
            Series { name: "engine axis above horizontal [10 deg]", points: pitch, color: BLUE },
        ],
        &marks,
    )?;
    out.push(p);
    Ok(out)
}
