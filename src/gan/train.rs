//! The training loop of Algorithm 1, with the GAN-PSO variant of eqs. 37–39 and the
//! optional FK-consistency term. Deterministic: every random draw comes from a stream keyed
//! by (seed, epoch, batch, row), and the only parallel part (the swarm refinement) is
//! per-row independent.

use super::batch::{Batch, Fake, Work};
use super::canon::encode_q;
use super::canon::{cond_frame, turn_output, Turn};
use super::config::Target;
use super::config::{Mode, TrainConfig};
use super::generator::GenCache;
use super::losses;
use super::model::{fill_row, pose_cond, write_cond, History, IkModel};
use super::state::TrainState;
use crate::dataset::Dataset;
use crate::kinematics::Frame;
use crate::nn::{bce_with_logits_label, Adam, Cache, Float};
use crate::refine::{Refined, Refiner};
use crate::rng::{permutation, stream, tag};
use crate::robot::Robot;
use crate::{Error, Result};
use std::time::Instant;

/// What the progress callback sees after each epoch.
#[derive(Clone, Debug)]
pub struct EpochReport {
    pub epoch: usize,
    pub epochs: usize,
    pub d_loss: f64,
    pub g_loss: f64,
    /// Mean raw-generator position error on the validation targets (m).
    pub val_error: f64,
    pub elapsed: f64,
}

/// Raw-generator position errors (m) on `x` (N × cond_dim: positions, or pose conditioning
/// vectors for a pose model) with fixed noise: one sample per mode code of every target
/// (sample s with code s; one without codes), target by target — every code (every expert
/// network) counts alike.
pub fn raw_errors(model: &IkModel, x: &[f64], seed: u64) -> Result<Vec<f64>> {
    let (d, k) = (model.dof(), model.config.codes.max(1));
    let q = model.predict_cond(x, k, seed ^ tag::TRAIN_VALIDATION)?;
    Ok(q.chunks_exact(d)
        .zip(x.chunks_exact(model.config.cond_dim()).flat_map(|xi| std::iter::repeat_n(xi, k)))
        .map(|(qi, xi)| {
            let p = model.robot.position(qi);
            ((p[0] - xi[0]).powi(2) + (p[1] - xi[1]).powi(2) + (p[2] - xi[2]).powi(2)).sqrt()
        })
        .collect())
}

/// The conditioning vectors of a dataset's samples (N × cond_dim): its positions, or for a
/// pose model the FK pose of each q (position, first two rotation columns).
fn conditioning(robot: &Robot, data: &Dataset, cfg: &TrainConfig) -> Vec<f64> {
    let cd = cfg.cond_dim();
    match cfg.target {
        Target::Position => data.x.clone(),
        Target::Pose => {
            data.q.chunks_exact(data.dof).flat_map(|q| pose_cond(&robot.fk(q)).into_iter().take(cd)).collect()
        }
    }
}

pub(super) fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

/// Trains a model on `data` (checked to belong to `robot`). `progress` is called after every
/// epoch; returning `false` stops early (the model trained so far is returned).
pub fn train(
    robot: &Robot,
    data: &Dataset,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(&EpochReport) -> bool,
) -> Result<IkModel> {
    let mut model = IkModel::new(robot, cfg)?;
    let mut state = TrainState::new(cfg);
    train_from(&mut model, &mut state, data, cfg.epochs, progress)?;
    finish(&mut model, &state, data)?;
    Ok(model)
}

/// The weight average (`TrainConfig::ema_decay`) takes every this many steps, with the decay
/// to that power: the same window for a quarter of the memory traffic (a pass over every
/// weight each step cost 11 % of a Panda fine-tuning epoch).
pub const EMA_EVERY: u64 = 4;

/// Targets the codes are ranked on with `order_codes`: FK of this many random in-limit,
/// collision-free configurations.
pub const CODE_ORDER_TARGETS: usize = 2000;

/// What a run does last if it finished (trained all its epochs, not stopped): with
/// `ema_decay` the average becomes the generator, with `order_codes` [`order_codes`], and
/// with `correct_epochs` the correction pass is fitted on `data`'s training split
/// ([`fit_correction`]).
fn finish(model: &mut IkModel, state: &TrainState, data: &Dataset) -> Result<()> {
    let done = state.epoch == model.config.epochs;
    if done && model.config.ema_decay > 0.0 {
        state.apply_average(model.generator.all_nets_mut())?;
    }
    if model.config.order_codes && done {
        order_codes(model)?;
    }
    if done && model.config.correct_epochs > 0 {
        fit_correction(model, data)?;
    }
    Ok(())
}

/// Fits (or fits again) `model`'s correction pass (`TrainConfig::correct_hidden`,
/// `correct_epochs`) to its generator on `data`'s training split (validated on its
/// validation split, as training splits it): what a finished run does last, and a way to
/// give a trained model the pass (set the config's fields first). The generator is not
/// changed. Cancellable ([`crate::cancel`]); the model then has no pass.
pub fn fit_correction(model: &mut IkModel, data: &Dataset) -> Result<()> {
    model.config.validate()?;
    data.check_robot(&model.robot)?;
    if model.config.correct_epochs == 0 {
        return Err(Error::Config {
            key: "correct_epochs".into(),
            reason: "the correction pass needs correct_hidden and correct_epochs >= 1".into(),
        });
    }
    let (train, val) = split_for_training(data, &model.config)?;
    super::correct_fit::fit(model, &train, &val)
}

/// Renumbers `model`'s mode codes by accuracy (`TrainConfig::order_codes`): ranks them by
/// the median raw position error of one sample per code on [`CODE_ORDER_TARGETS`] targets
/// drawn from the config's seed (so the order is a function of the trained weights and the
/// seed alone), smallest first, ties by code; permutes the generator's weights so that code k
/// is the k-th best; records the order and the medians in the history. Returns the order.
pub fn order_codes(model: &mut IkModel) -> Result<Vec<usize>> {
    let k = model.config.codes;
    if k < 2 {
        return Err(Error::invalid("order_codes", format!("ordering the codes needs codes >= 2, got {k}")));
    }
    let seed = model.config.seed ^ tag::CODE_ORDER;
    let targets = Dataset::generate(&model.robot, CODE_ORDER_TARGETS, seed, true)?;
    let x = conditioning(&model.robot, &targets, &model.config);
    let errs = raw_errors(model, &x, seed)?;
    let medians: Vec<f64> =
        (0..k).map(|c| median(&errs.iter().skip(c).step_by(k).copied().collect::<Vec<f64>>())).collect();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| medians[a].total_cmp(&medians[b]).then(a.cmp(&b)));
    model.generator.reorder_codes(&order, model.config.gen_cond_dim());
    // Ordering an already ordered model composes: the history keeps the training numbers.
    let before = std::mem::take(&mut model.history.code_order);
    model.history.code_order = order.iter().map(|&c| if before.len() == k { before[c] } else { c }).collect();
    model.history.code_error_median = order.iter().map(|&c| medians[c]).collect();
    Ok(order)
}

/// Splits `data` into (train, validation) as `train` does.
pub fn split_for_training(data: &Dataset, cfg: &TrainConfig) -> Result<(Dataset, Dataset)> {
    let n = data.len();
    if n < 2 {
        return Err(Error::invalid("dataset", format!("needs at least 2 samples, has {n}")));
    }
    let n_val = ((n as f64 * cfg.val_fraction).round() as usize).min(n - 1);
    Ok((data.slice(0, n - n_val), data.slice(n - n_val, n)))
}

/// Continues training `model` from `state` until `until_epoch` (resumable: running to epoch
/// 10 in one call equals running to 5 then to 10).
pub fn train_from(
    model: &mut IkModel,
    state: &mut TrainState,
    data: &Dataset,
    until_epoch: usize,
    progress: &mut dyn FnMut(&EpochReport) -> bool,
) -> Result<()> {
    let cfg = model.config.clone();
    cfg.validate()?;
    data.check_robot(&model.robot)?;
    let robot = model.robot.clone();
    let canon = model.canon.clone();
    let (train, val) = split_for_training(data, &cfg)?;
    // The pass a finished run fits must fit in memory too: known now, not after the run.
    super::correct_fit::check_memory(&cfg, robot.dof(), train.len())?;
    let d = robot.dof();
    let g = cfg.rows_per_sample();
    let cdim = cfg.cond_dim();
    let (nin_g, nin_d) = (cfg.gen_cond_dim() + cfg.codes + cfg.noise_dim, cdim + 2 * d);
    let (cond, val_cond) = (conditioning(&robot, &train, &cfg), conditioning(&robot, &val, &cfg));
    let n = train.len();
    let bs = cfg.batch_size.min(n);
    let scale = 1.0 / robot.reach();
    let n_val = cfg.val_samples.min(val.len());
    let val_x = if n_val > 0 { val_cond[..cdim * n_val].to_vec() } else { cond[..cdim * bs.min(n)].to_vec() };
    let start = Instant::now();
    let t0 = model.history.time.last().copied().unwrap_or(0.0);
    let mut w = Work {
        gin: vec![0.0; bs * g * nin_g],
        din_real: vec![0.0; bs * nin_d],
        din_fake: vec![0.0; bs * g * nin_d],
        gcache: GenCache::default(),
        dcache: Cache::new(),
        gg: model.generator.zero_grads(),
        dg: model.discriminator.zero_grads(),
        dscratch: model.discriminator.zero_grads(),
        dlogit_grad: vec![0.0; bs * g],
        dinput_grad: vec![0.0; bs * g * nin_d],
        graw: vec![0.0; bs * g * 2 * d],
    };
    let tmpl = Batch {
        cfg: &cfg,
        robot: &robot,
        canon: &canon,
        train: &train,
        cond: &cond,
        cdim,
        idx: &[],
        step: 0,
        epoch: 0,
        scale,
        d,
        g,
        nin_g,
        nin_d,
        nout: 2 * d,
    };
    let nb = n.div_ceil(bs);
    if state.epoch < until_epoch {
        // The generator changes: a pass fitted to the one before no longer fits it (a
        // finished run fits a new one, `finish`).
        model.drop_correction();
    }
    while state.epoch < until_epoch {
        let e = state.epoch;
        if cfg.in_experts(e) && model.generator.split(cfg.codes) {
            // The expert phase begins: every code gets its own copy of the shared network
            // and the generator's optimiser starts afresh on them (`schedule` sets its lr).
            state.opt_g = Adam::with_params(cfg.lr, cfg.beta1_g(e), 0.999, 1e-8);
            w.gg = model.generator.zero_grads();
            // The weight average begins again on the experts (at their first averaged step).
            state.ema.clear();
        }
        if !cfg.in_finetune(e) {
            // No average outside the phase (a resumed run with more epochs moves the phase).
            state.ema.clear();
        }
        state.schedule(&cfg, e);
        let perm = permutation(n, &mut stream(cfg.seed ^ tag::TRAIN_PERMUTATION, e as u64, 0));
        let ecfg = cfg.for_epoch(e);
        // The epoch runs on a thread of rayon's pool, so that the network products split
        // inside it (`rayon::join`: the other thread takes a half when it is free) instead
        // of each being sent to the pool from outside and waited for.
        let batch = Batch { epoch: e, cfg: &ecfg, ..tmpl };
        let ((sum_d, sum_g, sum_ref, n_ref), errs) =
            rayon::scope(|_| epoch_or_rollback(model, state, &batch, &mut w, &perm, bs, &val_x))?;
        state.epoch += 1;
        let val_mean = errs.iter().sum::<f64>() / errs.len() as f64;
        let h: &mut History = &mut model.history;
        h.d_loss.push(sum_d / nb as f64);
        h.g_loss.push(sum_g / nb as f64);
        h.val_error.push(val_mean);
        h.val_error_median.push(median(&errs));
        h.refined_error.push(if n_ref > 0 { sum_ref / n_ref as f64 } else { f64::NAN });
        let elapsed = t0 + start.elapsed().as_secs_f64();
        h.time.push(elapsed);
        let rep = EpochReport {
            epoch: state.epoch,
            epochs: until_epoch,
            d_loss: sum_d / nb as f64,
            g_loss: sum_g / nb as f64,
            val_error: val_mean,
            elapsed,
        };
        if !progress(&rep) {
            break;
        }
    }
    Ok(())
}

/// An epoch's sums: D losses, G losses, refined errors, and the count of refined errors.
type EpochSums = (f64, f64, f64, usize);

/// [`run_epoch`] and then the validation errors on `val_x`, or on an error (cancellation,
/// divergence) in either the model and optimiser put back as they were before the epoch — so
/// what a caller keeps or checkpoints is a whole epoch with its history row. (The validation
/// checks for cancellation too: were it outside, a Ctrl-C landing there would leave an epoch
/// trained but not recorded, and a checkpoint one history row short.)
fn epoch_or_rollback(
    model: &mut IkModel,
    state: &mut TrainState,
    tmpl: &Batch<'_>,
    w: &mut Work,
    perm: &[usize],
    bs: usize,
    val_x: &[f64],
) -> Result<(EpochSums, Vec<f64>)> {
    let before = (model.generator.clone(), model.discriminator.clone(), state.clone());
    let out = run_epoch(model, state, tmpl, w, perm, bs)
        .and_then(|sums| Ok((sums, raw_errors(model, val_x, tmpl.cfg.seed)?)));
    if out.is_err() {
        (model.generator, model.discriminator, *state) = before;
    }
    out
}

/// The minibatches of epoch `tmpl.epoch` over `perm`: (sum of D losses, sum of G losses, sum
/// and count of refined errors). Checks for cancellation before each minibatch; a
/// non-finite loss term or weight is [`Error::Convergence`] naming the epoch and the term.
fn run_epoch(
    model: &mut IkModel,
    state: &mut TrainState,
    tmpl: &Batch<'_>,
    w: &mut Work,
    perm: &[usize],
    bs: usize,
) -> Result<EpochSums> {
    let n = perm.len();
    let nb = n.div_ceil(bs);
    let (mut sum_d, mut sum_g, mut sum_ref, mut n_ref) = (0.0, 0.0, 0.0, 0usize);
    for b in 0..nb {
        crate::cancel::check("training")?;
        let idx = &perm[b * bs..((b + 1) * bs).min(n)];
        let batch = Batch { idx, step: (tmpl.epoch * nb + b) as u64, ..*tmpl };
        let (ls_d, ls_g, refined) = batch_step(model, state, &batch, w)?;
        sum_d += ls_d;
        sum_g += ls_g;
        if let Some(r) = refined {
            sum_ref += r.iter().map(|x| x.error).sum::<f64>();
            n_ref += r.len();
        }
    }
    let nets = model.generator.all_nets().iter().map(|n| ("generator", n));
    for (net, p) in nets.chain([("discriminator", &model.discriminator)]).map(|(k, n)| (k, n.params())) {
        if let Some(v) = p.iter().find(|v| !v.is_finite()) {
            return Err(diverged(tmpl, &format!("{net} weights"), f64::from(*v)));
        }
    }
    Ok((sum_d, sum_g, sum_ref, n_ref))
}

/// Training diverged in `b`'s epoch: `term` became `value` (non-finite).
fn diverged(b: &Batch<'_>, term: &str, value: f64) -> Error {
    Error::Convergence {
        what: format!(
            "training diverged at epoch {}: {term} became {value} (lower lr or the loss weights, \
             or check the data's scale)",
            b.epoch + 1
        ),
    }
}

/// `Err(diverged)` when the running loss `total` stopped being finite after `term`.
fn finite_after(b: &Batch<'_>, term: &str, total: f64) -> Result<()> {
    if total.is_finite() {
        Ok(())
    } else {
        Err(diverged(b, &format!("loss term {term:?}"), total))
    }
}

/// Real pairs (x, enc(q)) into `w.din_real`.
fn fill_real(b: &Batch, w: &mut Work) {
    for r in 0..b.m() {
        let row = &mut w.din_real[r * b.nin_d..(r + 1) * b.nin_d];
        write_cond(row, b.cond(r), b.scale);
        encode_q(b.q(r), &mut row[b.cdim..]);
    }
}

/// Generator rows r·g + c: target idx[r], code c, noise shared by the codes of a row.
/// Returns each real sample's turn (none without `canonical_yaw` / `canonical_roll`).
fn fill_noise(b: &Batch, gin: &mut [Float], sub: u64) -> Vec<Turn> {
    let mut turns = vec![Turn::default(); b.m()];
    let onehot = b.cfg.gen_cond_dim();
    for (r, t) in turns.iter_mut().enumerate() {
        let mut noise = stream(b.cfg.seed ^ tag::TRAIN_NOISE, b.step, sub * 1_000_003 + r as u64);
        // The g rows of a sample share its target and noise and differ in the code only:
        // the first is filled, the others copy it and move the one-hot.
        let (first, rest) = gin[r * b.g * b.nin_g..(r + 1) * b.g * b.nin_g].split_at_mut(b.nin_g);
        *t = fill_row(first, b.cond(r), b.scale, b.canon, b.cfg.codes, 0, &mut noise);
        for (c, row) in rest.chunks_exact_mut(b.nin_g).enumerate() {
            row.copy_from_slice(first);
            row[onehot] = 0.0;
            row[onehot + c + 1] = 1.0;
        }
    }
    turns
}

/// Turns every generator row r·g + c by `sign` times its sample's turn (the network's
/// canonical frame → the robot's with +1; a gradient back with −1).
fn turn_rows(b: &Batch, rows: &mut [Float], turns: &[Turn], sign: f64) {
    if b.canon.active() {
        for (k, row) in rows.chunks_exact_mut(b.nout).enumerate() {
            turn_output(row, turns[k / b.g].scaled(sign));
        }
    }
}

/// The generator forward pass of the batch (caching activations for the backward pass).
fn generate(model: &IkModel, b: &Batch, w: &mut Work) -> Fake {
    let (mg, d, nout) = (b.mg(), b.d, b.nout);
    let turns = fill_noise(b, &mut w.gin[..mg * b.nin_g], 0);
    let mut raw: Vec<Float> =
        model.generator.forward(&w.gin[..mg * b.nin_g], mg, b.g, &mut w.gcache).to_vec();
    turn_rows(b, &mut raw, &turns, 1.0);
    let mut q = vec![0.0f64; mg * d];
    let mut unit = vec![0.0 as Float; mg * nout];
    for r in 0..mg {
        for j in 0..d {
            let (c, s) = (raw[r * nout + 2 * j] as f64, raw[r * nout + 2 * j + 1] as f64);
            let n = (c * c + s * s).sqrt().max(1e-6);
            unit[r * nout + 2 * j] = (c / n) as Float;
            unit[r * nout + 2 * j + 1] = (s / n) as Float;
            q[r * d + j] = s.atan2(c);
        }
    }
    Fake { raw, unit, q, turns }
}

/// W(G(z)) on a deterministic subset of the batch (all codes of the first k samples); pose
/// targets are refined on the pose (polish first, the swarm on the pose cost otherwise).
fn refine_subset(b: &Batch, q: &[f64]) -> Result<Option<Vec<Refined>>> {
    let cfg = b.cfg;
    if !(cfg.mode == Mode::GanPso && cfg.refine_fraction > 0.0) {
        return Ok(None);
    }
    let (m, g, d) = (b.m(), b.g, b.d);
    let k = ((m as f64 * cfg.refine_fraction).ceil() as usize).clamp(1, m);
    let mut q0 = Vec::with_capacity(k * g * d);
    let lim = b.robot.limits();
    for r in 0..k {
        for c in 0..g {
            for j in 0..d {
                q0.push(q[(r * g + c) * d + j].clamp(lim[j][0], lim[j][1]));
            }
        }
    }
    let seed = cfg.seed ^ tag::TRAIN_REFINE ^ b.step.wrapping_mul(0x9E37_79B9);
    let refiner = Refiner::new(b.robot, &cfg.refine, seed)?;
    if cfg.target == Target::Pose {
        // The pose each sample's conditioning vector encodes (position, first two columns).
        let poses: Vec<Frame> = (0..k).map(|r| cond_frame(b.cond(r))).collect();
        return Ok(Some(refiner.refine_pose_many(&poses, &q0)?));
    }
    let targets: Vec<f64> = (0..k).flat_map(|r| b.x(r).iter().copied()).collect();
    Ok(Some(refiner.refine_many(&targets, &q0)?))
}

/// One minibatch: refinement (gan-pso), k discriminator steps, one generator step.
/// Each real sample gets `g = codes.max(1)` generator rows (one per code, shared noise).
/// Returns (D loss, G loss, refined samples).
fn batch_step(
    model: &mut IkModel,
    state: &mut TrainState,
    b: &Batch,
    w: &mut Work,
) -> Result<(f64, f64, Option<Vec<Refined>>)> {
    fill_real(b, w);
    let fake = generate(model, b, w);
    let refined = refine_subset(b, &fake.q)?;
    // The discriminator rests in the fine-tuning phase (its loss is recorded as NaN).
    let d_loss = if b.cfg.in_finetune(b.epoch) {
        f64::NAN
    } else {
        let d = discriminator_steps(model, state, b, w, &fake, refined.as_deref());
        if !d.is_finite() {
            return Err(diverged(b, "the discriminator loss", d));
        }
        d
    };
    let g_loss = generator_step(model, state, b, w, &fake, refined.as_deref())?;
    Ok((d_loss, g_loss, refined))
}

/// The k discriminator steps (eq. 39): real → 1, fake (G(z) or W(G(z))) → 0. Each real row
/// is matched by one generator row, its code cycling with the step. Returns the mean loss.
fn discriminator_steps(
    model: &mut IkModel,
    state: &mut TrainState,
    b: &Batch,
    w: &mut Work,
    fake: &Fake,
    refined: Option<&[Refined]>,
) -> f64 {
    let (cfg, m, mg, nin_d, nout) = (b.cfg, b.m(), b.mg(), b.nin_d, b.nout);
    let mut d_loss = 0.0;
    for k in 0..cfg.d_steps {
        let fake_unit: Vec<Float> = if k == 0 {
            fake.unit.clone()
        } else {
            let turns = fill_noise(b, &mut w.gin[..mg * b.nin_g], k as u64);
            let mut buf = vec![0.0 as Float; mg * nout];
            model.generator.predict_rows(&w.gin[..mg * b.nin_g], mg, |r| r % b.g, &mut buf);
            turn_rows(b, &mut buf, &turns, 1.0);
            for p in buf.chunks_exact_mut(2) {
                let n = ((p[0] as f64).hypot(p[1] as f64)).max(1e-6) as Float;
                p[0] /= n;
                p[1] /= n;
            }
            buf
        };
        for r in 0..m {
            let gr = r * b.g + (b.step as usize + r + k) % b.g;
            let (real, fk) =
                (&w.din_real[r * nin_d..(r + 1) * nin_d], &mut w.din_fake[r * nin_d..(r + 1) * nin_d]);
            fk[..b.cdim].copy_from_slice(&real[..b.cdim]);
            match (refined, cfg.d_sees_refined) {
                (Some(rf), true) if gr < rf.len() => encode_q(&rf[gr].q, &mut fk[b.cdim..]),
                _ => fk[b.cdim..].copy_from_slice(&fake_unit[gr * nout..(gr + 1) * nout]),
            }
        }
        w.dg.zero();
        let logits = model.discriminator.forward(&w.din_real[..m * nin_d], m, &mut w.dcache);
        d_loss += bce_with_logits_label(logits, 1.0, &mut w.dlogit_grad[..m]);
        model.discriminator.backward(&w.dcache, &w.dlogit_grad[..m], &mut w.dg, None);
        let logits = model.discriminator.forward(&w.din_fake[..m * nin_d], m, &mut w.dcache);
        d_loss += bce_with_logits_label(logits, 0.0, &mut w.dlogit_grad[..m]);
        model.discriminator.backward(&w.dcache, &w.dlogit_grad[..m], &mut w.dg, None);
        if cfg.grad_clip > 0.0 {
            w.dg.clip_norm(cfg.grad_clip);
        }
        state.opt_d.step(&mut model.discriminator, &w.dg);
    }
    d_loss / cfg.d_steps as f64
}

/// The generator step: the loss terms of [`super::losses`] (each a mean over the m·g
/// generator rows), back through the generator, one Adam step. Returns the G loss, or
/// [`Error::Convergence`] naming the first term after which it is not finite.
fn generator_step(
    model: &mut IkModel,
    state: &mut TrainState,
    b: &Batch,
    w: &mut Work,
    fake: &Fake,
    refined: Option<&[Refined]>,
) -> Result<f64> {
    let mg = b.mg();
    let mut g_loss = 0.0;
    w.graw[..mg * b.nout].fill(0.0);
    losses::adversarial(model, b, w, fake, &mut g_loss);
    finite_after(b, "adversarial", g_loss)?;
    // Joint-space gradients of the FK, pull and WTA terms, then through q = atan2(s, c).
    let mut gq = vec![0.0f64; mg * b.d];
    losses::fk_consistency(b, fake, &mut gq, &mut g_loss);
    finite_after(b, "fk_consistency", g_loss)?;
    losses::newton(b, fake, &mut gq, &mut g_loss);
    finite_after(b, "newton", g_loss)?;
    losses::pull_to_refined(b, fake, refined, &mut gq, &mut g_loss);
    finite_after(b, "pull_to_refined", g_loss)?;
    losses::winner_takes_all(b, fake, &mut gq, &mut g_loss);
    finite_after(b, "winner_takes_all", g_loss)?;
    losses::collision(b, fake, &mut gq, &mut g_loss);
    finite_after(b, "collision", g_loss)?;
    losses::joint_limits(b, fake, &mut gq, &mut g_loss);
    finite_after(b, "joint_limits", g_loss)?;
    losses::unit_norm_and_chain(b, fake, &gq, &mut w.graw, &mut g_loss);
    finite_after(b, "unit_norm", g_loss)?;
    turn_rows(b, &mut w.graw[..mg * b.nout], &fake.turns, -1.0);
    w.gg.zero();
    model.generator.backward(&w.gcache, &w.graw[..mg * b.nout], &mut w.gg);
    if b.cfg.grad_clip > 0.0 {
        w.gg.clip_norm(b.cfg.grad_clip);
    }
    state.opt_g.step_many(model.generator.all_nets_mut(), &w.gg.per, 1.0);
    if b.cfg.ema_decay > 0.0 && b.cfg.in_finetune(b.epoch) && b.step.is_multiple_of(EMA_EVERY) {
        state.average(model.generator.all_nets(), b.cfg.ema_decay.powi(EMA_EVERY as i32));
    }
    Ok(g_loss)
}

/// A training run's checkpoint file and what to do with it (see [`train_resumable`]).
#[derive(Clone, Copy, Debug)]
pub struct Checkpointing<'a> {
    /// The checkpoint file (written atomically).
    pub path: &'a std::path::Path,
    /// Write it every `every` epochs (0 = only at the end or when stopped).
    pub every: usize,
    /// Continue from the file, which must then exist.
    pub resume: bool,
}

/// The checkpoint rule of every front end (the CLI's `train --resume` and Python's
/// `train(checkpoint=, resume=)`): a run resumes if and only if `resume` is set. With
/// `resume` the checkpoint must exist; without it an existing checkpoint is an error naming
/// the file — it is never silently deleted nor silently resumed. Then as
/// [`train_checkpointed`].
pub fn train_resumable(
    robot: &Robot,
    data: &Dataset,
    cfg: &TrainConfig,
    ck: &Checkpointing<'_>,
    progress: &mut dyn FnMut(&EpochReport) -> bool,
) -> Result<(IkModel, TrainState)> {
    match (ck.resume, ck.path.exists()) {
        (true, false) => Err(Error::file(ck.path, "no checkpoint to resume from")),
        (false, true) => Err(Error::file(
            ck.path,
            "a checkpoint already exists: resume from it (--resume, resume=True) or remove it",
        )),
        _ => train_checkpointed(robot, data, cfg, ck.path, ck.every, progress),
    }
}

/// Trains with a checkpoint file (front ends call [`train_resumable`]): resumes
/// from `checkpoint` when it exists — its config must equal `cfg` except for `epochs` —,
/// writes it every `every` epochs (0 = only at the end) and whenever `progress` stops the
/// run or it is cancelled ([`crate::cancel`]; the unfinished epoch is not kept). Returns the model and state; `state.epoch < cfg.epochs` means it was stopped.
/// With `order_codes` a finished run's model is ordered ([`order_codes`]) after the last
/// checkpoint is written, while the returned state (its Adam moments) and the checkpoint
/// stay in training order: continue training from the checkpoint file, not from the
/// returned pair.
pub fn train_checkpointed(
    robot: &Robot,
    data: &Dataset,
    cfg: &TrainConfig,
    checkpoint: &std::path::Path,
    every: usize,
    progress: &mut dyn FnMut(&EpochReport) -> bool,
) -> Result<(IkModel, TrainState)> {
    cfg.validate()?;
    let (mut model, mut state) = if checkpoint.exists() {
        let (m, s) = super::checkpoint::load(checkpoint)?;
        let s = s.ok_or_else(|| Error::file(checkpoint, "not a checkpoint (no training state)"))?;
        let mut m = m;
        m.config.epochs = cfg.epochs; // the one field a resumed run may change
        if m.config != *cfg || m.robot.spec().description_hash() != robot.spec().description_hash() {
            return Err(Error::file(checkpoint, "checkpoint was written for a different robot or config"));
        }
        if s.data.is_some_and(|c| c != super::checkpoint::dataset_crc(data)) {
            return Err(Error::file(checkpoint, "checkpoint was written for a different dataset"));
        }
        (m, s)
    } else {
        (IkModel::new(robot, cfg)?, TrainState::new(cfg))
    };
    state.data = Some(super::checkpoint::dataset_crc(data));
    let total = cfg.epochs;
    let mut stopped = false;
    while state.epoch < total && !stopped {
        let until = state.epoch.checked_div(every).map_or(total, |k| (k + 1) * every).min(total);
        let mut keep_going = true;
        let run = train_from(&mut model, &mut state, data, until, &mut |r| {
            keep_going = progress(r);
            keep_going
        });
        // Cancelled (Ctrl-C) inside an epoch: that epoch was rolled back; save and stop.
        match run {
            Err(Error::Cancelled { .. }) => keep_going = false,
            other => other?,
        }
        stopped = !keep_going;
        super::checkpoint::save(&model, Some(&state), checkpoint)?;
    }
    finish(&mut model, &state, data)?;
    Ok((model, state))
}
