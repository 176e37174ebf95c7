//! MLP kernels at the generator's shape [6, 64, 64, 64, 6] (3 target + 3 noise in, 3 (cos, sin)
//! pairs out), f32. Goals (issue 4): batch-1 forward ≤ 1 µs; batch inference ≥ 5 M rows/s.
//! `nn_train/panda-pose/*`: the shapes of one minibatch of `configs/panda-pose.toml` (batch
//! 64 × 8 codes = 512 generator rows [27, 128, 128, 128, 14]; the discriminator
//! [23, 128, 128, 128, 1] on 64 rows), on the default thread pool: what the training step's
//! network work costs, and how much of it the two cores share; `panda-pose/expert/*` one
//! expert's 64 rows of the fine-tuning phase.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use ganpso_rs::nn::{Activation, Adam, Cache, Float, Grads, Init, Mlp};
use ganpso_rs::rng::{stream, uniform};
use std::hint::black_box;

const SIZES: [usize; 5] = [6, 64, 64, 64, 6];

/// `rows × cols` values uniform in [-1, 1].
fn inputs(rows: usize, cols: usize, seed: u64) -> Vec<Float> {
    let mut r = stream(seed, 0, 0);
    (0..rows * cols).map(|_| uniform(&mut r, -1.0, 1.0) as Float).collect()
}

/// One minibatch's network work: zeroed gradients, forward with cache, backward.
fn forward_backward(net: &Mlp<Float>, x: &[Float], grad_out: &[Float], cache: &mut Cache, grads: &mut Grads) {
    grads.zero();
    net.forward(black_box(x), x.len() / net.input_dim(), cache);
    net.backward(cache, grad_out, grads, None);
}

fn bench(c: &mut Criterion) {
    eprintln!(
        "network kernel: {} ({}=1 keeps AVX2)",
        if ganpso_rs::nn::uses_avx512() {
            "AVX-512 for the large products, AVX2 below"
        } else {
            "AVX2 or portable"
        },
        ganpso_rs::nn::NO_AVX512_ENV
    );
    let act = Activation::LeakyRelu(0.1);
    let mlp: Mlp<Float> =
        Mlp::new(&SIZES, act, Activation::Identity, Init::He, &mut stream(1, 0, 0)).unwrap();
    let x1 = inputs(1, SIZES[0], 2);
    let mut ws = mlp.workspace1();
    c.bench_function("nn/generator/forward_one", |b| {
        b.iter(|| black_box(mlp.forward_one(black_box(&x1), &mut ws)[0]))
    });

    let n = 10_000;
    let xs = inputs(n, SIZES[0], 3);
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
    let xb = inputs(m, SIZES[0], 4);
    let grad_out: Vec<Float> = inputs(m, SIZES[0], 5).iter().map(|v| v * 0.01).collect();
    let mut cache = Cache::new();
    let mut grads = mlp.zero_grads();
    let mut g = c.benchmark_group("nn_train");
    g.throughput(Throughput::Elements(m as u64));
    g.bench_function("generator/forward_backward/64", |b| {
        b.iter(|| {
            forward_backward(&mlp, &xb, &grad_out, &mut cache, &mut grads);
            black_box(grads.as_slice()[0])
        })
    });
    let mut net = mlp.clone();
    let mut adam = Adam::new(1e-4);
    g.bench_function("generator/forward_backward_adam/64", |b| {
        b.iter(|| {
            forward_backward(&net, &xb, &grad_out, &mut cache, &mut grads);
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
    let (mg, md) = (512, 64);
    let (xg, dg_out) = (inputs(mg, 27, 8), inputs(mg, 14, 9));
    let (xd, dd_out) = (inputs(md, 23, 10), inputs(md, 1, 11));
    let mut gg = gen.zero_grads();
    let mut dgr = dis.zero_grads();
    let (mut gcache, mut dcache) = (Cache::new(), Cache::new());
    g.throughput(Throughput::Elements(mg as u64));
    g.bench_function("panda-pose/generator/forward_backward/512", |b| {
        b.iter(|| {
            // On a pool thread, as the training epoch runs (`gan::train`).
            rayon::scope(|_| forward_backward(&gen, &xg, &dg_out, &mut gcache, &mut gg));
            black_box(gg.as_slice()[0])
        })
    });
    // One expert's share in the fine-tuning phase: the same network on its code's 64 rows
    // (the eight experts of a step run these side by side). Per row, the weights' transposed
    // copy in the backward pass weighs eight times what it does on 512 rows.
    let (xe, de_out) = (&xg[..64 * 27], &dg_out[..64 * 14]);
    g.throughput(Throughput::Elements(64));
    g.bench_function("panda-pose/expert/forward_backward/64", |b| {
        b.iter(|| {
            rayon::scope(|_| forward_backward(&gen, xe, de_out, &mut gcache, &mut gg));
            black_box(gg.as_slice()[0])
        })
    });
    g.throughput(Throughput::Elements(md as u64));
    g.bench_function("panda-pose/discriminator/forward_backward/64", |b| {
        b.iter(|| {
            rayon::scope(|_| forward_backward(&dis, &xd, &dd_out, &mut dcache, &mut dgr));
            black_box(dgr.as_slice()[0])
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
