//! How far apart two scenarios' LinCov references are when they differ only in error levels:
//! the flight software flies the noise-free plant for the baseline and for the multi-parameter
//! study's low-DSN, 20 mGal, 60 s TRN, time-triggered case; printed every 500 s and at the
//! largest separation: each estimate's distance from the truth and the two estimates' distance.
//! The filter's estimate drifts from the truth (its midpoint propagation against the plant's
//! RK4) and each case's gains pull it back differently; this is why a case replayed on the
//! baseline's recorded reference differs from its own run at the 1e-5 level
//! (`tests/tests/lincov.rs`, `replayed_cases_equal_their_own_runs`).
//!
//! `cargo run --release -p analysis --example reference_spread`

use interfaces::Vec3;
use interfaces::scenario::Scenario;

/// (time, estimated position, true position) every frame to contact or `t_end_s`: the flight
/// software on the noise-free plant, the loop LinCov's reference flies.
fn fly(s: &Scenario, t_end_s: f64) -> Vec<(f64, Vec3, Vec3)> {
    let mut fsw = harness::flight_software(s).expect("the flight software takes the scenario");
    let mut plant = harness::run::PlantLoop::noise_free(s);
    let mut out = Vec::new();
    while let Some((sf, truth)) = plant.next_frame() {
        let o = fsw.step(&sf);
        let t = sf.time.as_secs_f64();
        out.push((t, fsw.filter().x.r, truth.x.r_mci));
        if t >= t_end_s || plant.apply(&truth, &o.cmd, &o.telemetry).is_some() {
            break;
        }
    }
    out
}

fn main() {
    let base = sim::scenario::baseline();
    let t_pdi = covariance::reference_pdi_time(&base).expect("reference PDI");
    let cases = covariance::trade::cases(covariance::trade::Study::MultiParameter, &base, t_pdi).expect("cases");
    let case = cases
        .iter()
        .find(|c| c.params.iter().map(|(_, v)| v.as_str()).collect::<Vec<_>>() == ["none", "60", "20", "low"])
        .expect("the low-DSN case");
    let a = fly(&base, 3968.0);
    let b = fly(&case.scenario, 3968.0);
    let mut worst = (0.0, 0.0f64);
    for ((t, ea, ta), (_, eb, tb)) in a.iter().zip(&b) {
        let d = (ea - eb).norm();
        if d > worst.1 {
            worst = (*t, d);
        }
        if (t % 500.0) < 0.01 {
            println!(
                "t {t:7.1} s  estimate - truth: baseline {:.2e} m, case {:.2e} m;  baseline - case estimate {d:.2e} m",
                (ea - ta).norm(),
                (eb - tb).norm()
            );
        }
    }
    println!("largest separation of the two estimates: {:.2e} m at t = {:.1} s", worst.1, worst.0);
}
