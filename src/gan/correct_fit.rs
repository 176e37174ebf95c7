//! The correction pass's fit (`super::correct`): on the frozen generator's samples of the
//! training targets, every code, Adam on the FK term's pose error of the moved samples and the
//! self-collision term.

use super::correct::{apply_rows, features, input_dim, new_net, STEP};
use super::losses::{collision_row, fk_pose_row};
use super::model::IkModel;
use crate::dataset::Dataset;
use crate::nn::{Adam, Cache, Float, Mlp};
use crate::rng::{stream, tag};
use crate::robot::Robot;
use crate::{Error, Result};
use rayon::prelude::*;

/// The fit's loss is the FK term's pose error times this, so that its gradients (of
/// millimetre residuals) sit well above Adam's ε.
const LOSS_GAIN: f64 = 1e4;
/// Minibatch rows of the fit.
const BATCH: usize = super::config::CORRECT_BATCH;
/// Validation targets of the fit (every code's sample of each).
const VAL_TARGETS: usize = 2000;

/// The median of `v` (sorted in place); NaN when empty.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Conditioning rows (9 per target: the pass's) and every code's decoded first-pass sample
/// of `data`'s targets (`n` of them at most; the generator is given its own `cond_dim`
/// columns, 12 with `rot_columns = 3`).
fn samples(model: &IkModel, data: &Dataset, n: usize, seed: u64) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = n.min(data.len());
    let cd = model.config.cond_dim();
    let full: Vec<[f64; 12]> = (0..n)
        .map(|i| super::pose_cond(&model.robot.fk(&data.q[i * data.dof..(i + 1) * data.dof])))
        .collect();
    let gen_cond: Vec<f64> = full.iter().flat_map(|c| c[..cd].iter().copied()).collect();
    let q = model.predict_cond(&gen_cond, model.config.codes.max(1), seed)?;
    Ok((full.iter().flat_map(|c| c[..9].iter().copied()).collect(), q))
}

/// What a minibatch of the fit reads: the rows' targets, first-pass samples and inputs, and
/// the loss's weights.
struct Rows<'a> {
    robot: &'a Robot,
    /// Pose conditioning (9 per target), first-pass samples (d per row), inputs (nf per row).
    cond: &'a [f64],
    q0: &'a [f64],
    x: &'a [Float],
    /// Codes (rows per target), joints, input width.
    k: usize,
    d: usize,
    nf: usize,
    scale: f64,
    rot_weight: f64,
    /// Collision term's weight (relative to the FK term's) and margin (m).
    collide: f64,
    margin: f64,
}

/// The fit's scratch: a minibatch's inputs, output gradients and moved samples.
struct Scratch {
    net: Mlp<Float>,
    opt: Adam<Float>,
    grads: crate::nn::Grads<Float>,
    cache: Cache<Float>,
    xb: Vec<Float>,
    gout: Vec<Float>,
    qb: Vec<f64>,
}

impl Rows<'_> {
    /// One Adam step on rows `idx`; returns the sum of their losses.
    fn step(&self, s: &mut Scratch, idx: &[usize]) -> f64 {
        let (d, nf, k, m) = (self.d, self.nf, self.k, idx.len());
        for (i, &r) in idx.iter().enumerate() {
            s.xb[i * nf..(i + 1) * nf].copy_from_slice(&self.x[r * nf..(r + 1) * nf]);
            s.qb[i * d..(i + 1) * d].copy_from_slice(&self.q0[r * d..(r + 1) * d]);
        }
        let out = s.net.forward(&s.xb[..m * nf], m, &mut s.cache);
        let gain = LOSS_GAIN / m as f64;
        let losses: Vec<f64> = s.gout[..m * d]
            .par_chunks_mut(d)
            .zip(s.qb[..m * d].par_chunks_mut(d))
            .zip(out.par_chunks(d))
            .zip(idx.par_iter())
            .with_min_len(16)
            .map(|(((g, q), o), &r)| {
                // Unclamped during the fit: the clamp's zero gradient would stall the rows
                // that sit on a limit.
                for (v, &dv) in q.iter_mut().zip(o) {
                    *v += f64::from(dv) * STEP;
                }
                let mut gq = [0.0; crate::kinematics::MAX_DOF];
                let c = &self.cond[9 * (r / k)..9 * (r / k) + 9];
                let mut l = fk_pose_row(self.robot, q, c, self.scale, self.rot_weight, 1.0, &mut gq[..d]);
                if self.collide > 0.0 {
                    l += self.collide
                        * collision_row(self.robot, q, self.margin, self.scale, self.collide, &mut gq[..d]);
                }
                for (gj, &v) in g.iter_mut().zip(&gq[..d]) {
                    *gj = (v * STEP * gain) as Float;
                }
                l
            })
            .collect();
        s.grads.zero();
        s.net.backward(&s.cache, &s.gout[..m * d], &mut s.grads, None);
        s.opt.step(&mut s.net, &s.grads);
        losses.iter().sum()
    }
}

/// The fit's data in memory for `targets` training targets of a `d`-joint arm: per row
/// (one per code) its inputs, sample and a permutation index, per target its conditioning
/// row. Checked where training starts (`train_from`) too, so that a run does not train for
/// an hour and then fail here.
pub(crate) fn check_memory(cfg: &super::TrainConfig, d: usize, targets: usize) -> Result<()> {
    if cfg.correct_epochs == 0 {
        return Ok(());
    }
    let per_row = input_dim(d) * 4 + d * 8 + 8;
    let rows = crate::limits::bytes_of(&[targets, cfg.codes.max(1)], per_row);
    // The pass's conditioning rows (9), and while the samples are drawn the full pose
    // conditioning (12) and the generator's copy (cond_dim).
    let conds = crate::limits::bytes_of(&[targets], (9 + 12 + cfg.cond_dim()) * 8);
    crate::limits::check_bytes("correction fit", rows.zip(conds).and_then(|(a, b)| a.checked_add(b)))
}

/// Median position error (m) of `net`'s pass over first-pass samples `q0` (`k` per target of
/// the pose conditioning rows `cond`).
fn val_median(net: &Mlp<Float>, robot: &Robot, cond: &[f64], q0: &[f64], k: usize) -> f64 {
    let mut q = q0.to_vec();
    apply_rows(net, robot, cond, 9, k, &mut q, false);
    let mut errs: Vec<f64> = q
        .chunks_exact(robot.dof())
        .enumerate()
        .map(|(r, q)| (robot.fk(q).pos - super::canon::cond_frame(&cond[9 * (r / k)..]).pos).norm())
        .collect();
    median(&mut errs)
}

/// Fits the pass to `model`'s generator on the targets of `train` (validation on `val`):
/// `correct_epochs` epochs of Adam (`correct_lr`, decayed by `correct_lr_decay` per epoch)
/// on the mean pose error of the moved samples, with the training's self-collision term
/// (`collision_weight` relative to `fk_weight`, below `correct_margin`).
/// Records the validation median position error before and after every epoch, and each
/// epoch's mean loss, in the history (`correct_val_error_median`, `correct_loss`).
/// Cancellable between minibatches (the model is then left without the pass).
pub(crate) fn fit(model: &mut IkModel, train: &Dataset, val: &Dataset) -> Result<()> {
    let cfg = model.config.clone();
    model.drop_correction();
    let robot = model.robot.clone();
    let d = robot.dof();
    let k = cfg.codes.max(1);
    let nf = input_dim(d);
    let scale = 1.0 / robot.reach();
    let rows = train.len() * k;
    check_memory(&cfg, d, train.len())?;
    let (cond, q0) = samples(model, train, train.len(), cfg.seed ^ tag::CORRECT)?;
    // Without a validation split (val_fraction = 0) the curve is of training targets, as
    // training's validation error is.
    let vset = if val.is_empty() { train } else { val };
    let (vcond, vq0) = samples(model, vset, VAL_TARGETS, cfg.seed ^ tag::CORRECT ^ 1)?;
    let mut x = vec![0.0 as Float; rows * nf];
    x.par_chunks_mut(nf).zip(q0.par_chunks(d)).enumerate().with_min_len(64).for_each(|(r, (f, q))| {
        features(&robot, &cond[9 * (r / k)..9 * (r / k) + 9], q, scale, f);
    });
    let net = new_net(&robot, &cfg)?;
    let mut curve = vec![val_median(&net, &robot, &vcond, &vq0, k)];
    let mut losses = Vec::with_capacity(cfg.correct_epochs);
    let bs = BATCH.min(rows.max(1));
    let mut s = Scratch {
        opt: Adam::with_params(cfg.correct_lr, 0.9, 0.999, 1e-8),
        grads: net.zero_grads(),
        net,
        cache: Cache::new(),
        xb: vec![0.0 as Float; bs * nf],
        gout: vec![0.0 as Float; bs * d],
        qb: vec![0.0; bs * d],
    };
    // The self-collision term beside the pose error, weighted as in training (relative to
    // the FK term) below `correct_margin`, so the pass does not move samples into contact
    // (without it 0.83 % of the Panda's corrected samples collided, against none of the first
    // pass's; at the training's 2 cm margin it pushed true solutions away: 2.58 mm against
    // 2.19 mm at 5 mm).
    let collide = cfg.collision_weight / if cfg.fk_weight > 0.0 { cfg.fk_weight } else { 1.0 };
    let margin = cfg.correct_margin;
    let batch = Rows {
        robot: &robot,
        cond: &cond,
        q0: &q0,
        x: &x,
        k,
        d,
        nf,
        scale,
        rot_weight: cfg.rot_weight,
        collide,
        margin,
    };
    for e in 0..cfg.correct_epochs {
        s.opt.lr = cfg.correct_lr * cfg.correct_lr_decay.powi(e as i32);
        let mut loss = 0.0;
        let perm = crate::rng::permutation(rows, &mut stream(cfg.seed ^ tag::CORRECT, e as u64 + 1, 0));
        for idx in perm.chunks(bs) {
            crate::cancel::check("training (correction pass)")?;
            loss += batch.step(&mut s, idx);
        }
        if let Some(v) = s.net.params().iter().find(|v| !v.is_finite()) {
            return Err(Error::Convergence {
                what: format!(
                    "the correction pass's fit diverged at its epoch {}: a weight became {v}",
                    e + 1
                ),
            });
        }
        curve.push(val_median(&s.net, &robot, &vcond, &vq0, k));
        losses.push(loss / rows as f64);
    }
    model.history.correct_val_error_median = curve;
    model.history.correct_loss = losses;
    model.corrector = Some(s.net);
    Ok(())
}
