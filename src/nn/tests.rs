//! Tests of the nn module.

use super::kernel::{Act, MatMul, Path, Start, SPLIT_MIN_MACS};
use super::*;
use crate::error::Error;
use crate::rng::{stream, uniform, Rng};

fn rand_vec(rng: &mut Rng, len: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..len).map(|_| uniform(rng, lo, hi)).collect()
}

fn to_t<T: Scalar>(v: &[f64]) -> Vec<T> {
    v.iter().map(|&x| T::from_f64(x)).collect()
}

/// Random A (`a_len` values), B (k × ldb), bias (n) and C (m × ldc), drawn in that order.
fn operands(rng: &mut Rng, [m, k, n]: [usize; 3], a_len: usize, ldb: usize, ldc: usize) -> [Vec<f64>; 4] {
    let mut draw = |len: usize| rand_vec(rng, len, -1.0, 1.0);
    [draw(a_len), draw(k * ldb), draw(n), draw(m * ldc)]
}

/// The operands of test product number `case` (m × k × n): A transposed in place on even
/// cases (its row stride 1) or row-major with `pad` spare columns, B and C with 0-2 and 0-1
/// spare columns; the f64 values of [`operands`] and their f32 copies.
struct CaseOperands {
    rsa: usize,
    csa: usize,
    ldb: usize,
    ldc: usize,
    f64s: [Vec<f64>; 4],
    f32s: [Vec<f32>; 4],
}

fn case_operands(rng: &mut Rng, case: usize, [m, k, n]: [usize; 3], pad: usize) -> CaseOperands {
    let (rsa, csa) = if case.is_multiple_of(2) { (1, m + 1) } else { (k + pad, 1) };
    let (ldb, ldc) = (n + case % 3, n + case % 2);
    let f64s = operands(rng, [m, k, n], m * rsa + k * csa, ldb, ldc);
    let f32s = [0, 1, 2, 3].map(|i| to_t::<f32>(&f64s[i]));
    CaseOperands { rsa, csa, ldb, ldc, f64s, f32s }
}

/// `g` in f32 over the given f32 copies of its A, B and bias.
fn product_f32<'a>(g: &MatMul<'_, f64>, a: &'a [f32], b: &'a [f32], bias: &'a [f32]) -> MatMul<'a, f32> {
    MatMul {
        m: g.m,
        k: g.k,
        n: g.n,
        a,
        rsa: g.rsa,
        csa: g.csa,
        b,
        ldb: g.ldb,
        start: match g.start {
            Start::Zero => Start::Zero,
            Start::Bias(_) => Start::Bias(bias),
            Start::Accumulate => Start::Accumulate,
        },
        act: match g.act {
            Act::Identity => Act::Identity,
            Act::Leaky(s) => Act::Leaky(s as f32),
            Act::Tanh => Act::Tanh,
        },
    }
}

fn bits<T: Scalar>(v: &[T]) -> Vec<u64> {
    // f32 → f64 is exact and injective, so this compares bit patterns of either type.
    v.iter().map(|x| x.to_f64().to_bits()).collect()
}

fn net<T: Scalar>(sizes: &[usize], hidden: Activation, output: Activation, seed: u64) -> Mlp<T> {
    Mlp::new(sizes, hidden, output, Init::He, &mut stream(seed, 0, 0)).unwrap()
}

/// Reference forward in f64 from the checkpoint tensors (W as [out][in]).
fn naive_forward<T: Scalar>(mlp: &Mlp<T>, x: &[f64], n: usize) -> Vec<f64> {
    let t = mlp.tensors();
    let mut cur = x.to_vec();
    let nl = mlp.num_layers();
    for l in 0..nl {
        let (din, dout) = (mlp.sizes()[l], mlp.sizes()[l + 1]);
        let w = &t[2 * l].2;
        let b = &t[2 * l + 1].2;
        let act = if l + 1 == nl { mlp.output_activation() } else { mlp.hidden_activation() };
        let mut next = vec![0.0; n * dout];
        for r in 0..n {
            for o in 0..dout {
                let mut s = b[o].to_f64();
                for i in 0..din {
                    s += w[o * din + i].to_f64() * cur[r * din + i];
                }
                next[r * dout + o] = match act {
                    Activation::LeakyRelu(a) if s < 0.0 => a * s,
                    Activation::Tanh => s.tanh(),
                    _ => s,
                };
            }
        }
        cur = next;
    }
    cur
}

#[test]
fn new_rejects_bad_architectures() {
    let mut rng = stream(1, 0, 0);
    let lr = Activation::LeakyRelu(0.2);
    for sizes in [&[][..], &[3], &[3, 0, 2], &[0, 4]] {
        let e = Mlp::<f32>::new(sizes, lr, Activation::Identity, Init::He, &mut rng).unwrap_err();
        assert!(matches!(e, Error::InvalidValue { .. }), "{sizes:?}: {e}");
    }
    for slope in [-0.1, f64::NAN] {
        let e = Mlp::<f32>::new(
            &[2, 3, 1],
            Activation::LeakyRelu(slope),
            Activation::Identity,
            Init::He,
            &mut rng,
        )
        .unwrap_err();
        assert!(e.to_string().contains("slope"), "{e}");
    }
    let m = Mlp::<f32>::new(&[6, 64, 64, 64, 6], lr, Activation::Tanh, Init::Xavier, &mut rng).unwrap();
    assert_eq!(m.input_dim(), 6);
    assert_eq!(m.output_dim(), 6);
    assert_eq!(m.sizes(), &[6, 64, 64, 64, 6]);
    assert_eq!(m.num_layers(), 4);
    assert_eq!(m.num_params(), 6 * 64 + 64 + 2 * (64 * 64 + 64) + 64 * 6 + 6);
}

#[test]
fn same_seed_same_weights() {
    for init in [Init::He, Init::Xavier] {
        let mk = |seed| {
            Mlp::<f32>::new(
                &[6, 64, 32, 6],
                Activation::LeakyRelu(0.2),
                Activation::Tanh,
                init,
                &mut stream(seed, 3, 4),
            )
            .unwrap()
        };
        let (a, b, c) = (mk(9), mk(9), mk(10));
        assert_eq!(bits(a.params()), bits(b.params()));
        assert_ne!(bits(a.params()), bits(c.params()));
        // Biases start at zero, weights do not.
        let t = a.tensors();
        assert!(t[1].2.iter().all(|&v| v == 0.0));
        assert!(t[0].2.iter().filter(|&&v| v != 0.0).count() > 300);
    }
    // The f32 and f64 draws of one seed agree to f32 rounding.
    let a: Mlp<f32> = net(&[4, 9, 2], Activation::Tanh, Activation::Identity, 5);
    let b: Mlp<f64> = net(&[4, 9, 2], Activation::Tanh, Activation::Identity, 5);
    assert_eq!(bits(a.params()), bits(b.cast::<f32>().params()));
}

#[test]
fn init_scales() {
    let m: Mlp<f64> = net(&[200, 300, 1], Activation::Tanh, Activation::Identity, 2);
    let w = &m.tensors()[0].2;
    let var = w.iter().map(|v| v * v).sum::<f64>() / w.len() as f64;
    assert!((var / (2.0 / 200.0) - 1.0).abs() < 0.05, "He var {var}");
    let m = Mlp::<f64>::new(
        &[200, 300, 1],
        Activation::Tanh,
        Activation::Identity,
        Init::Xavier,
        &mut stream(2, 0, 0),
    )
    .unwrap();
    let w = &m.tensors()[0].2;
    let a = (6.0f64 / 500.0).sqrt();
    assert!(w.iter().all(|v| v.abs() <= a));
    let var = w.iter().map(|v| v * v).sum::<f64>() / w.len() as f64;
    assert!((var / (a * a / 3.0) - 1.0).abs() < 0.05, "Xavier var {var}");
}

#[test]
fn forward_matches_naive_reference() {
    let shapes: [&[usize]; 5] =
        [&[5, 7, 6, 3], &[3, 70, 33, 1], &[1, 1], &[9, 64, 64, 64, 1], &[17, 129, 15]];
    let acts = [
        (Activation::LeakyRelu(0.1), Activation::Tanh),
        (Activation::Tanh, Activation::Identity),
        (Activation::Identity, Activation::LeakyRelu(0.0)),
    ];
    let mut rng = stream(11, 0, 0);
    let mut cache64 = Cache::new();
    let mut cache32 = Cache::new();
    for (si, sizes) in shapes.iter().enumerate() {
        for (ai, &(h, o)) in acts.iter().enumerate() {
            let m64: Mlp<f64> = net(sizes, h, o, (si * 10 + ai) as u64);
            let m32 = m64.cast::<f32>();
            for n in [1, 3, 4, 5, 9] {
                let x = rand_vec(&mut rng, n * sizes[0], -1.0, 1.0);
                let want = naive_forward(&m64, &x, n);
                let got = m64.forward(&x, n, &mut cache64);
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() <= 1e-12 * (1.0 + w.abs()), "{sizes:?} n={n}");
                }
                let want32 = naive_forward(&m32, &x, n);
                let got = m32.forward(&to_t::<f32>(&x), n, &mut cache32);
                for (g, w) in got.iter().zip(&want32) {
                    assert!((*g as f64 - w).abs() <= 1e-4 * (1.0 + w.abs()), "{sizes:?}");
                }
            }
        }
    }
}

fn naive_matmul(g: &MatMul<f64>, c: &[f64], ldc: usize) -> Vec<f64> {
    let mut out = c.to_vec();
    for i in 0..g.m {
        for j in 0..g.n {
            let mut s = match g.start {
                Start::Zero => 0.0,
                Start::Bias(b) => b[j],
                Start::Accumulate => c[i * ldc + j],
            };
            for p in 0..g.k {
                s += g.a[i * g.rsa + p * g.csa] * g.b[p * g.ldb + j];
            }
            out[i * ldc + j] = match g.act {
                Act::Leaky(a) if s < 0.0 => a * s,
                Act::Tanh => s.tanh(),
                _ => s,
            };
        }
    }
    out
}

#[test]
fn kernel_paths_agree_with_naive() {
    let mut rng = stream(12, 0, 0);
    let dims = [1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 33, 63, 64, 65, 100];
    let mut case = 0;
    for &m in &dims {
        for &n in &dims {
            let k = dims[case % dims.len()];
            case += 1;
            let transposed = case % 2 == 0;
            let (rsa, csa) = if transposed { (1, k + 1) } else { (k + 2, 1) };
            let (ldb, ldc) = (n + case % 3, n + case % 2);
            let [a, b, bias, c0] = operands(&mut rng, [m, k, n], m * rsa + k * csa, ldb, ldc);
            let starts = [Start::Zero, Start::Bias(&bias), Start::Accumulate];
            let acts = [Act::Identity, Act::Leaky(0.3), Act::Tanh];
            let g = MatMul {
                m,
                k,
                n,
                a: &a,
                rsa,
                csa,
                b: &b,
                ldb,
                start: starts[case % 3],
                act: acts[(case / 3) % 3],
            };
            let want = naive_matmul(&g, &c0, ldc);
            for path in [Path::Auto, Path::Avx2, Path::Avx512, Path::Portable, Path::Gemm] {
                let mut c = c0.clone();
                g.run_with(path, &mut c, ldc);
                for (idx, (x, y)) in c.iter().zip(&want).enumerate() {
                    assert!((x - y).abs() <= 1e-12, "{path:?} m={m} k={k} n={n} idx={idx}: {x} vs {y}");
                }
            }
            // f32 through the same paths.
            let (a32, b32, bias32) = (to_t::<f32>(&a), to_t::<f32>(&b), to_t::<f32>(&bias));
            let g32 = product_f32(&g, &a32, &b32, &bias32);
            for path in [Path::Auto, Path::Avx2, Path::Avx512, Path::Portable, Path::Gemm] {
                let mut c = to_t::<f32>(&c0);
                g32.run_with(path, &mut c, ldc);
                for (x, y) in c.iter().zip(&want) {
                    assert!((*x as f64 - y).abs() <= 1e-4 * (1.0 + k as f64).sqrt());
                }
            }
        }
    }
}

/// A product split over threads (by rows, or by columns at multiples of 8 with the narrow
/// tail last) equals the unsplit product bit for bit, for every start and activation, in f32
/// and f64, on 2..5 threads' worth of parts.
#[test]
fn split_products_are_bit_identical_to_one_thread() {
    // (m, k, n): column splits (m < 32 rows; n with and without a narrow tail), row splits
    // (the narrow output layer's products of the Panda recipe), and a tall-narrow product
    // that splits by rows only.
    let shapes = [
        (27, 512, 128),
        (27, 512, 126),
        (5, 1100, 200),
        (512, 128, 14),
        (128, 512, 14),
        (512, 14, 128),
        (40, 1000, 9),
        (31, 2000, 71),
    ];
    let mut rng = stream(13, 0, 0);
    for (case, &(m, k, n)) in shapes.iter().enumerate() {
        assert!(m * k * n >= SPLIT_MIN_MACS, "{m}x{k}x{n} would not be split");
        let CaseOperands { rsa, csa, ldb, ldc, f64s: [a, b, bias, c0], f32s: [a32, b32, bias32, c32] } =
            case_operands(&mut rng, case, [m, k, n], 3);
        for (si, act) in [Act::Identity, Act::Leaky(0.3), Act::Tanh].into_iter().enumerate() {
            let start = [Start::Zero, Start::Bias(&bias), Start::Accumulate][(si + case) % 3];
            let g = MatMul { m, k, n, a: &a, rsa, csa, b: &b, ldb, start, act };
            let g32 = product_f32(&g, &a32, &b32, &bias32);
            let run64 = |t: usize| {
                let mut c = c0.clone();
                g.run_parts(Path::Auto, &mut c, ldc, t);
                c
            };
            let run32 = |t: usize| {
                let mut c = c32.clone();
                g32.run_parts(Path::Auto, &mut c, ldc, t);
                c
            };
            let (one64, one32) = (run64(1), run32(1));
            let want = naive_matmul(&g, &c0, ldc);
            for (x, y) in one64.iter().zip(&want) {
                assert!((x - y).abs() <= 1e-11, "{m}x{k}x{n}: {x} vs {y}");
            }
            for t in 2..=5 {
                assert_eq!(bits(&one64), bits(&run64(t)), "f64 {m}x{k}x{n} {t} threads");
                assert_eq!(bits(&one32), bits(&run32(t)), "f32 {m}x{k}x{n} {t} threads");
            }
        }
    }
}

/// The AVX-512 kernel (what `Path::Auto` runs for large products where the CPU has it),
/// forced at every size here, gives the AVX2 kernel's bits for every shape class: row blocks
/// of 4 and single rows, column blocks of 128 (single rows), 64, 32, 16 and 8 and the narrow
/// tail, every start and activation, f32 and f64. (Where the CPU lacks AVX-512 both paths are
/// the AVX2 kernel and the test says so.)
#[test]
fn avx512_kernel_gives_the_avx2_bits() {
    if !super::kernel::uses_avx512() {
        eprintln!("no AVX-512 here: both paths are the AVX2 kernel");
    }
    let dims = [1, 3, 4, 7, 8, 9, 13, 16, 17, 24, 31, 33, 56, 64, 65, 100, 120, 128, 131, 200];
    let mut rng = stream(14, 0, 0);
    let mut case = 0;
    for &m in &dims {
        for &n in &dims {
            let k = dims[(case * 7) % dims.len()];
            case += 1;
            let CaseOperands { rsa, csa, ldb, ldc, f64s: [a, b, bias, c0], f32s: [a32, b32, bias32, c32] } =
                case_operands(&mut rng, case, [m, k, n], 1);
            let start = [Start::Zero, Start::Bias(&bias), Start::Accumulate][case % 3];
            let act = [Act::Identity, Act::Leaky(0.1), Act::Tanh][(case / 3) % 3];
            let g = MatMul { m, k, n, a: &a, rsa, csa, b: &b, ldb, start, act };
            let g32 = product_f32(&g, &a32, &b32, &bias32);
            let (mut wide64, mut avx64) = (c0.clone(), c0.clone());
            g.run_parts(Path::Avx512, &mut wide64, ldc, 1);
            g.run_parts(Path::Avx2, &mut avx64, ldc, 1);
            assert_eq!(bits(&wide64), bits(&avx64), "f64 {m}x{k}x{n}");
            let (mut wide32, mut avx32) = (c32.clone(), c32.clone());
            g32.run_parts(Path::Avx512, &mut wide32, ldc, 1);
            g32.run_parts(Path::Avx2, &mut avx32, ldc, 1);
            assert_eq!(bits(&wide32), bits(&avx32), "f32 {m}x{k}x{n}");
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum LossKind {
    Weighted,
    Bce,
    Mse,
}

/// Central-difference check of every parameter and every input element.
///
/// LeakyReLU kink: the batch is redrawn until every hidden pre-activation is at least 1e-3
/// from 0, far more than a step of h can move it, and every perturbed evaluation asserts the
/// hidden sign pattern is unchanged, so no difference straddles the kink.
/// Relative error is |a - f| / max(|a|, |f|, 1e-4) (the floor absorbs O(1e-11) rounding on
/// gradients that are themselves ~0).
fn gradcheck(sizes: &[usize], hidden: Activation, output: Activation, kind: LossKind, seed: u64) {
    let mut mlp: Mlp<f64> = net(sizes, hidden, output, seed);
    // Non-zero biases so the bias path matters.
    let mut rng = stream(seed, 1, 0);
    let mut p = mlp.params_flat();
    for v in p.iter_mut() {
        *v += uniform(&mut rng, -0.2, 0.2);
    }
    mlp.set_params_flat(&p).unwrap();
    let (din, dout, n) = (mlp.input_dim(), mlp.output_dim(), 4);
    let slope = match hidden {
        Activation::LeakyRelu(s) => Some(s),
        _ => None,
    };
    let mut cache = Cache::new();
    let mut x = Vec::new();
    let mut found = false;
    for attempt in 0..100 {
        x = rand_vec(&mut stream(seed, 2, attempt), n * din, -1.0, 1.0);
        mlp.forward(&x, n, &mut cache);
        let clear = match slope {
            None => true,
            Some(s) => (1..mlp.num_layers()).all(|l| {
                cache.acts_for_test(l).iter().all(|&y| {
                    let z = if y > 0.0 { y } else { y / s };
                    z.abs() > 1e-3
                })
            }),
        };
        if clear {
            found = true;
            break;
        }
    }
    assert!(found, "no kink-free batch found");
    let weights = rand_vec(&mut rng, n * dout, -1.0, 1.0);
    let targets: Vec<f64> = match kind {
        LossKind::Bce => (0..n * dout).map(|i| (i % 2) as f64 * 0.9).collect(),
        _ => rand_vec(&mut rng, n * dout, -0.8, 0.8),
    };
    let loss = |out: &[f64], grad: &mut [f64]| -> f64 {
        match kind {
            LossKind::Weighted => {
                grad.copy_from_slice(&weights);
                out.iter().zip(&weights).map(|(o, w)| o * w).sum()
            }
            LossKind::Bce => bce_with_logits(out, &targets, grad),
            LossKind::Mse => mse(out, &targets, grad),
        }
    };
    // Loss, plus the sign pattern of the hidden outputs (= of the pre-activations).
    let signs = |m: &Mlp<f64>, c: &Cache<f64>| -> Vec<bool> {
        (1..m.num_layers()).flat_map(|l| c.acts_for_test(l).iter().map(|&y| y > 0.0)).collect()
    };
    let base_signs = signs(&mlp, &cache);
    let f = |m: &Mlp<f64>, x: &[f64]| -> f64 {
        let mut c = Cache::new();
        let out = m.forward(x, n, &mut c).to_vec();
        assert!(signs(m, &c) == base_signs, "a finite-difference step crossed a kink");
        loss(&out, &mut vec![0.0; n * dout])
    };

    let mut grad_out = vec![0.0; n * dout];
    let out = mlp.forward(&x, n, &mut cache).to_vec();
    loss(&out, &mut grad_out);
    let mut grads = mlp.zero_grads();
    let mut gx = vec![f64::NAN; n * din];
    mlp.backward(&cache, &grad_out, &mut grads, Some(&mut gx));

    let h = 2e-5;
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs()).max(1e-4);
    let mut worst: f64 = 0.0;
    let p0 = mlp.params_flat();
    for i in 0..p0.len() {
        let mut p = p0.clone();
        p[i] = p0[i] + h;
        mlp.set_params_flat(&p).unwrap();
        let fp = f(&mlp, &x);
        p[i] = p0[i] - h;
        mlp.set_params_flat(&p).unwrap();
        let fm = f(&mlp, &x);
        let num = (fp - fm) / (2.0 * h);
        let e = rel(grads.as_slice()[i], num);
        worst = worst.max(e);
        assert!(e <= 1e-6, "{kind:?} param {i}: {} vs {num} (rel {e})", grads.as_slice()[i]);
    }
    mlp.set_params_flat(&p0).unwrap();
    for i in 0..x.len() {
        let mut xp = x.clone();
        xp[i] = x[i] + h;
        let fp = f(&mlp, &xp);
        xp[i] = x[i] - h;
        let fm = f(&mlp, &xp);
        let num = (fp - fm) / (2.0 * h);
        let e = rel(gx[i], num);
        worst = worst.max(e);
        assert!(e <= 1e-6, "{kind:?} input {i}: {} vs {num} (rel {e})", gx[i]);
    }
    // The gradients are not trivially zero.
    assert!(grads.norm() > 1e-3 && gx.iter().any(|g| g.abs() > 1e-4));
    eprintln!("gradcheck {sizes:?} {hidden:?}/{output:?} {kind:?}: worst rel err {worst:.2e}");
}

#[test]
fn gradcheck_leaky_tanh_output() {
    for (i, kind) in [LossKind::Weighted, LossKind::Bce, LossKind::Mse].into_iter().enumerate() {
        gradcheck(&[5, 7, 6, 3], Activation::LeakyRelu(0.1), Activation::Tanh, kind, 20 + i as u64);
    }
}

#[test]
fn gradcheck_leaky_identity_output() {
    for (i, kind) in [LossKind::Weighted, LossKind::Bce, LossKind::Mse].into_iter().enumerate() {
        gradcheck(&[5, 7, 6, 3], Activation::LeakyRelu(0.1), Activation::Identity, kind, 30 + i as u64);
    }
}

#[test]
fn gradcheck_other_shapes() {
    gradcheck(&[5, 7, 6, 3], Activation::Tanh, Activation::Identity, LossKind::Mse, 40);
    gradcheck(&[4, 3], Activation::Tanh, Activation::Tanh, LossKind::Weighted, 41);
    gradcheck(&[9, 20, 17, 1], Activation::LeakyRelu(0.2), Activation::Identity, LossKind::Bce, 42);
}

#[test]
fn backward_accumulates_and_input_only_matches() {
    let mlp: Mlp<f64> = net(&[5, 7, 6, 3], Activation::LeakyRelu(0.1), Activation::Tanh, 3);
    let mut rng = stream(3, 1, 0);
    let n = 6;
    let x = rand_vec(&mut rng, n * 5, -1.0, 1.0);
    let go = rand_vec(&mut rng, n * 3, -1.0, 1.0);
    let mut cache = Cache::new();
    mlp.forward(&x, n, &mut cache);
    let mut g1 = mlp.zero_grads();
    let mut gx1 = vec![0.0; n * 5];
    mlp.backward(&cache, &go, &mut g1, Some(&mut gx1));
    let mut g2 = g1.clone();
    mlp.backward(&cache, &go, &mut g2, None);
    for (a, b) in g1.as_slice().iter().zip(g2.as_slice()) {
        assert!((2.0 * a - b).abs() <= 1e-14 * (1.0 + b.abs()));
    }
    g2.zero();
    assert!(g2.as_slice().iter().all(|&v| v == 0.0));
    // Input-only: same dX, parameter gradients untouched.
    let mut scratch = mlp.zero_grads();
    scratch.as_mut_slice().fill(7.0);
    let mut gx2 = vec![f64::NAN; n * 5];
    mlp.backward_input(&cache, &go, &mut scratch, &mut gx2);
    assert_eq!(bits(&gx1), bits(&gx2));
    assert!(scratch.as_slice().iter().all(|&v| v == 7.0));
    // Batch gradient = sum of per-row gradients.
    let mut sum = mlp.zero_grads();
    for r in 0..n {
        let mut c = Cache::new();
        mlp.forward(&x[r * 5..(r + 1) * 5], 1, &mut c);
        mlp.backward(&c, &go[r * 3..(r + 1) * 3], &mut sum, None);
    }
    for (a, b) in g1.as_slice().iter().zip(sum.as_slice()) {
        assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()));
    }
}

#[test]
fn forward_one_matches_batch_bit_exact() {
    let mlp: Mlp<f32> = net(&[6, 64, 64, 64, 6], Activation::LeakyRelu(0.2), Activation::Tanh, 4);
    let n = 37;
    let x = to_t::<f32>(&rand_vec(&mut stream(4, 1, 0), n * 6, -1.0, 1.0));
    let mut ws = mlp.workspace1();
    let mut cache = Cache::new();
    let batch = mlp.forward(&x, n, &mut cache).to_vec();
    let mut pred = vec![0.0f32; n * 6];
    mlp.predict_batch(&x, n, &mut pred);
    assert_eq!(bits(&batch), bits(&pred));
    for r in 0..n {
        let row = &x[r * 6..(r + 1) * 6];
        let one = mlp.forward_one(row, &mut ws).to_vec();
        assert_eq!(bits(&one), bits(&batch[r * 6..(r + 1) * 6]), "row {r}");
        let single = mlp.forward(row, 1, &mut Cache::new()).to_vec();
        assert_eq!(bits(&one), bits(&single));
    }
    // f32 agrees with the f64 network to f32 precision.
    let m64 = mlp.cast::<f64>();
    let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
    let b64 = m64.forward(&x64, n, &mut Cache::new()).to_vec();
    for (a, b) in batch.iter().zip(&b64) {
        assert!((*a as f64 - b).abs() <= 1e-5, "{a} vs {b}");
    }
}

#[test]
fn cache_buffers_reused_across_batch_sizes() {
    let mlp: Mlp<f32> = net(&[3, 16, 2], Activation::LeakyRelu(0.2), Activation::Identity, 6);
    let x = to_t::<f32>(&rand_vec(&mut stream(6, 0, 0), 10 * 3, -1.0, 1.0));
    let mut cache = Cache::new();
    let full = mlp.forward(&x, 10, &mut cache).to_vec();
    assert_eq!(cache.rows(), 10);
    let small = mlp.forward(&x[..9], 3, &mut cache).to_vec();
    assert_eq!(bits(&small), bits(&full[..6]));
    assert_eq!(cache.output().len(), 6);
    let again = mlp.forward(&x, 10, &mut cache).to_vec();
    assert_eq!(bits(&again), bits(&full));
    assert!(mlp.forward(&[], 0, &mut cache).is_empty());
    // A cache is re-shaped when given another network.
    let other: Mlp<f32> = net(&[3, 5, 4], Activation::Tanh, Activation::Identity, 7);
    assert_eq!(other.forward(&x, 10, &mut cache).len(), 40);
}

#[test]
fn predict_batch_thread_count_invariant() {
    let mlp: Mlp<f32> = net(&[6, 64, 64, 64, 6], Activation::LeakyRelu(0.2), Activation::Tanh, 8);
    let n = 5 * PREDICT_CHUNK + 77;
    assert!(n >= PAR_MIN_ROWS);
    let x = to_t::<f32>(&rand_vec(&mut stream(8, 0, 0), n * 6, -1.0, 1.0));
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut out = vec![f32::NAN; n * 6];
        pool.install(|| mlp.predict_batch(&x, n, &mut out));
        out
    };
    let one = run(1);
    assert!(one.iter().all(|v| v.is_finite()));
    for k in [2, 3, 4] {
        assert_eq!(bits(&one), bits(&run(k)), "{k} threads");
    }
    let fwd = mlp.forward(&x, n, &mut Cache::new()).to_vec();
    assert_eq!(bits(&one), bits(&fwd));
}

#[test]
fn tensors_round_trip_and_validation() {
    let (h, o) = (Activation::LeakyRelu(0.2), Activation::Tanh);
    let sizes = [5, 7, 6, 3];
    let mlp: Mlp<f32> = net(&sizes, h, o, 9);
    let t = mlp.tensors();
    let names: Vec<&str> = t.iter().map(|x| x.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "layers.0.weight",
            "layers.0.bias",
            "layers.1.weight",
            "layers.1.bias",
            "layers.2.weight",
            "layers.2.bias"
        ]
    );
    assert_eq!(t[0].1, vec![7, 5]);
    assert_eq!(t[5].1, vec![3]);
    // Weight layout is [out][in]: element (o, i) is d out_o / d in_i of a linear layer.
    let lin: Mlp<f64> = net(&[3, 2], h, Activation::Identity, 1);
    let w = &lin.tensors()[0].2;
    let y0 = lin.forward(&[0.0, 0.0, 0.0], 1, &mut Cache::new()).to_vec();
    let y1 = lin.forward(&[0.0, 1.0, 0.0], 1, &mut Cache::new()).to_vec();
    assert!((y1[1] - y0[1] - w[3 + 1]).abs() < 1e-15);

    let back = Mlp::from_tensors(&sizes, h, o, &t).unwrap();
    assert_eq!(bits(back.params()), bits(mlp.params()));
    assert_eq!(back, mlp);
    // Order does not matter.
    let mut rev = t.clone();
    rev.reverse();
    assert_eq!(Mlp::from_tensors(&sizes, h, o, &rev).unwrap(), mlp);

    let expect_err = |ts: &[Tensor<f32>], needle: &str| {
        let e = Mlp::from_tensors(&sizes, h, o, ts).unwrap_err().to_string();
        assert!(e.contains(needle), "{e:?} lacks {needle:?}");
    };
    let mut bad = t.clone();
    bad[2].0 = "layers.1.weights".into();
    expect_err(&bad, "layers.1.weights");
    let mut bad = t.clone();
    bad[4].1 = vec![6, 3];
    expect_err(&bad, "layers.2.weight");
    let mut bad = t.clone();
    bad[1].2.pop();
    expect_err(&bad, "layers.0.bias");
    let mut bad = t.clone();
    bad.remove(3);
    expect_err(&bad, "layers.1.bias");
    let mut bad = t.clone();
    bad.push(t[0].clone());
    expect_err(&bad, "twice");
    let mut bad = t.clone();
    bad.push(("layers.3.weight".into(), vec![3, 3], vec![0.0; 9]));
    expect_err(&bad, "layers.3.weight");
    let mut bad = t.clone();
    bad[0].2[4] = f32::NAN;
    expect_err(&bad, "layers.0.weight");
    // Wrong architecture for the tensors.
    assert!(Mlp::from_tensors(&[5, 7, 6, 4], h, o, &t).is_err());
    assert!(Mlp::from_tensors(&[5, 7, 3], h, o, &t).is_err());
}

#[test]
fn flat_params_round_trip() {
    let mlp: Mlp<f32> = net(&[5, 7, 3], Activation::LeakyRelu(0.2), Activation::Tanh, 10);
    let p = mlp.params_flat();
    assert_eq!(p.len(), mlp.num_params());
    let mut other: Mlp<f32> = net(&[5, 7, 3], Activation::LeakyRelu(0.2), Activation::Tanh, 11);
    assert_ne!(bits(other.params()), bits(&p));
    other.set_params_flat(&p).unwrap();
    assert_eq!(other, mlp);
    let e = other.set_params_flat(&p[1..]).unwrap_err();
    assert!(matches!(e, Error::Shape { .. }), "{e}");
}

/// Full-batch fit of sin on [-π, π]; returns (initial, final) MSE.
fn fit_sin(steps: usize, use_adam: bool) -> (f64, f64) {
    let mut mlp: Mlp<f32> = net(&[1, 32, 32, 1], Activation::Tanh, Activation::Identity, 12);
    let n = 256;
    let x: Vec<f32> = (0..n)
        .map(|i| (-std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64) as f32)
        .collect();
    let y: Vec<f32> = x.iter().map(|v| v.sin()).collect();
    let mut adam = Adam::new(0.01);
    let mut sgd = Sgd::new(0.02);

    let mut cache = Cache::new();
    let mut grads = mlp.zero_grads();
    let mut g = vec![0.0f32; n];
    let mut first = f64::NAN;
    let mut last = f64::NAN;
    for s in 0..steps {
        let out = mlp.forward(&x, n, &mut cache);
        last = mse(out, &y, &mut g);
        if s == 0 {
            first = last;
        }
        grads.zero();
        mlp.backward(&cache, &g, &mut grads, None);
        if use_adam {
            adam.step(&mut mlp, &grads);
        } else {
            sgd.step(&mut mlp, &grads);
        }
    }
    let mut out = vec![0.0f32; n];
    mlp.predict_batch(&x, n, &mut out);
    let fin = mse(&out, &y, &mut g);
    assert!((fin - last).abs() < 0.1 * last.max(1e-3), "final {fin} vs last {last}");
    (first, fin)
}

#[test]
fn adam_fits_sin() {
    let (first, fin) = fit_sin(1500, true);
    eprintln!("adam sin fit: mse {first:.3e} -> {fin:.3e}");
    assert!(first > 0.05, "initial {first}");
    assert!(fin < 1e-3, "final mse {fin}");
}

#[test]
fn sgd_reduces_loss() {
    let (first, fin) = fit_sin(300, false);
    eprintln!("sgd sin fit: mse {first:.3e} -> {fin:.3e}");
    assert!(fin < 0.2 * first, "{first} -> {fin}");
}

#[test]
fn adam_first_step_is_lr_sized_and_state_round_trips() {
    let mut mlp: Mlp<f64> = net(&[2, 3], Activation::Tanh, Activation::Identity, 13);
    let p0 = mlp.params_flat();
    let mut grads = mlp.zero_grads();
    for (i, g) in grads.as_mut_slice().iter_mut().enumerate() {
        *g = if i % 2 == 0 { 0.5 } else { -3.0 };
    }
    let mut adam = Adam::with_params(0.01, 0.5, 0.999, 1e-8);
    adam.step(&mut mlp, &grads);
    // Bias-corrected first step: each parameter moves by lr against its gradient's sign.
    for (i, (a, b)) in mlp.params().iter().zip(&p0).enumerate() {
        let want = if i % 2 == 0 { -0.01 } else { 0.01 };
        assert!((a - b - want).abs() < 1e-8, "{i}: {}", a - b);
    }
    let (t, m, v) = adam.state();
    let (m, v) = (m.to_vec(), v.to_vec());
    let mut other = Adam::with_params(0.01, 0.5, 0.999, 1e-8);
    other.set_state(t, &m, &v).unwrap();
    let mut mlp2 = mlp.clone();
    adam.step(&mut mlp, &grads);
    other.step(&mut mlp2, &grads);
    assert_eq!(bits(mlp.params()), bits(mlp2.params()));
    assert_eq!(adam.steps(), 2);
    assert!(other.set_state(1, &m, &v[1..]).is_err());
}

#[test]
fn grads_norm_and_clip() {
    let mlp: Mlp<f32> = net(&[2, 2], Activation::Tanh, Activation::Identity, 14);
    let mut g = mlp.zero_grads();
    assert_eq!(g.len(), 6);
    g.as_mut_slice().copy_from_slice(&[3.0, 4.0, 0.0, 0.0, 0.0, 0.0]);
    assert!((g.norm() - 5.0).abs() < 1e-6);
    assert!((g.clip_norm(1.0) - 5.0).abs() < 1e-6);
    assert!((g.norm() - 1.0).abs() < 1e-6);
    g.clip_norm(10.0);
    assert!((g.norm() - 1.0).abs() < 1e-6);
    let h = g.clone();
    g.add(&h);
    assert!((g.norm() - 2.0).abs() < 1e-6);
    g.scale(0.25);
    assert!((g.as_slice()[0] - 0.3).abs() < 1e-6);
}

#[test]
fn bce_stable_at_extreme_logits() {
    let z = [1000.0f64, 1000.0, -1000.0, -1000.0];
    let t = [1.0, 0.0, 1.0, 0.0];
    let mut g = [0.0f64; 4];
    let l = bce_with_logits(&z, &t, &mut g);
    assert!(l.is_finite());
    assert!((l - 500.0).abs() < 1e-9, "{l}"); // (0 + 1000 + 1000 + 0) / 4
    assert!(g[0] <= 0.0 && g[0].abs() < 1e-12);
    assert!((g[1] - 0.25).abs() < 1e-12);
    assert!((g[2] + 0.25).abs() < 1e-12);
    assert!(g[3] >= 0.0 && g[3].abs() < 1e-12);
    // f32 and the constant-label form agree.
    let z32 = [1000.0f32, -1000.0, 3.0, -0.5];
    let mut g32 = [0.0f32; 4];
    let l32 = bce_with_logits_label(&z32, 1.0, &mut g32);
    assert!(
        l32.is_finite()
            && (l32 - (1000.0 + (-3.0f64).exp().ln_1p() + 0.5f64.exp().ln_1p()) / 4.0).abs() < 1e-6
    );
    assert!(g32.iter().all(|g| g.is_finite() && *g <= 0.0));
    assert!((g32[1] + 0.25).abs() < 1e-7);
    // Moderate logits: matches the textbook formula and a finite difference.
    let z = [0.3, -1.7, 2.5];
    let t = [0.2, 1.0, 0.0];
    let mut g = [0.0; 3];
    let l = bce_with_logits(&z, &t, &mut g);
    let naive = |z: &[f64]| -> f64 {
        z.iter()
            .zip(&t)
            .map(|(z, t)| {
                let s = 1.0 / (1.0 + (-z).exp());
                -(t * s.ln() + (1.0 - t) * (1.0 - s).ln())
            })
            .sum::<f64>()
            / 3.0
    };
    assert!((l - naive(&z)).abs() < 1e-12);
    for i in 0..3 {
        let (mut zp, mut zm) = (z, z);
        zp[i] += 1e-6;
        zm[i] -= 1e-6;
        let num = (naive(&zp) - naive(&zm)) / 2e-6;
        assert!((g[i] - num).abs() < 1e-8, "{i}: {} vs {num}", g[i]);
    }
}

#[test]
fn mse_value_and_gradient() {
    let p = [1.0f32, 2.0, -1.0, 0.5];
    let t = [0.0f32, 2.0, 1.0, 0.0];
    let mut g = [9.0f32; 4];
    let l = mse(&p, &t, &mut g);
    assert!((l - (1.0 + 0.0 + 4.0 + 0.25) / 4.0).abs() < 1e-12);
    assert_eq!(g, [0.5, 0.0, -1.0, 0.25]);
    assert_eq!(mse::<f32>(&[], &[], &mut []), 0.0);
}

#[test]
fn tanh_f32_accuracy() {
    let ulp = |v: f32| f32::from_bits(v.abs().to_bits() + 1) - v.abs();
    let mut worst: f64 = 0.0;
    let mut x = -12.0f32;
    while x <= 12.0 {
        let got = tanh_f32(x);
        let want = (x as f64).tanh();
        let err = (got as f64 - want).abs() / ulp(want as f32) as f64;
        worst = worst.max(err);
        assert!(err <= 3.0, "tanh_f32({x}) = {got}, want {want} ({err} ulp)");
        x += 1.0 / 4096.0 + x.abs() * 1e-5;
    }
    for x in [0.0f32, 1e-30, 1e-10, 1e-4, 0.399_999_98, 0.4, 8.999, 9.0, 9.5, 100.0, f32::MAX] {
        for x in [x, -x] {
            let (got, want) = (tanh_f32(x), (x as f64).tanh());
            assert!((got as f64 - want).abs() <= 3.0 * ulp(want as f32) as f64, "{x}: {got}");
            assert_eq!(got.is_sign_negative(), x.is_sign_negative(), "sign at {x}");
        }
    }
    assert_eq!(tanh_f32(f32::INFINITY), 1.0);
    assert_eq!(tanh_f32(f32::NEG_INFINITY), -1.0);
    assert!(tanh_f32(f32::NAN).is_nan());
    eprintln!("tanh_f32 worst {worst:.2} ulp");
}

/// The blocked transposes (the AVX2 one where the CPU has it, and the portable one) equal
/// the element-by-element one, in f32 and f64, on sizes that are and are not multiples of the
/// block (and a longer `dst` keeps its tail).
#[test]
fn the_blocked_transpose_is_the_transpose() {
    fn check<T: Scalar>(name: &str, f: fn(&[T], usize, usize, &mut [T])) {
        for (rows, cols) in
            [(1, 1), (3, 40), (8, 8), (16, 16), (17, 35), (128, 128), (128, 14), (31, 128), (9, 7)]
        {
            let src: Vec<T> = (0..rows * cols).map(|i| T::from_f64(i as f64 + 0.25)).collect();
            let mut dst = vec![T::from_f64(-1.0); rows * cols + 3];
            f(&src, rows, cols, &mut dst);
            for r in 0..rows {
                for c in 0..cols {
                    assert_eq!(dst[c * rows + r], src[r * cols + c], "{name}: {rows} x {cols} at ({r}, {c})");
                }
            }
            assert!(
                dst[rows * cols..].iter().all(|&v| v == T::from_f64(-1.0)),
                "{name}: {rows} x {cols}: the tail"
            );
        }
    }
    check::<f32>("f32", transpose::transpose);
    check::<f32>("f32 portable", transpose::transpose_portable);
    check::<f64>("f64", transpose::transpose);
    check::<f64>("f64 portable", transpose::transpose_portable);
}
