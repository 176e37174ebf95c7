//! The training loop of Algorithm 1, with the GAN-PSO variant of eqs. 37–39 and the
//! optional FK-consistency term. Deterministic: every random draw comes from a stream keyed
//! by (seed, epoch, batch, row), and the only parallel part (the swarm refinement) is
//! per-row independent.

use super::config::{Mode, TrainConfig};
use super::model::{encode_q, fill_row, History, IkModel};
use super::state::TrainState;
use crate::dataset::Dataset;
use crate::kinematics::{wrap_angle, MAX_DOF};
use crate::nn::{bce_with_logits_label, Cache, Float, Grads};
use crate::refine::{Refined, Refiner};
use crate::rng::{stream, tag, Rng};
use crate::robot::Robot;
use crate::{Error, Result};
use rand::RngExt;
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

fn permutation(n: usize, r: &mut Rng) -> Vec<usize> {
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = r.random_range(0..=i);
        p.swap(i, j);
    }
    p
}

/// Raw-generator position errors (m) on `x` (N×3), one sample per target with fixed noise.
pub fn raw_errors(model: &IkModel, x: &[f64], seed: u64) -> Result<Vec<f64>> {
    let d = model.dof();
    let q = model.predict(x, 1, seed ^ tag::TRAIN_VALIDATION)?;
    Ok(q.chunks_exact(d)
        .zip(x.chunks_exact(3))
        .map(|(qi, xi)| {
            let p = model.robot.position(qi);
            ((p[0] - xi[0]).powi(2) + (p[1] - xi[1]).powi(2) + (p[2] - xi[2]).powi(2)).sqrt()
        })
        .collect())
}

fn median(v: &[f64]) -> f64 {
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

/// The training loop's buffers.
struct Work {
    gin: Vec<Float>,
    din_real: Vec<Float>,
    din_fake: Vec<Float>,
    gcache: Cache<Float>,
    dcache: Cache<Float>,
    gg: Grads<Float>,
    dg: Grads<Float>,
    dscratch: Grads<Float>,
    dlogit_grad: Vec<Float>,
    dinput_grad: Vec<Float>,
    graw: Vec<Float>,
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
    Ok(model)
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
    let (train, val) = split_for_training(data, &cfg)?;
    let d = robot.dof();
    let g = cfg.rows_per_sample();
    let (nz, nin_g, nin_d) = (cfg.noise_dim, 3 + cfg.codes + cfg.noise_dim, 3 + 2 * d);
    let n = train.len();
    let bs = cfg.batch_size.min(n);
    let scale = 1.0 / robot.reach();
    let n_val = cfg.val_samples.min(val.len());
    let val_x = if n_val > 0 { val.x[..3 * n_val].to_vec() } else { train.x[..3 * bs.min(n)].to_vec() };
    let start = Instant::now();
    let t0 = model.history.time.last().copied().unwrap_or(0.0);
    let mut w = Work {
        gin: vec![0.0; bs * g * nin_g],
        din_real: vec![0.0; bs * nin_d],
        din_fake: vec![0.0; bs * g * nin_d],
        gcache: Cache::new(),
        dcache: Cache::new(),
        gg: model.generator.zero_grads(),
        dg: model.discriminator.zero_grads(),
        dscratch: model.discriminator.zero_grads(),
        dlogit_grad: vec![0.0; bs * g],
        dinput_grad: vec![0.0; bs * g * nin_d],
        graw: vec![0.0; bs * g * 2 * d],
    };
    let nb = n.div_ceil(bs);
    while state.epoch < until_epoch {
        let e = state.epoch;
        let perm = permutation(n, &mut stream(cfg.seed ^ tag::TRAIN_PERMUTATION, e as u64, 0));
        let (mut sum_d, mut sum_g, mut sum_ref, mut n_ref) = (0.0, 0.0, 0.0, 0usize);
        for b in 0..nb {
            let idx = &perm[b * bs..((b + 1) * bs).min(n)];
            let step = (e * nb + b) as u64;
            let (ls_d, ls_g, refined) =
                batch_step(model, state, &cfg, &robot, &train, idx, step, &mut w, nz, scale)?;
            sum_d += ls_d;
            sum_g += ls_g;
            if let Some(r) = refined {
                sum_ref += r.iter().map(|x| x.error).sum::<f64>();
                n_ref += r.len();
            }
        }
        state.epoch += 1;
        let errs = raw_errors(model, &val_x, cfg.seed)?;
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

/// One minibatch: refinement (gan-pso), k discriminator steps, one generator step.
/// Each real sample gets `g = codes.max(1)` generator rows (one per code, shared noise).
/// Returns (D loss, G loss, refined samples).
fn batch_step(
    model: &mut IkModel,
    state: &mut TrainState,
    cfg: &TrainConfig,
    robot: &Robot,
    train: &Dataset,
    idx: &[usize],
    step: u64,
    w: &mut Work,
    nz: usize,
    scale: f64,
) -> Result<(f64, f64, Option<Vec<Refined>>)> {
    let d = robot.dof();
    let codes = cfg.codes;
    let g = cfg.rows_per_sample();
    let (nin_g, nin_d, nout) = (3 + codes + nz, 3 + 2 * d, 2 * d);
    let m = idx.len();
    let mg = m * g;
    // Real pairs (x, enc(q)).
    for (r, &i) in idx.iter().enumerate() {
        let row = &mut w.din_real[r * nin_d..(r + 1) * nin_d];
        for (v, xi) in row[..3].iter_mut().zip(&train.x[3 * i..3 * i + 3]) {
            *v = (xi * scale) as Float;
        }
        encode_q(&train.q[i * d..(i + 1) * d], &mut row[3..]);
    }
    // Generator rows r·g + c: target idx[r], code c, noise shared by the codes of a row.
    let fill_noise = |gin: &mut [Float], sub: u64| {
        for (r, &i) in idx.iter().enumerate() {
            let noise = stream(cfg.seed ^ tag::TRAIN_NOISE, step, sub * 1_000_003 + r as u64);
            for c in 0..g {
                let row = &mut gin[(r * g + c) * nin_g..(r * g + c + 1) * nin_g];
                fill_row(row, &train.x[3 * i..3 * i + 3], scale, codes, c, &mut noise.clone());
            }
        }
    };
    fill_noise(&mut w.gin[..mg * nin_g], 0);
    let raw: Vec<Float> = model.generator.forward(&w.gin[..mg * nin_g], mg, &mut w.gcache).to_vec();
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
    // W(G(z)) on a deterministic subset of the batch (all codes of the first k samples).
    let refined = if cfg.mode == Mode::GanPso && cfg.refine_fraction > 0.0 {
        let k = ((m as f64 * cfg.refine_fraction).ceil() as usize).clamp(1, m);
        let mut targets = Vec::with_capacity(3 * k);
        let mut q0 = Vec::with_capacity(k * g * d);
        let lim = robot.limits();
        for r in 0..k {
            targets.extend_from_slice(&train.x[3 * idx[r]..3 * idx[r] + 3]);
            for c in 0..g {
                for j in 0..d {
                    q0.push(q[(r * g + c) * d + j].clamp(lim[j][0], lim[j][1]));
                }
            }
        }
        let seed = cfg.seed ^ tag::TRAIN_REFINE ^ step.wrapping_mul(0x9E37_79B9);
        Some(Refiner::new(robot, &cfg.refine, seed)?.refine_many(&targets, &q0)?)
    } else {
        None
    };

    // ---- Discriminator steps (eq. 39): real → 1, fake (G(z) or W(G(z))) → 0. Each real
    // row is matched by one generator row, its code cycling with the step.
    let mut d_loss = 0.0;
    for k in 0..cfg.d_steps {
        let fake_unit: Vec<Float> = if k == 0 {
            unit.clone()
        } else {
            fill_noise(&mut w.gin[..mg * nin_g], k as u64);
            let mut buf = vec![0.0 as Float; mg * nout];
            model.generator.predict_batch(&w.gin[..mg * nin_g], mg, &mut buf);
            for p in buf.chunks_exact_mut(2) {
                let n = ((p[0] as f64).hypot(p[1] as f64)).max(1e-6) as Float;
                p[0] /= n;
                p[1] /= n;
            }
            buf
        };
        for r in 0..m {
            let gr = r * g + (step as usize + r + k) % g;
            let (real, fake) =
                (&w.din_real[r * nin_d..(r + 1) * nin_d], &mut w.din_fake[r * nin_d..(r + 1) * nin_d]);
            fake[..3].copy_from_slice(&real[..3]);
            match (&refined, cfg.d_sees_refined) {
                (Some(rf), true) if gr < rf.len() => encode_q(&rf[gr].q, &mut fake[3..]),
                _ => fake[3..].copy_from_slice(&fake_unit[gr * nout..(gr + 1) * nout]),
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
    d_loss /= cfg.d_steps as f64;

    // ---- Generator step: adversarial (eq. 33) + FK consistency + pull to W(G(z)) +
    // winner-takes-all over codes. Every term is a mean over the m·g generator rows.
    let mut g_loss = 0.0;
    w.graw[..mg * nout].fill(0.0);
    if cfg.adv_weight > 0.0 {
        for r in 0..mg {
            let fake = &mut w.din_fake[r * nin_d..(r + 1) * nin_d];
            fake[..3].copy_from_slice(&w.din_real[(r / g) * nin_d..(r / g) * nin_d + 3]);
            fake[3..].copy_from_slice(&unit[r * nout..(r + 1) * nout]);
        }
        let logits = model.discriminator.forward(&w.din_fake[..mg * nin_d], mg, &mut w.dcache);
        g_loss += cfg.adv_weight * bce_with_logits_label(logits, 1.0, &mut w.dlogit_grad[..mg]);
        for gv in w.dlogit_grad[..mg].iter_mut() {
            *gv *= cfg.adv_weight as Float;
        }
        model.discriminator.backward_input(
            &w.dcache,
            &w.dlogit_grad[..mg],
            &mut w.dscratch,
            &mut w.dinput_grad[..mg * nin_d],
        );
        // Through the unit normalisation: dL/dv = (g − u (u·g)) / |v|.
        for r in 0..mg {
            for j in 0..d {
                let o = r * nout + 2 * j;
                let (c, s) = (raw[o] as f64, raw[o + 1] as f64);
                let nrm = (c * c + s * s).sqrt().max(1e-6);
                let (uc, us) = (c / nrm, s / nrm);
                let gi = r * nin_d + 3 + 2 * j;
                let (gc, gs) = (w.dinput_grad[gi] as f64, w.dinput_grad[gi + 1] as f64);
                let dot = uc * gc + us * gs;
                w.graw[o] += ((gc - uc * dot) / nrm) as Float;
                w.graw[o + 1] += ((gs - us * dot) / nrm) as Float;
            }
        }
    }
    // Joint-space gradients of the FK, pull and WTA terms, then through q = atan2(s, c).
    let mut gq = vec![0.0f64; mg * d];
    let inv = 1.0 / mg as f64;
    if cfg.fk_weight > 0.0 {
        let mut jac = [0.0; 3 * MAX_DOF];
        for r in 0..mg {
            let qi = &q[r * d..(r + 1) * d];
            let p = robot.position_jacobian(qi, &mut jac[..3 * d]);
            let xi = &train.x[3 * idx[r / g]..3 * idx[r / g] + 3];
            let res = [(p[0] - xi[0]) * scale, (p[1] - xi[1]) * scale, (p[2] - xi[2]) * scale];
            g_loss += cfg.fk_weight * inv * (res[0] * res[0] + res[1] * res[1] + res[2] * res[2]);
            for j in 0..d {
                let jt: f64 = (0..3).map(|k| jac[k * d + j] * res[k]).sum();
                gq[r * d + j] += 2.0 * cfg.fk_weight * inv * jt * scale;
            }
        }
    }
    if let (Some(rf), true) = (&refined, cfg.pull_weight > 0.0) {
        for (r, rr) in rf.iter().enumerate() {
            for j in 0..d {
                let diff = wrap_angle(q[r * d + j] - rr.q[j]);
                g_loss += cfg.pull_weight * inv * diff * diff;
                gq[r * d + j] += 2.0 * cfg.pull_weight * inv * diff;
            }
        }
    }
    if codes > 0 && cfg.wta_weight > 0.0 {
        // Multiple-choice learning: only the code nearest to the data's q is pulled to it,
        // so the codes spread over the branches instead of averaging them.
        for (r, &i) in idx.iter().enumerate() {
            let qr = &train.q[i * d..(i + 1) * d];
            let dist = |c: usize| -> f64 {
                (0..d).map(|j| wrap_angle(q[(r * g + c) * d + j] - qr[j]).powi(2)).sum()
            };
            let win = (0..g).map(|c| (dist(c), c)).min_by(|a, b| a.0.total_cmp(&b.0)).map_or(0, |(_, c)| c);
            let row = r * g + win;
            for j in 0..d {
                let diff = wrap_angle(q[row * d + j] - qr[j]);
                g_loss += cfg.wta_weight * inv * diff * diff;
                gq[row * d + j] += 2.0 * cfg.wta_weight * inv * diff;
            }
        }
    }
    // Keep |(c, s)| near 1 so atan2 stays well conditioned.
    const NORM_W: f64 = 0.1;
    for r in 0..mg {
        for j in 0..d {
            let o = r * nout + 2 * j;
            let (c, s) = (raw[o] as f64, raw[o + 1] as f64);
            let n2 = (c * c + s * s).max(1e-12);
            let nrm = n2.sqrt();
            let gj = gq[r * d + j];
            let gn = 2.0 * NORM_W * inv * (nrm - 1.0) / nrm;
            g_loss += NORM_W * inv * (nrm - 1.0) * (nrm - 1.0);
            w.graw[o] += (gj * (-s / n2) + gn * c) as Float;
            w.graw[o + 1] += (gj * (c / n2) + gn * s) as Float;
        }
    }
    w.gg.zero();
    model.generator.backward(&w.gcache, &w.graw[..mg * nout], &mut w.gg, None);
    if cfg.grad_clip > 0.0 {
        w.gg.clip_norm(cfg.grad_clip);
    }
    state.opt_g.step(&mut model.generator, &w.gg);
    Ok((d_loss, g_loss, refined))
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
/// run. Returns the model and state; `state.epoch < cfg.epochs` means it was stopped.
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
        if m.config != *cfg || m.robot.name() != robot.name() {
            return Err(Error::file(checkpoint, "checkpoint was written for a different robot or config"));
        }
        (m, s)
    } else {
        (IkModel::new(robot, cfg)?, TrainState::new(cfg))
    };
    let total = cfg.epochs;
    let mut stopped = false;
    while state.epoch < total && !stopped {
        let until = state.epoch.checked_div(every).map_or(total, |k| (k + 1) * every).min(total);
        let mut keep_going = true;
        train_from(&mut model, &mut state, data, until, &mut |r| {
            keep_going = progress(r);
            keep_going
        })?;
        stopped = !keep_going;
        super::checkpoint::save(&model, Some(&state), checkpoint)?;
    }
    Ok((model, state))
}
