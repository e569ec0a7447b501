//! The LinCov figures (`lander lincov --plots`): every figure is written as SVG, and the
//! magnitude figures cover the whole flight, the coast included (thesis Fig. 8.3 shows the coast
//! beside the powered descent; the altimeter's first data at 45.8 min are in the coast).

use covariance::{Options, run};

#[test]
fn lincov_figures_are_written_and_cover_the_coast() {
    let s = sim::scenario::baseline();
    let l = run(&s, &Options::default()).expect("baseline");
    let mut st = s.clone();
    st.pdi.trigger = interfaces::scenario::PdiTrigger::Time;
    st.pdi.time_s = l.t_pdi_s - 1e-3;
    let u = run(&st, &Options::default()).expect("time trigger");
    let dir = std::env::temp_dir().join(format!("lander-plots-test-{}", std::process::id()));
    let files = report::plots::lincov_plots(&l, Some(&u), &dir).expect("figures");
    let names: Vec<String> =
        files.iter().map(|p| p.file_name().expect("file name").to_string_lossy().into_owned()).collect();
    for want in [
        "lincov_position.svg",
        "lincov_velocity.svg",
        "lincov_attitude.svg",
        "lincov_dispersion_lvlh.svg",
        "lincov_nav_error_lvlh.svg",
        "lincov_delta_v.svg",
        "lincov_trigger.svg",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} not written (wrote {names:?})");
    }
    for f in &files {
        let text = std::fs::read_to_string(f).expect("readable");
        assert!(
            text.trim_start().starts_with("<svg") && text.trim_end().ends_with("</svg>"),
            "{} is not SVG",
            f.display()
        );
    }
    // The whole-flight panel's time axis reaches back over the 3,330 s coast: a tick at −3000 s
    // from PDI (the powered-descent panel starts at −300 s).
    let pos = std::fs::read_to_string(dir.join("lincov_position.svg")).expect("position figure");
    assert!(pos.contains("whole flight") && pos.contains("-3000"), "the position figure does not show the coast");
    std::fs::remove_dir_all(&dir).ok();
}
