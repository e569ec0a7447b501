//! The LinCov figures (`lander lincov --plots`): every figure is written as SVG, and the
//! magnitude figures cover the whole flight, the coast included (thesis Fig. 8.3 shows the coast
//! beside the powered descent; the altimeter's first data, at about 45 min, are in the coast).

use covariance::{Options, run};
use std::sync::OnceLock;

/// The figures of the baseline run (with the time-triggered run beside it): each file's name and
/// text, read back from the directory they were written to (removed after).
fn figures() -> &'static Vec<(String, String)> {
    static FIGURES: OnceLock<Vec<(String, String)>> = OnceLock::new();
    FIGURES.get_or_init(|| {
        let s = tests::baseline();
        let l = run(&s, &Options::default()).expect("baseline");
        let mut st = s.clone();
        st.pdi.trigger = interfaces::scenario::PdiTrigger::Time;
        st.pdi.time_s = l.t_pdi_s - 1e-3;
        let u = run(&st, &Options::default()).expect("time trigger");
        let dir = std::env::temp_dir().join(format!("lander-plots-test-{}", std::process::id()));
        let files = report::plots::lincov_plots(&l, Some(&u), &dir).expect("figures");
        let figures = files
            .iter()
            .map(|p| {
                let name = p.file_name().expect("file name").to_string_lossy().into_owned();
                (name, std::fs::read_to_string(p).expect("readable"))
            })
            .collect();
        std::fs::remove_dir_all(&dir).ok();
        figures
    })
}

#[test]
fn lincov_figures_are_written_as_svg() {
    let names: Vec<&str> = figures().iter().map(|(n, _)| n.as_str()).collect();
    for want in [
        "lincov_position.svg",
        "lincov_velocity.svg",
        "lincov_attitude.svg",
        "lincov_dispersion_lvlh.svg",
        "lincov_nav_error_lvlh.svg",
        "lincov_delta_v.svg",
        "lincov_trigger.svg",
    ] {
        assert!(names.contains(&want), "{want} not written (wrote {names:?})");
    }
    for (name, text) in figures() {
        assert!(text.trim_start().starts_with("<svg") && text.trim_end().ends_with("</svg>"), "{name} is not SVG");
    }
}

/// The whole-flight panel's time axis reaches back over the 3,330 s coast: a tick at −3000 s
/// from PDI (the powered-descent panel starts at −300 s).
#[test]
fn lincov_magnitude_figures_cover_the_coast() {
    let (_, pos) = figures().iter().find(|(n, _)| n == "lincov_position.svg").expect("position figure");
    assert!(pos.contains("whole flight") && pos.contains("-3000"), "the position figure does not show the coast");
}
