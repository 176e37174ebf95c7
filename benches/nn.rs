//! MLP kernels at the generator's shape [6, 64, 64, 64, 6] (3 target + 3 noise in, 3 (cos, sin)
//! pairs out), f32. Goals (issue 4): batch-1 forward ≤ 1 µs; batch inference ≥ 5 M rows/s.
//! `nn_train/panda-pose/*`: the shapes of one minibatch of `configs/panda-pose.toml` (batch
//! 64 × 8 codes = 512 generator rows [27, 128, 128, 128, 14]; the discriminator
//! [23, 128, 128, 128, 1] on 64 rows), on the default thread pool: what the training step's
//! network work costs, and how much of it the two cores share.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ganpso_rs::nn::{Activation, Adam, Cache, Float, Init, Mlp};
use ganpso_rs::rng::{stream, uniform};
use std::hint::black_box;

const SIZES: [usize; 5] = [6, 64, 64, 64, 6];

fn inputs(n: usize, seed: u64) -> Vec<Float> {
    let mut r = stream(seed, 0, 0);
    (0..n * SIZES[0]).map(|_| uniform(&mut r, -1.0, 1.0) as Float).collect()
}

fn bench(c: &mut Criterion) {
    let act = Activation::LeakyRelu(0.1);
    let mlp: Mlp<Float> =
        Mlp::new(&SIZES, act, Activation::Identity, Init::He, &mut stream(1, 0, 0)).unwrap();
    let x1 = inputs(1, 2);
    let mut ws = mlp.workspace1();
    c.bench_function("nn/generator/forward_one", |b| {
        b.iter(|| black_box(mlp.forward_one(black_box(&x1), &mut ws)[0]))
    });

    let n = 10_000;
    let xs = inputs(n, 3);
    let mut out = vec![0.0 as Float; n * SIZES[4]];
    let mut g = c.benchmark_group("nn_batch");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("generator/predict_batch/10k", |b| {
        b.iter(|| {
            mlp.predict_batch(black_box(&xs), n, &mut out);
            black_box(out[0])
        })
    });
    g.finish();

    // One training-sized minibatch: forward with cache, backward to parameter gradients,
    // then the same plus an Adam step (what one generator update costs, without the GAN).
    let m = 64;
    let xb = inputs(m, 4);
    let grad_out: Vec<Float> = inputs(m, 5).iter().map(|v| v * 0.01).collect();
    let mut cache = Cache::new();
    let mut grads = mlp.zero_grads();
    let mut g = c.benchmark_group("nn_train");
    g.throughput(Throughput::Elements(m as u64));
    g.bench_function("generator/forward_backward/64", |b| {
        b.iter(|| {
            grads.zero();
            mlp.forward(black_box(&xb), m, &mut cache);
            mlp.backward(&cache, &grad_out, &mut grads, None);
            black_box(grads.as_slice()[0])
        })
    });
    let mut net = mlp.clone();
    let mut adam = Adam::new(1e-4);
    g.bench_function("generator/forward_backward_adam/64", |b| {
        b.iter(|| {
            grads.zero();
            net.forward(black_box(&xb), m, &mut cache);
            net.backward(&cache, &grad_out, &mut grads, None);
            adam.step(&mut net, &grads);
            black_box(net.params()[0])
        })
    });
    // The Panda pose recipe's shapes (see the module docs).
    let gen: Mlp<Float> =
        Mlp::new(&[27, 128, 128, 128, 14], act, Activation::Identity, Init::He, &mut stream(6, 0, 0))
            .unwrap();
    let dis: Mlp<Float> =
        Mlp::new(&[23, 128, 128, 128, 1], act, Activation::Identity, Init::He, &mut stream(7, 0, 0)).unwrap();
    let wide = |rows: usize, cols: usize, seed: u64| -> Vec<Float> {
        let mut r = stream(seed, 0, 0);
        (0..rows * cols).map(|_| uniform(&mut r, -1.0, 1.0) as Float).collect()
    };
    let (mg, md) = (512, 64);
    let (xg, dg_out) = (wide(mg, 27, 8), wide(mg, 14, 9));
    let (xd, dd_out) = (wide(md, 23, 10), wide(md, 1, 11));
    let mut gg = gen.zero_grads();
    let mut dgr = dis.zero_grads();
    let (mut gcache, mut dcache) = (Cache::new(), Cache::new());
    g.throughput(Throughput::Elements(mg as u64));
    g.bench_function("panda-pose/generator/forward_backward/512", |b| {
        b.iter(|| {
            // On a pool thread, as the training epoch runs (`gan::train`).
            rayon::scope(|_| {
                gg.zero();
                gen.forward(black_box(&xg), mg, &mut gcache);
                gen.backward(&gcache, &dg_out, &mut gg, None);
            });
            black_box(gg.as_slice()[0])
        })
    });
    g.throughput(Throughput::Elements(md as u64));
    g.bench_function("panda-pose/discriminator/forward_backward/64", |b| {
        b.iter(|| {
            rayon::scope(|_| {
                dgr.zero();
                dis.forward(black_box(&xd), md, &mut dcache);
                dis.backward(&dcache, &dd_out, &mut dgr, None);
            });
            black_box(dgr.as_slice()[0])
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
