//! SVG figures of a reference run, in the manner of the thesis' Figs. 8.1-8.2: altitude against
//! range to the site (whole descent and the final 2 km), and thrust acceleration and pitch against
//! time from PDI, with the phase changes marked.

use anyhow::{Context, Result};
use covariance::engine::Cov3;
use harness::closed_loop::{Trajectory, relative};
use interfaces::msgs::Phase;
use interfaces::scenario::Scenario;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

pub use plotters::style::RGBColor;

/// One curve.
#[derive(Debug)]
pub struct Series {
    /// Legend entry.
    pub name: &'static str,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: RGBColor,
    /// Drawn dashed (a bound beside another that may lie on it: the filter's own ±3σ beside
    /// LinCov's).
    pub dashed: bool,
}

/// The figures' colours: the Okabe-Ito palette, told apart with any of the common colour-vision
/// deficiencies and in greyscale by lightness (Okabe & Ito, "Color Universal Design", 2008).
pub mod palette {
    use plotters::style::RGBColor;
    /// Blue.
    pub const BLUE: RGBColor = RGBColor(0, 114, 178);
    /// Vermillion.
    pub const VERMILLION: RGBColor = RGBColor(213, 94, 0);
    /// Bluish green.
    pub const GREEN: RGBColor = RGBColor(0, 158, 115);
    /// Orange.
    pub const ORANGE: RGBColor = RGBColor(230, 159, 0);
    /// Reddish purple.
    pub const PURPLE: RGBColor = RGBColor(204, 121, 167);
    /// Sky blue.
    pub const SKY: RGBColor = RGBColor(86, 180, 233);
    /// Grey, for the many thin lines of individual runs.
    pub const GREY: RGBColor = RGBColor(160, 160, 160);
    /// Black.
    pub const BLACK: RGBColor = RGBColor(0, 0, 0);
}

/// A tick label: at most four significant digits and no trailing zeros ("10000", "0.3", "-3000"),
/// powers of ten written "1e5" beyond 1e5 and below 1e-3 (a log axis spans many decades).
pub fn tick(v: &f64) -> String {
    let v = *v;
    if v == 0.0 || !v.is_finite() {
        return if v == 0.0 { "0".to_owned() } else { format!("{v}") };
    }
    let a = v.abs();
    let trim = |s: String| -> String {
        if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_owned() } else { s }
    };
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.3e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{}e{e}", trim(m.to_owned()));
    }
    let decimals = usize::try_from(3 - a.log10().floor() as i64).unwrap_or(0);
    trim(format!("{v:.decimals$}"))
}

/// A tick label on a logarithmic axis: a power of ten as 10ⁿ ("10⁴", "10⁻²"), anything else as
/// [`tick`].
pub fn log_tick(v: &f64) -> String {
    let e = v.log10().round();
    if *v > 0.0 && (v.log10() - e).abs() < 1e-9 && e.abs() < 400.0 {
        let sup = |c: char| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        };
        format!("10{}", format!("{}", e as i64).chars().map(sup).collect::<String>())
    } else {
        tick(v)
    }
}

/// The corner whose legend box (about a third of the plot wide and a line per entry high) covers
/// the fewest points, for points already mapped into the unit square (`None`: not drawn). Ties go
/// to the lower corners first: the phase marks' labels are at the top.
fn least_covered_corner(
    points: impl Iterator<Item = Option<(f64, f64)>> + Clone,
    entries: usize,
) -> SeriesLabelPosition {
    let (bw, bh) = (0.36, 0.05 + 0.045 * entries as f64);
    let corners = [
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
        (SeriesLabelPosition::LowerRight, 1.0 - bw, 0.0),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0 - bh),
        (SeriesLabelPosition::UpperRight, 1.0 - bw, 1.0 - bh),
    ];
    let mut best = (usize::MAX, SeriesLabelPosition::LowerLeft);
    for (pos, u0, v0) in corners {
        let covered =
            points.clone().flatten().filter(|(u, v)| *u >= u0 && *u <= u0 + bw && *v >= v0 && *v <= v0 + bh).count();
        if covered < best.0 {
            best = (covered, pos);
        }
    }
    best.1
}

/// Extent of the points of `series` whose y satisfies `keep`: (x min, x max, y min, y max).
fn bounds<'a>(series: impl IntoIterator<Item = &'a Series>, keep: impl Fn(f64) -> bool) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in series.into_iter().flat_map(|s| s.points.iter()).filter(|p| keep(p.1)) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    (x0, x1, y0, y1)
}

/// The embedded font every figure's text is laid out with (and, in PNG, drawn with): DejaVu Sans,
/// registered once as "sans-serif", so that a figure looks the same on every machine.
fn fonts() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    anyhow::ensure!(ok, "the embedded DejaVu Sans font did not load");
    Ok(())
}

/// The figures `draw` writes for each extension, SVG then PNG: every command's figures are
/// written in both (SVG to zoom into, PNG for documents and viewers without SVG).
pub fn svg_and_png(mut draw: impl FnMut(&str) -> Result<Vec<PathBuf>>) -> Result<Vec<PathBuf>> {
    let mut files = draw("svg")?;
    files.extend(draw("png")?);
    Ok(files)
}

/// Whether `path` names a PNG file (else the figure is SVG).
fn is_png(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

/// A line chart of `series` with vertical `marks`, as SVG, or PNG if `path` ends in `.png`; an
/// error names the file.
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    marks: &[(f64, &str)],
) -> Result<()> {
    fonts()?;
    let size = (900, 540);
    let drawn = if is_png(path) {
        draw_line_plot(BitMapBackend::new(path, size).into_drawing_area(), title, x_label, y_label, series, marks)
    } else {
        draw_line_plot(SVGBackend::new(path, size).into_drawing_area(), title, x_label, y_label, series, marks)
    };
    drawn.with_context(|| format!("drawing {}", path.display()))
}

/// Draws `$series` on `$chart` with its method `$draw` (`draw_series` for the primary axes,
/// `draw_secondary_series` for the secondary): named series 2 px wide and in the legend; an
/// unnamed series in the colour of a named one before it is that one's continuation (the −3σ of
/// a ±3σ pair), drawn alike; other unnamed series (the individual runs of a campaign) 1 px and not
/// in the legend. Dashed series are dashed.
macro_rules! draw_curves {
    ($chart:expr, $series:expr, $draw:ident) => {{
        let mut named: Vec<RGBColor> = Vec::new();
        for s in $series {
            let c = s.color;
            let continuation = s.name.is_empty() && named.contains(&c);
            let width = if s.name.is_empty() && !continuation { 1 } else { 2 };
            let style = c.stroke_width(width);
            let pts = s.points.iter().copied();
            if s.dashed {
                let drawn = $chart.$draw(DashedLineSeries::new(pts, 8, 5, style))?;
                if !s.name.is_empty() {
                    drawn
                        .label(s.name)
                        .legend(move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 20, y)], 6, 3, style));
                }
            } else {
                let drawn = $chart.$draw(LineSeries::new(pts, style))?;
                if !s.name.is_empty() {
                    drawn.label(s.name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
                }
            }
            if !s.name.is_empty() {
                named.push(c);
            }
        }
    }};
}

fn draw_line_plot<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    marks: &[(f64, &str)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (x0, x1, y0, y1) = bounds(series, |_| true);
    let pad = (y1 - y0).abs().max(1e-9) * 0.05;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).x_label_formatter(&tick).y_label_formatter(&tick).draw()?;
    draw_curves!(chart, series, draw_series);
    draw_marks(&mut chart, marks, (x0, x1), (y0 - pad, y1 + pad))?;
    let unit = |(x, y): (f64, f64)| ((x - x0) / (x1 - x0), (y - y0 + pad) / (y1 - y0 + 2.0 * pad));
    let entries = series.iter().filter(|s| !s.name.is_empty()).count();
    let corner =
        least_covered_corner(series.iter().flat_map(|s| s.points.iter().map(move |p| Some(unit(*p)))), entries);
    chart.configure_series_labels().position(corner).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

/// The phase `marks` on a linear chart whose y axis spans `ylo..yhi`: a grey vertical line each
/// and its label near the top, the labels on three levels in turn ([`mark_level`]).
fn draw_marks<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    marks: &[(f64, &str)],
    (x0, x1): (f64, f64),
    (ylo, yhi): (f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let pad = (yhi - ylo) / 1.1 * 0.05;
    for (k, &(x, label)) in marks.iter().enumerate() {
        if x >= x0 && x <= x1 {
            chart.draw_series(LineSeries::new(vec![(x, ylo), (x, yhi)], BLACK.mix(0.3)))?;
            let y = yhi - pad - 1.2 * pad * mark_level(k) as f64;
            chart.draw_series(std::iter::once(Text::new(label.to_owned(), (x, y), ("sans-serif", 13))))?;
        }
    }
    Ok(())
}

/// A line chart with two y axes: `left`'s series on the left axis, `right`'s on the right (each
/// axis labelled with its quantity and unit), and vertical `marks`; SVG, or PNG if `path` ends in
/// `.png`; an error names the file.
pub fn line_plot_2y(
    path: &Path,
    title: &str,
    x_label: &str,
    left: (&str, &[Series]),
    right: (&str, &[Series]),
    marks: &[(f64, &str)],
) -> Result<()> {
    fonts()?;
    let size = (900, 540);
    let drawn = if is_png(path) {
        draw_line_plot_2y(BitMapBackend::new(path, size).into_drawing_area(), title, x_label, left, right, marks)
    } else {
        draw_line_plot_2y(SVGBackend::new(path, size).into_drawing_area(), title, x_label, left, right, marks)
    };
    drawn.with_context(|| format!("drawing {}", path.display()))
}

fn draw_line_plot_2y<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    (y_label, left): (&str, &[Series]),
    (z_label, right): (&str, &[Series]),
    marks: &[(f64, &str)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (x0, x1, _, _) = bounds(left.iter().chain(right), |_| true);
    let (_, _, ly0, ly1) = bounds(left, |_| true);
    let (_, _, rz0, rz1) = bounds(right, |_| true);
    let (lpad, rpad) = ((ly1 - ly0).abs().max(1e-9) * 0.05, (rz1 - rz0).abs().max(1e-9) * 0.05);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .right_y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (ly0 - lpad)..(ly1 + lpad))?
        .set_secondary_coord(x0..x1, (rz0 - rpad)..(rz1 + rpad));
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).x_label_formatter(&tick).y_label_formatter(&tick).draw()?;
    chart.configure_secondary_axes().y_desc(z_label).y_label_formatter(&tick).draw()?;
    draw_curves!(chart, left, draw_series);
    draw_curves!(chart, right, draw_secondary_series);
    draw_marks(&mut chart, marks, (x0, x1), (ly0 - lpad, ly1 + lpad))?;
    let unit_l = |(x, y): (f64, f64)| ((x - x0) / (x1 - x0), (y - ly0 + lpad) / (ly1 - ly0 + 2.0 * lpad));
    let unit_r = |(x, z): (f64, f64)| ((x - x0) / (x1 - x0), (z - rz0 + rpad) / (rz1 - rz0 + 2.0 * rpad));
    let points = left
        .iter()
        .flat_map(move |s| s.points.iter().map(move |p| Some(unit_l(*p))))
        .chain(right.iter().flat_map(move |s| s.points.iter().map(move |p| Some(unit_r(*p)))));
    let entries = left.iter().chain(right).filter(|s| !s.name.is_empty()).count();
    let corner = least_covered_corner(points, entries);
    chart.configure_series_labels().position(corner).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

/// Writes the reference figures into `dir` as SVG; returns the files written.
pub fn reference_plots(s: &Scenario, traj: &Trajectory, dir: &Path) -> Result<Vec<PathBuf>> {
    reference_plots_as(s, traj, dir, "svg")
}

/// [`reference_plots`] with the files' extension `ext` ("svg" or "png").
pub fn reference_plots_as(s: &Scenario, traj: &Trajectory, dir: &Path, ext: &str) -> Result<Vec<PathBuf>> {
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
    let p = dir.join(format!("altitude_vs_range.{ext}"));
    line_plot(
        &p,
        "Reference descent: altitude against range to the site",
        "range to site [km]",
        "altitude [km]",
        &[Series {
            name: "reference",
            points: rel.iter().map(|(_, r, _)| (r.range_m / 1e3, r.altitude_m / 1e3)).collect(),
            color: palette::BLUE,
            dashed: false,
        }],
        &[],
    )?;
    out.push(p);
    let p = dir.join(format!("final_approach.{ext}"));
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
            color: palette::BLUE,
            dashed: false,
        }],
        &[],
    )?;
    out.push(p);
    let p = dir.join(format!("thrust_and_pitch.{ext}"));
    let thrust: Vec<(f64, f64)> = rel.iter().map(|(t, _, x)| (t - t_pdi, x.thrust_cmd_body.norm())).collect();
    // Pitch: angle of the engine axis above the local horizontal.
    let pitch: Vec<(f64, f64)> = rel
        .iter()
        .map(|(t, _, x)| {
            let e = s.vehicle.engine_axis_body;
            let axis = x.x.q_body_to_mci * interfaces::Vec3::new(e[0], e[1], e[2]);
            let up = x.x.r_mci.normalize();
            (t - t_pdi, axis.dot(&up).clamp(-1.0, 1.0).asin().to_degrees())
        })
        .collect();
    line_plot_2y(
        &p,
        "Thrust acceleration and pitch from PDI",
        "time from PDI [s]",
        (
            "thrust acceleration [m/s²]",
            &[Series { name: "thrust acceleration (left)", points: thrust, color: palette::VERMILLION, dashed: false }],
        ),
        (
            "engine axis above the horizontal [deg]",
            &[Series { name: "engine-axis elevation (right)", points: pitch, color: palette::BLUE, dashed: false }],
        ),
        &marks,
    )?;
    out.push(p);
    Ok(out)
}

/// The level (0, 1 or 2 rows below the top) of phase mark `k`'s label: the marks' labels take
/// the three levels in turn, so that the labels of the short phases (the 20 s pitch-up and the
/// 50 s approach) do not print over one another.
fn mark_level(k: usize) -> usize {
    k % 3
}

/// One curve of a LinCov figure. Dashed: the second of two curves that may lie on each other (the
/// filter's own covariance over the true navigation error; the run without the trigger over the
/// one with it).
struct Curve {
    series: Series,
}

impl Curve {
    fn solid(name: &'static str, points: Vec<(f64, f64)>, color: RGBColor) -> Curve {
        Curve { series: Series { name, points, color, dashed: false } }
    }

    fn dashed(name: &'static str, points: Vec<(f64, f64)>, color: RGBColor) -> Curve {
        Curve { series: Series { name, points, color, dashed: true } }
    }
}

/// One panel of a figure: its caption, y label and curves.
struct Panel {
    caption: &'static str,
    y_label: &'static str,
    curves: Vec<Curve>,
}

/// The corner of a log-y panel whose legend box would cover the fewest curve points
/// ([`least_covered_corner`]).
fn legend_corner(curves: &[Curve], (x0, x1): (f64, f64), (l0, l1): (f64, f64)) -> SeriesLabelPosition {
    let points = curves
        .iter()
        .flat_map(|c| c.series.points.iter())
        .map(move |&(x, y)| (y > 0.0 && y.is_finite()).then(|| ((x - x0) / (x1 - x0), (y.ln() - l0) / (l1 - l0))));
    least_covered_corner(points, curves.len())
}

/// A figure of side-by-side panels with logarithmic y axes (dispersions and errors span
/// kilometres to centimetres) and the phase changes marked, as SVG, or PNG if `path` ends in
/// `.png`; an error names the file.
fn log_panels(path: &Path, title: &str, x_label: &str, panels: &[Panel], marks: &[(f64, &str)]) -> Result<()> {
    fonts()?;
    let n = panels.len().max(1);
    let size = (160 + 740 * u32::try_from(n).unwrap_or(1), 560);
    let drawn = if is_png(path) {
        draw_log_panels(BitMapBackend::new(path, size).into_drawing_area(), title, x_label, panels, marks)
    } else {
        draw_log_panels(SVGBackend::new(path, size).into_drawing_area(), title, x_label, panels, marks)
    };
    drawn.with_context(|| format!("drawing {}", path.display()))
}

fn draw_log_panels<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    panels: &[Panel],
    marks: &[(f64, &str)],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let n = panels.len().max(1);
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    for (area, panel) in root.split_evenly((1, n)).iter().zip(panels) {
        let (mut x0, mut x1, mut y0, mut y1) =
            bounds(panel.curves.iter().map(|c| &c.series), |y| y > 0.0 && y.is_finite());
        if !(x0 < x1 && y0 < y1) {
            (x0, x1, y0, y1) = (0.0, 1.0, 1e-3, 1.0);
        }
        // Five decades at most: the height above the site vanishes at contact by definition (the
        // contact shaping), which would otherwise stretch the axis by many decades more.
        let (y0, y1) = ((y0 / 1.5).max(y1 * 1e-5), y1 * 4.0);
        let mut chart = ChartBuilder::on(area)
            .caption(panel.caption, ("sans-serif", 15))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(panel.y_label)
            .x_label_formatter(&tick)
            .y_label_formatter(&log_tick)
            .draw()?;
        for c in &panel.curves {
            let color = c.series.color;
            let pts: Vec<(f64, f64)> =
                c.series.points.iter().copied().filter(|(_, y)| *y > 0.0 && y.is_finite()).collect();
            if c.series.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts, 8, 5, color.stroke_width(2)))?
                    .label(c.series.name)
                    .legend(move |(x, y)| {
                        DashedPathElement::new(vec![(x, y), (x + 20, y)], 6, 3, color.stroke_width(2))
                    });
            } else {
                chart
                    .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
                    .label(c.series.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
        }
        for (k, &(x, label)) in marks.iter().enumerate() {
            if x >= x0 && x <= x1 {
                chart.draw_series(LineSeries::new(vec![(x, y0), (x, y1)], BLACK.mix(0.3)))?;
                let y = y1 / 1.4 / 1.6f64.powi(i32::try_from(mark_level(k)).unwrap_or(0));
                // Labels near the right edge end at their line instead of starting there.
                let h = if x > x0 + 0.85 * (x1 - x0) { HPos::Right } else { HPos::Left };
                let style = TextStyle::from(("sans-serif", 12).into_font()).pos(Pos::new(h, VPos::Top));
                chart.draw_series(std::iter::once(Text::new(label.to_owned(), (x, y), style)))?;
            }
        }
        let legend = legend_corner(&panel.curves, (x0, x1), (y0.ln(), y1.ln()));
        chart.configure_series_labels().position(legend).background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    root.present()?;
    Ok(())
}

/// The x label of the LinCov figures.
const PDI_TIME_LABEL: &str = "time from PDI [s]";

/// The records of `l` from 300 s before its PDI on.
fn window(l: &covariance::LinCov) -> Vec<covariance::Record> {
    l.records.iter().filter(|r| r.t_s >= l.t_pdi_s - 300.0).cloned().collect()
}

/// The 3σ magnitude of a 3 × 3 covariance block.
fn mag(c: &Cov3) -> f64 {
    3.0 * (c[0][0] + c[1][1] + c[2][2]).max(0.0).sqrt()
}

/// The 3σ of component `i` of a 3 × 3 covariance block.
fn comp(c: &Cov3, i: usize) -> f64 {
    3.0 * c[i][i].max(0.0).sqrt()
}

/// `f` of each of `recs` against time from the PDI of their own run `l`.
fn series_of(
    l: &covariance::LinCov,
    recs: &[covariance::Record],
    f: &dyn Fn(&covariance::Record) -> f64,
) -> Vec<(f64, f64)> {
    recs.iter().map(|r| (r.t_s - l.t_pdi_s, f(r))).collect::<Vec<(f64, f64)>>()
}

/// The phase marks of the LinCov figures: PDI, then each change to pitch-up, approach and
/// terminal descent in `recs`, against time from `t_pdi`.
fn phase_marks(recs: &[covariance::Record], t_pdi: f64) -> Vec<(f64, &'static str)> {
    let mut marks: Vec<(f64, &str)> = vec![(0.0, "PDI")];
    let mut last = Phase::Braking;
    for r in recs {
        if r.phase != last {
            let name = match r.phase {
                Phase::PitchUp => "pitch-up",
                Phase::Approach => "approach",
                Phase::TerminalDescent => "terminal",
                _ => "",
            };
            if !name.is_empty() {
                marks.push((r.t_s - t_pdi, name));
            }
            last = r.phase;
        }
    }
    marks
}

/// Figures of a LinCov run in the manner of thesis Figs. 8.3-8.5, against time from PDI with the
/// phase changes marked:
/// * 3σ magnitudes of the true dispersion, the true navigation error and the filter's covariance
///   (position relative to the site, velocity, attitude), over the whole flight (the coast, with
///   the altimeter's first data, included) and from shortly before PDI to touchdown (Fig. 8.3);
/// * their LVLH components, position relative to the site and velocity, from shortly before PDI
///   (Fig. 8.4), the dispersion with and, when `untriggered` is given, without the PDI trigger;
/// * the ΔV dispersion and the ΔV estimate's error (Fig. 8.5), with and without the trigger;
/// * the position dispersion with and without the trigger.
pub fn lincov_plots(
    l: &covariance::LinCov,
    untriggered: Option<&covariance::LinCov>,
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    lincov_plots_as(l, untriggered, dir, "svg")
}

/// [`lincov_plots`] as files of extension `ext` (`svg` or `png`).
pub fn lincov_plots_as(
    l: &covariance::LinCov,
    untriggered: Option<&covariance::LinCov>,
    dir: &Path,
    ext: &str,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let recs = window(l);
    let ur = untriggered.map(window);
    let unt = untriggered.zip(ur.as_deref());
    let marks = phase_marks(&recs, l.t_pdi_s);
    let mut out = magnitude_plots(l, &recs, &marks, dir, ext)?;
    out.extend(lvlh_plots(l, &recs, unt, &marks, dir, ext)?);
    out.push(delta_v_plot(l, &recs, unt, &marks, dir, ext)?);
    if let Some((u, ur)) = unt {
        out.push(trigger_plot(l, &recs, u, ur, &marks, dir, ext)?);
    }
    Ok(out)
}

/// Fig. 8.3: the 3σ magnitudes of position, velocity and attitude over the whole flight of `l`
/// and over `recs` (from shortly before PDI).
fn magnitude_plots(
    l: &covariance::LinCov,
    recs: &[covariance::Record],
    marks: &[(f64, &str)],
    dir: &Path,
    ext: &str,
) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    type Pick = fn(&covariance::Record) -> [&Cov3; 3];
    let figs: [(&str, &str, &'static str, Pick, f64); 3] = [
        (
            "lincov_position.svg",
            "Position relative to the site: 3σ magnitude",
            "3σ [m]",
            |r| [&r.d_true_rel, &r.p_true_rel, &r.p_hat_rel],
            1.0,
        ),
        (
            "lincov_velocity.svg",
            "Velocity: 3σ magnitude",
            "3σ [m/s]",
            |r| [&r.d_true_vel, &r.p_true_vel, &r.p_hat_vel],
            1.0,
        ),
        (
            "lincov_attitude.svg",
            "Attitude: 3σ magnitude",
            "3σ [arcsec]",
            |r| [&r.d_true_att, &r.p_true_att, &r.p_hat_att],
            1.0 / interfaces::constants::ARCSEC_RAD,
        ),
    ];
    for (file, title, unit, pick, k) in figs {
        let curves = |recs: &[covariance::Record]| {
            vec![
                Curve::solid("true dispersion", series_of(l, recs, &|r| mag(pick(r)[0]) * k), palette::VERMILLION),
                Curve::solid("navigation error (true)", series_of(l, recs, &|r| mag(pick(r)[1]) * k), palette::BLUE),
                Curve::dashed(
                    "navigation error (filter)",
                    series_of(l, recs, &|r| mag(pick(r)[2]) * k),
                    palette::GREEN,
                ),
            ]
        };
        let p = dir.join(file.replace(".svg", &format!(".{ext}")));
        log_panels(
            &p,
            title,
            PDI_TIME_LABEL,
            &[
                Panel { caption: "whole flight", y_label: unit, curves: curves(&l.records) },
                Panel { caption: "from PDI to touchdown", y_label: unit, curves: curves(recs) },
            ],
            marks,
        )?;
        out.push(p);
    }
    Ok(out)
}

/// Fig. 8.4: the LVLH components of the true dispersion (with and, given the run without the
/// trigger `unt` and its records, without the trigger) and of the navigation error (true and the
/// filter's) over `recs`, position relative to the site and velocity.
fn lvlh_plots(
    l: &covariance::LinCov,
    recs: &[covariance::Record],
    unt: Option<(&covariance::LinCov, &[covariance::Record])>,
    marks: &[(f64, &str)],
    dir: &Path,
    ext: &str,
) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let colors = [palette::VERMILLION, palette::BLUE, palette::GREEN];
    type PickLvlh = fn(&covariance::Record) -> [Cov3; 2];
    // File, title, the solid curves' blocks, the dashed curves' blocks from the same run (`None`:
    // the solid ones' from the run without the trigger), and the curves' names.
    type LvlhFig = (&'static str, &'static str, PickLvlh, Option<PickLvlh>, [[&'static str; 3]; 2]);
    let lvlh: [LvlhFig; 2] = [
        (
            "lincov_dispersion_lvlh.svg",
            "True dispersion, LVLH components, 3σ",
            |r| [r.d_true_rel, r.d_true_vel],
            None,
            [
                ["downrange", "crossrange", "altitude"],
                ["downrange, no trigger", "crossrange, no trigger", "altitude, no trigger"],
            ],
        ),
        (
            "lincov_nav_error_lvlh.svg",
            "Navigation error, LVLH components, 3σ",
            |r| [r.p_true_rel, r.p_true_vel],
            Some(|r| [r.p_hat_rel, r.p_hat_vel]),
            [["downrange", "crossrange", "altitude"], ["downrange, filter", "crossrange, filter", "altitude, filter"]],
        ),
    ];
    for (file, title, pick, dashed, names) in lvlh {
        let mut panels = Vec::new();
        for (b, (caption, unit)) in
            [("position relative to the site", "3σ [m]"), ("velocity", "3σ [m/s]")].into_iter().enumerate()
        {
            let mut curves = Vec::new();
            for i in 0..3 {
                curves.push(Curve::solid(names[0][i], series_of(l, recs, &|r| comp(&pick(r)[b], i)), colors[i]));
                if let Some(second) = dashed {
                    curves.push(Curve::dashed(names[1][i], series_of(l, recs, &|r| comp(&second(r)[b], i)), colors[i]));
                } else if let Some((u, ur)) = unt {
                    curves.push(Curve::dashed(names[1][i], series_of(u, ur, &|r| comp(&pick(r)[b], i)), colors[i]));
                }
            }
            panels.push(Panel { caption, y_label: unit, curves });
        }
        let p = dir.join(file.replace(".svg", &format!(".{ext}")));
        log_panels(&p, title, PDI_TIME_LABEL, &panels, marks)?;
        out.push(p);
    }
    Ok(out)
}

/// Fig. 8.5: the ΔV dispersion along the reference at fixed times (with and, given the run without the trigger `unt` and its
/// records, without the trigger) and the ΔV estimate's error over `recs`.
fn delta_v_plot(
    l: &covariance::LinCov,
    recs: &[covariance::Record],
    unt: Option<(&covariance::LinCov, &[covariance::Record])>,
    marks: &[(f64, &str)],
    dir: &Path,
    ext: &str,
) -> Result<PathBuf> {
    let p = dir.join(format!("lincov_delta_v.{ext}"));
    let dv = |r: &covariance::Record| 3.0 * r.dv_true_var_fixed_time.max(0.0).sqrt();
    let mut curves = vec![
        Curve::solid("ΔV dispersion (trigger)", series_of(l, recs, &dv), palette::VERMILLION),
        Curve::solid(
            "ΔV estimate error",
            series_of(l, recs, &|r| 3.0 * r.dv_nav_err_var.max(0.0).sqrt()),
            palette::BLUE,
        ),
    ];
    if let Some((u, ur)) = unt {
        curves.push(Curve::dashed("ΔV dispersion (no trigger)", series_of(u, ur, &dv), palette::PURPLE));
    }
    log_panels(&p, "ΔV: 3σ", PDI_TIME_LABEL, &[Panel { caption: "", y_label: "3σ [m/s]", curves }], marks)?;
    Ok(p)
}

/// The position dispersion's 3σ magnitude with the trigger (`l` over `recs`) and without it (`u`
/// over `ur`).
fn trigger_plot(
    l: &covariance::LinCov,
    recs: &[covariance::Record],
    u: &covariance::LinCov,
    ur: &[covariance::Record],
    marks: &[(f64, &str)],
    dir: &Path,
    ext: &str,
) -> Result<PathBuf> {
    let p = dir.join(format!("lincov_trigger.{ext}"));
    let curves = vec![
        Curve::solid("range trigger (shaped)", series_of(l, recs, &|r| mag(&r.d_true_rel)), palette::VERMILLION),
        Curve::dashed("time trigger", series_of(u, ur, &|r| mag(&r.d_true_rel)), palette::BLUE),
    ];
    log_panels(
        &p,
        "Position dispersion relative to the site with and without the PDI trigger, 3σ magnitude",
        PDI_TIME_LABEL,
        &[Panel { caption: "", y_label: "3σ [m]", curves }],
        marks,
    )?;
    Ok(p)
}

/// A campaign figure's LinCov block.
type CampaignPick = fn(&covariance::Record) -> Cov3;

/// A campaign figure: file stem, title, unit, scale, index into the Point arrays, LinCov block,
/// axis, whether a dispersion.
type CampaignFig = (String, String, &'static str, f64, usize, CampaignPick, usize, bool);

/// The campaign figures: per axis, the navigation error of position, velocity and attitude and
/// the position dispersion.
fn campaign_figs() -> Vec<CampaignFig> {
    let axes = ["downrange", "crossrange", "altitude"];
    let body = ["x", "y", "z"];
    let mut figs: Vec<CampaignFig> = Vec::new();
    for i in 0..3 {
        figs.push((
            format!("mc_nav_position_{}", axes[i]),
            format!("Position navigation error, {}", axes[i]),
            "m",
            1.0,
            i,
            |r| r.p_true_pos,
            i,
            false,
        ));
        figs.push((
            format!("mc_nav_velocity_{}", axes[i]),
            format!("Velocity navigation error, {}", axes[i]),
            "m/s",
            1.0,
            3 + i,
            |r| r.p_true_vel,
            i,
            false,
        ));
        figs.push((
            format!("mc_nav_attitude_{}", body[i]),
            format!("Attitude navigation error, body {}", body[i]),
            "arcsec",
            1.0 / interfaces::constants::ARCSEC_RAD,
            6 + i,
            |r| r.p_true_att,
            i,
            false,
        ));
        figs.push((
            format!("mc_dispersion_position_{}", axes[i]),
            format!("True position dispersion, {}", axes[i]),
            "m",
            1.0,
            i,
            |r| r.d_true_pos,
            i,
            true,
        ));
    }
    figs
}

/// Figures of a campaign against LinCov: each run's navigation error per axis (thin lines, at
/// most `max_runs` of them) with the LinCov ±3σ of the true navigation error and the filter's own
/// ±3σ (the campaign's mean), and each run's position dispersion with the LinCov ±3σ of the true
/// dispersion; over the whole flight and over the last 200 s.
pub fn campaign_plots(
    l: &covariance::LinCov,
    runs: &[analysis::mc::CampaignRun],
    max_runs: usize,
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    campaign_plots_as(l, runs, max_runs, dir, "svg")
}

/// [`campaign_plots`] with the files' extension `ext` ("svg" or "png").
pub fn campaign_plots_as(
    l: &covariance::LinCov,
    runs: &[analysis::mc::CampaignRun],
    max_runs: usize,
    dir: &Path,
    ext: &str,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let t_end = l.records.last().map_or(0.0, |r| r.t_s);
    let mut out = Vec::new();
    for (stem, title, unit, k, idx, pick, ax, disp) in campaign_figs() {
        for (suffix, t0, label) in [("", f64::NEG_INFINITY, "whole flight"), ("_final", t_end - 200.0, "last 200 s")] {
            let mut series = run_series(runs, max_runs, t0, k, idx, disp);
            let lin: Vec<(f64, f64)> =
                l.records.iter().filter(|r| r.t_s >= t0).map(|r| (r.t_s, k * comp(&pick(r), ax))).collect();
            // LinCov's bounds solid, the filter's own dashed over them: where they coincide (a
            // consistent filter) both stay visible.
            series
                .push(Series { name: "LinCov ±3σ", points: lin.clone(), color: palette::VERMILLION, dashed: false });
            series.push(Series {
                name: "",
                points: lin.iter().map(|&(t, y)| (t, -y)).collect(),
                color: palette::VERMILLION,
                dashed: false,
            });
            if !disp {
                let fs = filter_sigma(runs, t0, k, idx);
                series.push(Series {
                    name: "filter ±3σ (mean of the runs)",
                    points: fs.clone(),
                    color: palette::BLUE,
                    dashed: true,
                });
                series.push(Series {
                    name: "",
                    points: fs.iter().map(|&(t, y)| (t, -y)).collect(),
                    color: palette::BLUE,
                    dashed: true,
                });
            }
            let p = dir.join(format!("{stem}{suffix}.{ext}"));
            let what = if disp { "dispersion" } else { "navigation error" };
            line_plot(
                &p,
                &format!("{title} ({label}, {} runs)", runs.len().min(max_runs)),
                "flight time [s]",
                &format!("{what} [{unit}]"),
                &series,
                &[],
            )?;
            out.push(p);
        }
    }
    Ok(out)
}

/// The first `max_runs` runs' navigation error (`disp`: dispersion) `idx` from `t0` on, scaled
/// by `k`, as thin unnamed grey lines.
fn run_series(
    runs: &[analysis::mc::CampaignRun],
    max_runs: usize,
    t0: f64,
    k: f64,
    idx: usize,
    disp: bool,
) -> Vec<Series> {
    let mut series = Vec::new();
    for r in runs.iter().take(max_runs) {
        let pts: Vec<(f64, f64)> = r
            .grid
            .iter()
            .flatten()
            .filter(|p| p.t_s >= t0)
            .map(|p| (p.t_s, k * if disp { p.dispersion[idx] } else { p.nav_error[idx] }))
            .filter(|(_, y)| y.is_finite())
            .collect();
        series.push(Series { name: "", points: pts, color: palette::GREY, dashed: false });
    }
    series
}

/// The filter's own 3σ of `idx` scaled by `k`, averaged over the runs at each grid time from `t0`
/// on.
fn filter_sigma(runs: &[analysis::mc::CampaignRun], t0: f64, k: f64, idx: usize) -> Vec<(f64, f64)> {
    let n_grid = runs.iter().map(|r| r.grid.len()).max().unwrap_or(0);
    let mut fs = Vec::new();
    for g in 0..n_grid {
        let vals: Vec<(f64, f64)> = runs
            .iter()
            .filter_map(|r| r.grid.get(g).copied().flatten())
            .map(|p| (p.t_s, p.filter_sigma[idx]))
            .collect();
        if let Some(&(t, _)) = vals.first()
            && t >= t0
        {
            let m = vals.iter().map(|v| v.1).sum::<f64>() / vals.len() as f64;
            fs.push((t, 3.0 * k * m));
        }
    }
    fs
}

/// Fig. 7.2 of the thesis from the final approach study: the hazard-relative horizontal
/// navigation error at touchdown (the 3σ ellipse's radius) against the time remaining after the
/// last HDA scan, every case a point coloured by velocimeter (radar, lidar) and shaped by Table
/// 7.4's case (circle: one scan at the start; triangle: scans in a window), with the
/// least-squares line and its R². Writes `fig-7-2-final-approach.{svg,png}` in `dir`.
pub fn final_approach_plots(study: &analysis::approach_study::Study, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    fonts()?;
    svg_and_png(|ext| {
        let path = dir.join(format!("fig-7-2-final-approach.{ext}"));
        let size = (900, 600);
        let drawn = if is_png(&path) {
            draw_final_approach(BitMapBackend::new(&path, size).into_drawing_area(), study)
        } else {
            draw_final_approach(SVGBackend::new(&path, size).into_drawing_area(), study)
        };
        drawn.with_context(|| format!("drawing {}", path.display()))?;
        Ok(vec![path])
    })
}

fn draw_final_approach<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    study: &analysis::approach_study::Study,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let pts: Vec<(f64, f64)> = study
        .rows
        .iter()
        .map(|r| (r.time_after_last_scan_s, r.ellipse_radius_3sigma_m))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let x1 = pts.iter().map(|p| p.0).fold(0.0, f64::max) * 1.05;
    let y1 = pts.iter().map(|p| p.1).fold(0.0, f64::max) * 1.08;
    let mut chart = ChartBuilder::on(&root)
        .caption("final approach: hazard-relative error at touchdown after the last HDA scan", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x1.max(1.0), 0.0..y1.max(1e-3))?;
    chart
        .configure_mesh()
        .x_desc("time from the last HDA scan to touchdown [s]")
        .y_desc("horizontal navigation error, 3σ ellipse radius [m]")
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .draw()?;
    for (vel, color) in [("radar", palette::BLUE), ("lidar", palette::VERMILLION)] {
        for case in [1u8, 2] {
            let p: Vec<(f64, f64)> = study
                .rows
                .iter()
                .filter(|r| r.velocimeter == vel && r.case == case)
                .map(|r| (r.time_after_last_scan_s, r.ellipse_radius_3sigma_m))
                .collect();
            if p.is_empty() {
                continue;
            }
            let style = color.mix(0.6).filled();
            let label = format!("{vel}, case {case}");
            if case == 1 {
                chart
                    .draw_series(p.iter().map(|&q| Circle::new(q, 3, style)))?
                    .label(label)
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, style));
            } else {
                chart
                    .draw_series(p.iter().map(|&q| TriangleMarker::new(q, 5, style)))?
                    .label(label)
                    .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 5, style));
            }
        }
    }
    let (b0, b1) = (study.fit_intercept_m, study.fit_slope_m_s);
    let line = BLACK.stroke_width(2);
    chart
        .draw_series(LineSeries::new([(0.0, b0), (x1, b0 + b1 * x1)], line))?
        .label(format!("least squares: {b0:.2} m + {b1:.4} m/s × t, R² = {:.3}", study.fit_r_squared))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], line));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short_and_exact() {
        for (v, want) in [
            (10000.0, "10000"),
            (0.30000000000000004, "0.3"),
            (-3000.0, "-3000"),
            (2.5, "2.5"),
            (0.001, "0.001"),
            (1e5, "1e5"),
            (2.5e-4, "2.5e-4"),
            (1234.5678, "1235"),
            (0.0, "0"),
        ] {
            assert_eq!(tick(&v), want, "{v}");
        }
    }

    #[test]
    fn log_ticks_are_powers_of_ten() {
        for (v, want) in
            [(1e4, "10⁴"), (100.0, "10²"), (1.0, "10⁰"), (0.01, "10⁻²"), (1e-12, "10⁻¹²"), (20.0, "20"), (0.5, "0.5")]
        {
            assert_eq!(log_tick(&v), want, "{v}");
        }
    }

    /// Points only in the lower left: the legend goes to the lower right (the next corner in
    /// preference); points everywhere but the upper right: there.
    #[test]
    fn the_legend_goes_where_it_covers_the_fewest_points() {
        let lower_left = (0..50).map(|i| Some((f64::from(i) * 0.005, f64::from(i) * 0.004)));
        assert!(matches!(least_covered_corner(lower_left, 2), SeriesLabelPosition::LowerRight));
        let grid: Vec<_> = (0..20)
            .flat_map(|i| (0..20).map(move |j| (f64::from(i) / 19.0, f64::from(j) / 19.0)))
            .filter(|(u, v)| !(*u > 0.6 && *v > 0.8))
            .map(Some)
            .collect();
        assert!(matches!(least_covered_corner(grid.into_iter(), 2), SeriesLabelPosition::UpperRight));
    }

    /// Two quantities on one figure get an axis each, labelled with quantity and unit, and the
    /// ticks read as numbers ("10000", not "10000.0").
    #[test]
    fn a_two_axis_figure_labels_both_axes() {
        let dir = std::env::temp_dir().join(format!("lander-plot-2y-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("two.svg");
        let a = [Series { name: "a", points: vec![(0.0, 0.0), (1.0, 10000.0)], color: palette::BLUE, dashed: false }];
        let b = [Series { name: "b", points: vec![(0.0, 90.0), (1.0, 0.0)], color: palette::VERMILLION, dashed: true }];
        line_plot_2y(&p, "t", "time [s]", ("left quantity [m]", &a), ("right quantity [deg]", &b), &[]).unwrap();
        let svg = std::fs::read_to_string(&p).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(svg.contains("left quantity [m]") && svg.contains("right quantity [deg]"));
        assert!(svg.contains("\n10000\n") && !svg.contains("10000.0"), "tick labels");
        assert!(svg.contains("stroke-dasharray") || svg.matches("<polyline").count() > 2, "the dashed series");
    }
}
