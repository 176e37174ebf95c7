//! Scratch experiment: train on paper-arm and print per-epoch figures.
use ganpso_rs::dataset::Dataset;
use ganpso_rs::gan::{train, Mode, TrainConfig};
use ganpso_rs::robot::preset;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let epochs: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(50);
    let mode: Mode = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(Mode::Gan);
    let base = TrainConfig::default();
    let fk: f64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(base.fk_weight);
    let codes: usize = args.get(4).map(|s| s.parse().unwrap()).unwrap_or(base.codes);
    let wta: f64 =
        args.get(5).map(|s| s.parse().unwrap()).unwrap_or(if codes == 0 { 0.0 } else { base.wta_weight });
    let robot = preset("paper-arm").unwrap();
    let ds = Dataset::generate(&robot, 7200, 0, true).unwrap();
    let pull: f64 = args.get(6).map(|s| s.parse().unwrap()).unwrap_or(base.pull_weight);
    let frac: f64 = args.get(7).map(|s| s.parse().unwrap()).unwrap_or(base.refine_fraction);
    let cfg = TrainConfig {
        epochs,
        mode,
        fk_weight: fk,
        codes,
        wta_weight: wta,
        pull_weight: pull,
        refine_fraction: frac,
        ..TrainConfig::default()
    };
    let t = std::time::Instant::now();
    let model = train(&robot, &ds, &cfg, &mut |r| {
        if r.epoch % (epochs / 10).max(1) == 0 || r.epoch <= 3 {
            println!(
                "epoch {:5} d {:.4} g {:.4} val {:.3} mm  t {:.2}s",
                r.epoch,
                r.d_loss,
                r.g_loss,
                r.val_error * 1e3,
                r.elapsed
            );
        }
        true
    })
    .unwrap();
    let h = &model.history;
    let test = Dataset::generate(&robot, 1000, 999, true).unwrap();
    for (k, refine) in [
        (8usize, ganpso_rs::solver::Refine::Pso),
        (8, ganpso_rs::solver::Refine::None),
        (1, ganpso_rs::solver::Refine::Pso),
    ] {
        let sc = ganpso_rs::solver::SolveConfig { n_solutions: k, refine, ..Default::default() };
        let t1 = std::time::Instant::now();
        let sol = ganpso_rs::solver::solve(&model, &test.x, &sc).unwrap();
        let dt = t1.elapsed().as_secs_f64();
        let errs: Vec<f64> = sol.error.iter().zip(&sol.valid).filter(|(_, v)| **v).map(|(e, _)| *e).collect();
        let st = ganpso_rs::metrics::error_stats(&errs);
        let cov = ganpso_rs::metrics::branch_coverage(&robot, &test.x, &sol.q, 0.1, 1e-3).unwrap();
        let reach = sol.reachable.iter().filter(|r| **r).count();
        let colliding_unflagged = sol
            .q
            .chunks_exact(3)
            .zip(&sol.collision)
            .filter(|(q, c)| !q[0].is_nan() && !**c && robot.in_collision(q))
            .count();
        println!("solve k={k} {:?}: {:.1} us/target, reachable {reach}/1000, valid {}, grmse {:.3e} %, max {:.3e} mm, coverage {cov:.4}, unflagged collisions {colliding_unflagged}, evals {}",
            refine, dt / 1000.0 * 1e6, errs.len(), 100.0 * st.rmse / robot.reach(), st.max * 1e3, sol.evaluations);
    }
    println!(
        "total {:.2}s, per epoch {:.4}s, refined err {:?}",
        t.elapsed().as_secs_f64(),
        t.elapsed().as_secs_f64() / epochs as f64,
        h.refined_error.last()
    );
}

#[allow(dead_code)]
fn unused() {}
