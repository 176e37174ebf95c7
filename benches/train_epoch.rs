//! One training epoch: 7 200 paper-arm samples (all used for training, `val_fraction = 0`),
//! batch 64 → 113 minibatches, 3 hidden layers of 64. Recipes: the paper's
//! (`TrainConfig::paper`: noise-only generator, no FK term) and this project's default (mode
//! codes with winner-takes-all and the FK term, which evaluates one generator row per code),
//! each as plain GAN and GAN-PSO. Goal (issue 7): the paper's plain GAN ≤ 0.03 s per epoch.
//!
//! Each iteration runs exactly one epoch with `train_from`, from a clone of a prepared
//! model and optimiser state (cloning is outside the timing). The epoch includes the
//! per-epoch validation pass of the raw generator. GAN-PSO's cost depends on how well the
//! generator already does (the refinement stops early on good samples), so the default
//! GAN-PSO recipe is measured on a fresh model (epoch 1) and after 20 epochs (epoch 21).
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use ganpso_rs::dataset::Dataset;
use ganpso_rs::gan::{train_from, IkModel, Mode, TrainConfig, TrainState};
use ganpso_rs::preset;
use std::hint::black_box;

fn prepared(data: &Dataset, base: TrainConfig, warm_epochs: usize) -> (IkModel, TrainState) {
    let arm = preset("paper-arm").unwrap();
    let cfg = TrainConfig { val_fraction: 0.0, ..base };
    let mut model = IkModel::new(&arm, &cfg).unwrap();
    let mut state = TrainState::new(&cfg);
    if warm_epochs > 0 {
        train_from(&mut model, &mut state, data, warm_epochs, &mut |_| true).unwrap();
    }
    (model, state)
}

fn bench(c: &mut Criterion) {
    let arm = preset("paper-arm").unwrap();
    let data = Dataset::generate(&arm, 7200, 0, true).unwrap();
    let mut g = c.benchmark_group("train_epoch");
    g.sample_size(10);
    g.throughput(Throughput::Elements(data.len() as u64));
    let cases = [
        ("paper/gan/7200", TrainConfig::paper(Mode::Gan), 0),
        ("paper/gan-pso/7200/epoch1", TrainConfig::paper(Mode::GanPso), 0),
        ("default/gan/7200", TrainConfig { mode: Mode::Gan, ..TrainConfig::default() }, 0),
        ("default/gan-pso/7200/epoch1", TrainConfig::default(), 0),
        ("default/gan-pso/7200/epoch21", TrainConfig::default(), 20),
    ];
    for (name, cfg, warm) in cases {
        let (model, state) = prepared(&data, cfg, warm);
        g.bench_function(name, |b| {
            b.iter_batched(
                || (model.clone(), state.clone()),
                |(mut m, mut s)| {
                    let until = s.epoch + 1;
                    train_from(&mut m, &mut s, &data, until, &mut |_| true).unwrap();
                    black_box(m.history.g_loss.len())
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
