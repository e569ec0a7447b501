fn main() {
    let s = sim::scenario::baseline();
    let seed: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(8);
    let drop = std::env::args().nth(2).is_some();
    let r = tools::run::run_dispersed(&s, seed, 0, &mut |f| {
        let t = f.time.as_secs_f64();
        if drop && (3780.0..3840.0).contains(&t) {
            f.trn_body_m.present = false;
        }
    })
    .unwrap();
    for f in r.frames.iter().step_by(250).filter(|f| f.t_s > 3300.0) {
        let up = f.r_true.normalize();
        let alt_err = (f.r_est - f.r_true).dot(&up);
        let sig = (f.pos_vel_var[0] + f.pos_vel_var[1] + f.pos_vel_var[2]).sqrt();
        println!(
            "{:8.1} {:?} alt {:9.1} alt_err {:8.2} pos_err {:8.2} sig_pos {:8.2}",
            f.t_s,
            f.phase,
            f.r_true.norm() - 1737400.0,
            alt_err,
            (f.r_est - f.r_true).norm(),
            sig
        );
    }
    println!("{}", tools::report::run_text(&r.summary));
}
