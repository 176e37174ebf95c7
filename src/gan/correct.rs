//! The generator's correction pass (`TrainConfig::correct_hidden`, pose models): a small
//! network that sees a decoded sample, the target, and the sample's own FK residual against
//! the target (position and rotation vector), and gives a joint-space change that the sample
//! is moved by (then clamped into the limits). It is fitted at the end of a finished run, on
//! the final generator's samples of the training targets (every code), to the same pose
//! error the FK term uses; the generator is not changed.
//!
//! It is a learned refinement step of fixed cost (one FK and one small network per sample),
//! not an iteration: `predict` returns the corrected samples, and the first pass alone is
//! what a model without the pass gives (the fit is in `correct_fit`); pose evaluations report
//! both (`raw`'s figures and its `first_pass_*` ones). The solver seeds from the first pass: the pass costs more time per
//! sample (~3 µs on the Panda) than it saves the polish (time to the first solution 11.0 µs
//! median with corrected seeds against 7.6 µs with the first pass's, in one evaluation).
//!
//! A guard keeps a sample where the pass would make it worse: the moved sample replaces the
//! first pass's only if its pose error (position and rotation at the polish's length scale)
//! is no larger and it does not collide where the first pass's sample did not. The fit (and
//! its validation curve) is of the network alone.

use super::config::TrainConfig;
use crate::kinematics::{pose_error, rotation_vector, weighted_sq, Frame};
use crate::nn::{Activation, Float, Mlp};
use crate::rng::{stream, tag};
use crate::robot::Robot;
use crate::Result;
use rayon::prelude::*;

/// Position residual input: (FK − target) in reach units times this (on the Panda, about
/// 0.33 per millimetre).
pub const POS_GAIN: f64 = 400.0;
/// Rotation residual input: the rotation vector (rad) times this.
pub const ROT_GAIN: f64 = 50.0;
/// Joint change (rad) per unit of the network's output.
pub const STEP: f64 = 0.02;

/// Input width of the pass for a `d`-joint arm: target position (reach units) and the first
/// two rotation columns (9), the sample's (cos, sin) pairs (2d), the two residuals (6).
pub fn input_dim(d: usize) -> usize {
    super::config::CORRECT_INPUT_BASE + 2 * d
}

/// The pose error the guard compares: |Δp|² + (L·θ)², metres, L the polish's length scale.
pub(crate) fn guard_error(t: &Frame, p: &Frame) -> f64 {
    weighted_sq(pose_error(t, p), crate::refine::POSE_LENGTH)
}

/// The pass's input row of sample `q` for pose conditioning vector `c` (position in metres,
/// then the first two rotation columns) into `out`. Returns the sample's [`guard_error`].
pub(crate) fn features(robot: &Robot, c: &[f64], q: &[f64], scale: f64, out: &mut [Float]) -> f64 {
    let t = super::canon::cond_frame(c);
    let p = robot.fk(q);
    let dp = (p.pos - t.pos) * scale;
    let w = rotation_vector(&(t.rot * p.rot.transpose()));
    for i in 0..3 {
        out[i] = (c[i] * scale) as Float;
        out[9 + 2 * q.len() + i] = (dp[i] * POS_GAIN) as Float;
        out[12 + 2 * q.len() + i] = (w[i] * ROT_GAIN) as Float;
    }
    for i in 3..9 {
        out[i] = c[i] as Float;
    }
    super::canon::encode_q(q, &mut out[9..9 + 2 * q.len()]);
    guard_error(&t, &p)
}

/// `q` moved by the pass's output `o` and clamped into the limits `lim`.
fn moved(q: &mut [f64], o: &[Float], lim: &[[f64; 2]]) {
    for ((v, &d), l) in q.iter_mut().zip(o).zip(lim) {
        *v = (*v + f64::from(d) * STEP).clamp(l[0], l[1]);
    }
}

/// The pass over `rows` decoded samples `q` (rows × d, in place), row r of target
/// `cond[cd·(r / per)..]` (pose conditioning, `cd` wide). With `guard` a row keeps its
/// first-pass value where the moved one has a larger pose error, or collides where the
/// first pass's did not (see the module docs). Thread-count independent.
pub(crate) fn apply_rows(
    net: &Mlp<Float>,
    robot: &Robot,
    cond: &[f64],
    cd: usize,
    per: usize,
    q: &mut [f64],
    guard: bool,
) {
    let d = robot.dof();
    let (nf, rows) = (input_dim(d), q.len() / d);
    let scale = 1.0 / robot.reach();
    let mut x = vec![0.0 as Float; rows * nf];
    let mut before = vec![0.0; rows];
    x.par_chunks_mut(nf)
        .zip(q.par_chunks(d))
        .zip(before.par_iter_mut())
        .enumerate()
        .with_min_len(64)
        .for_each(|(r, ((f, qr), e))| {
            *e = features(robot, &cond[cd * (r / per)..cd * (r / per) + 9], qr, scale, f);
        });
    let mut out = vec![0.0 as Float; rows * d];
    net.predict_batch(&x, rows, &mut out);
    let lim = robot.limits();
    q.par_chunks_mut(d).zip(out.par_chunks(d)).zip(&before).enumerate().with_min_len(64).for_each(
        |(r, ((qr, o), &e0))| {
            let mut qm = [0.0; crate::kinematics::MAX_DOF];
            let qm = &mut qm[..d];
            qm.copy_from_slice(qr);
            moved(qm, o, lim);
            let keep = guard && {
                let t = super::canon::cond_frame(&cond[cd * (r / per)..cd * (r / per) + 9]);
                // Not `>`: a NaN error is no improvement either.
                let better = guard_error(&t, &robot.fk(qm)) <= e0;
                !better || (robot.in_collision(qm) && !robot.in_collision(qr))
            };
            if !keep {
                qr.copy_from_slice(qm);
            }
        },
    );
}

/// The pass's layer sizes for a `d`-joint arm and `config` (`correct_hidden`).
pub(crate) fn sizes(d: usize, config: &TrainConfig) -> Vec<usize> {
    std::iter::once(input_dim(d)).chain(config.correct_hidden.iter().copied()).chain([d]).collect()
}

/// A new, untrained pass for `config` (Xavier tanh layers, a zero identity output layer).
pub(crate) fn new_net(robot: &Robot, config: &TrainConfig) -> Result<Mlp<Float>> {
    let d = robot.dof();
    let sizes = sizes(d, config);
    let mut rng = stream(config.seed ^ tag::CORRECT, 0, 0);
    let mut net =
        Mlp::new(&sizes, Activation::Tanh, Activation::Identity, crate::nn::Init::Xavier, &mut rng)?;
    // The output layer starts at zero: the untrained pass moves nothing, and the fit starts
    // from the first pass's error instead of a random network's added to it.
    let tail = (sizes[sizes.len() - 2] + 1) * d;
    let p = net.params_mut();
    let n = p.len();
    p[n - tail..].fill(0.0);
    Ok(net)
}
