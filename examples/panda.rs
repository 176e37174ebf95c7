//! Scratch: training on the redundant panda arm.
use ganpso_rs::dataset::Dataset;
use ganpso_rs::gan::{raw_errors, train, Mode, TrainConfig};
use ganpso_rs::robot::preset;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let epochs: usize = a[1].parse().unwrap();
    let codes: usize = a[2].parse().unwrap();
    let fk: f64 = a[3].parse().unwrap();
    let wta: f64 = a[4].parse().unwrap();
    let panda = preset("panda").unwrap();
    let ds = Dataset::generate(&panda, 3000, 2, true).unwrap();
    let cfg =
        TrainConfig { epochs, mode: Mode::Gan, fk_weight: fk, codes, wta_weight: wta, ..Default::default() };
    let m = train(&panda, &ds, &cfg, &mut |_| true).unwrap();
    let e = raw_errors(&m, &ds.x[..600], 3).unwrap();
    println!("codes {codes} fk {fk} wta {wta}: {:.1} mm", e.iter().sum::<f64>() / e.len() as f64 * 1e3);
}
