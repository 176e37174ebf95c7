//! The trained IK model: conditional generator G(x, z) → q (and its discriminator), the
//! robot it belongs to, its config and training history.

use super::config::{Target, TrainConfig};
use crate::kinematics::Frame;
use crate::nn::{Activation, Float, Init, Mlp};
use crate::rng::{normal, stream, tag, Rng};
use crate::robot::Robot;
use crate::{Error, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Per-epoch training record.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct History {
    #[serde(with = "nan_as_null")]
    pub d_loss: Vec<f64>,
    #[serde(with = "nan_as_null")]
    pub g_loss: Vec<f64>,
    /// Mean position error (m) of the raw generator on the validation targets.
    #[serde(with = "nan_as_null")]
    pub val_error: Vec<f64>,
    /// Median of the same (m).
    #[serde(with = "nan_as_null")]
    pub val_error_median: Vec<f64>,
    /// Mean position error (m) of the refined W(G(z)) samples (gan-pso mode; NaN otherwise).
    #[serde(with = "nan_as_null")]
    pub refined_error: Vec<f64>,
    /// Seconds since the start of training at the end of each epoch.
    #[serde(with = "nan_as_null")]
    pub time: Vec<f64>,
}

/// JSON has no NaN: non-finite entries are written as null and read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        v.iter().map(|x| x.is_finite().then_some(*x)).collect::<Vec<Option<f64>>>().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<Option<f64>>::deserialize(d)?.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
    }
}

/// The azimuth φ a generator input is turned by: with `canonical_yaw`, the angle of the
/// target position `x[..2]` about the base z axis (0 on the axis); 0 otherwise.
#[inline]
pub(crate) fn azimuth(cfg: &TrainConfig, x: &[f64]) -> f64 {
    if cfg.canonical_yaw && (x[0] != 0.0 || x[1] != 0.0) {
        x[1].atan2(x[0])
    } else {
        0.0
    }
}

/// Writes a generator input row: the conditioning vector `x` (position × `scale`; with
/// `canonical_yaw` every (x, y) part turned by −φ about the base z axis, so the target lies
/// in the half-plane y = 0, x ≥ 0), (cos φ, sin φ) with `azimuth_input`, one-hot(code %
/// codes), standard-normal noise. Returns φ ([`azimuth`]).
#[inline]
pub(crate) fn fill_row(
    row: &mut [Float],
    x: &[f64],
    scale: f64,
    cfg: &TrainConfig,
    code: usize,
    r: &mut Rng,
) -> f64 {
    let phi = azimuth(cfg, x);
    let (s, co) = phi.sin_cos();
    let mut c = x.len();
    if phi == 0.0 {
        write_cond(row, x, scale);
    } else {
        let mut t = [0.0; 12];
        for k in (0..c).step_by(3) {
            t[k] = co * x[k] + s * x[k + 1];
            t[k + 1] = co * x[k + 1] - s * x[k];
            t[k + 2] = x[k + 2];
        }
        write_cond(row, &t[..c], scale);
    }
    if cfg.canonical_yaw && cfg.azimuth_input {
        row[c] = co as Float;
        row[c + 1] = s as Float;
        c += 2;
    }
    let codes = cfg.codes;
    if codes > 0 {
        let oh = &mut row[c..c + codes];
        oh.fill(0.0);
        oh[code % codes] = 1.0;
    }
    for v in row[c + codes..].iter_mut() {
        *v = normal(r) as Float;
    }
    phi
}

/// Turns the first (cos, sin) pair of a generator output row — joint 1 — by `phi`: from the
/// canonical frame of [`fill_row`] to the robot's. A gradient goes back by −φ.
#[inline]
pub(crate) fn turn_joint1(row: &mut [Float], phi: f64) {
    if phi == 0.0 {
        return;
    }
    let (s, c) = phi.sin_cos();
    let (a, b) = (row[0] as f64, row[1] as f64);
    row[0] = (c * a - s * b) as Float;
    row[1] = (s * a + c * b) as Float;
}

/// Writes a conditioning vector into the first `x.len()` entries of `row`: the position
/// scaled by `scale` (1 / reach), then the rotation features (already in [-1, 1]) as they are.
#[inline]
pub(crate) fn write_cond(row: &mut [Float], x: &[f64], scale: f64) {
    for (v, xi) in row[..3].iter_mut().zip(x) {
        *v = (xi * scale) as Float;
    }
    for (v, xi) in row[3..x.len()].iter_mut().zip(&x[3..]) {
        *v = *xi as Float;
    }
}

/// The conditioning vector of a pose model: position, then the columns of R (a model with
/// `rot_columns = 2` reads the first 9 entries, with 3 all 12).
pub fn pose_cond(f: &Frame) -> [f64; 12] {
    let (p, r) = (&f.pos, &f.rot);
    [
        p[0],
        p[1],
        p[2],
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
        r[(0, 2)],
        r[(1, 2)],
        r[(2, 2)],
    ]
}

/// The pose a pose conditioning vector encodes: position, then the rotation's first two
/// columns (the third is their cross product, whether or not the vector carries it).
pub(crate) fn cond_frame(c: &[f64]) -> Frame {
    let (c1, c2) = (nalgebra::Vector3::new(c[3], c[4], c[5]), nalgebra::Vector3::new(c[6], c[7], c[8]));
    Frame {
        rot: nalgebra::Matrix3::from_columns(&[c1, c2, c1.cross(&c2)]),
        pos: nalgebra::Vector3::new(c[0], c[1], c[2]),
    }
}

/// Unit (cos, sin) pairs of joint angles, the generator's output and the discriminator's input.
#[inline]
pub fn encode_q(q: &[f64], out: &mut [Float]) {
    for (j, &v) in q.iter().enumerate() {
        let (s, c) = v.sin_cos();
        out[2 * j] = c as Float;
        out[2 * j + 1] = s as Float;
    }
}

/// An angle `a` in (−π, π] put into the limits `l`: a + 2π or a − 2π when that one is inside
/// (a joint whose range reaches past ±π, like the Panda's joint 6 up to 3.75 rad: its values
/// above π come out of atan2 as a − 2π), else clamped.
#[inline]
fn angle_into(a: f64, l: [f64; 2]) -> f64 {
    const TAU: f64 = std::f64::consts::TAU;
    if a < l[0] && a + TAU <= l[1] {
        a + TAU
    } else if a > l[1] && a - TAU >= l[0] {
        a - TAU
    } else {
        a.clamp(l[0], l[1])
    }
}

/// Joint angles from raw (cos, sin) pairs, put into the joint limits ([`angle_into`]).
#[inline]
pub fn decode_q(raw: &[Float], limits: &[[f64; 2]], out: &mut [f64]) {
    decode_turned(raw, 0.0, limits, out);
}

/// [`decode_q`] of a generator row whose joint-1 pair is in the frame turned by `phi`
/// (turned by [`turn_joint1`] before it is read).
#[inline]
pub(crate) fn decode_turned(raw: &[Float], phi: f64, limits: &[[f64; 2]], out: &mut [f64]) {
    let mut first = [raw[0], raw[1]];
    turn_joint1(&mut first, phi);
    for (j, l) in limits.iter().enumerate() {
        let (c, s) = if j == 0 { (first[0], first[1]) } else { (raw[2 * j], raw[2 * j + 1]) };
        out[j] = angle_into((s as f64).atan2(c as f64), *l);
    }
}

/// A generator with its robot; what `train` returns and `solve` uses.
#[derive(Clone, Debug)]
pub struct IkModel {
    pub robot: Robot,
    pub config: TrainConfig,
    pub generator: Mlp<Float>,
    pub discriminator: Mlp<Float>,
    pub history: History,
}

impl IkModel {
    /// Fresh, untrained networks for `robot` (G: [3 + noise, hidden.., 2·dof], D: [3 + 2·dof,
    /// hidden.., 1]).
    pub fn new(robot: &Robot, config: &TrainConfig) -> Result<Self> {
        config.validate()?;
        let d = robot.dof();
        let act = Activation::LeakyRelu(config.leaky_slope);
        if config.canonical_yaw {
            check_yaw_symmetry(robot)?;
        }
        let c = config.cond_dim();
        let mut gs = vec![config.gen_cond_dim() + config.codes + config.noise_dim];
        gs.extend(&config.hidden);
        gs.push(2 * d);
        let mut ds = vec![c + 2 * d];
        ds.extend(&config.hidden);
        ds.push(1);
        let mut rg: Rng = stream(config.seed, 0, tag::INIT_GENERATOR);
        let mut rd: Rng = stream(config.seed, 0, tag::INIT_DISCRIMINATOR);
        Ok(IkModel {
            robot: robot.clone(),
            config: config.clone(),
            generator: Mlp::new(&gs, act, Activation::Identity, Init::He, &mut rg)?,
            discriminator: Mlp::new(&ds, act, Activation::Identity, Init::He, &mut rd)?,
            history: History::default(),
        })
    }

    pub fn dof(&self) -> usize {
        self.robot.dof()
    }

    pub fn noise_dim(&self) -> usize {
        self.config.noise_dim
    }

    /// Scale that maps positions to the network's input (1 / reach).
    pub fn x_scale(&self) -> f64 {
        1.0 / self.robot.reach()
    }

    /// Number of mode codes of the generator input (0 = noise only).
    pub fn codes(&self) -> usize {
        self.config.codes
    }

    /// Fills one generator input row: normalised target (turned into its azimuth frame with
    /// `canonical_yaw`), one-hot of code `sample % codes` (if the model has codes), then noise
    /// from `r`. Returns the azimuth φ the output's joint 1 is to be turned by.
    pub fn fill_input(&self, x: &[f64], sample: usize, r: &mut Rng, row: &mut [Float]) -> f64 {
        fill_row(row, x, self.x_scale(), &self.config, sample, r)
    }

    /// Raw generator samples: `n_samples` per target of `x` (N×3) → N×n_samples×dof, sample
    /// s of target i uses code `s % codes` and the noise stream (seed, i, s), so
    /// `n_samples >= codes` visits every code. Thread-count independent.
    /// Targets must lie in the geometry range (|coordinate| ≤ [`crate::limits::MAX_LENGTH`]):
    /// beyond it the f32 network input overflows and the samples would be NaN.
    pub fn predict(&self, x: &[f64], n_samples: usize, seed: u64) -> Result<Vec<f64>> {
        self.expect_target(Target::Position)?;
        crate::limits::check_coords("x", x)?;
        self.predict_cond(x, n_samples, seed)
    }

    /// [`IkModel::predict`] for a pose model: `poses` are the targets.
    pub fn predict_poses(&self, poses: &[Frame], n_samples: usize, seed: u64) -> Result<Vec<f64>> {
        self.expect_target(Target::Pose)?;
        let cd = self.config.cond_dim();
        let cond: Vec<f64> = poses.iter().flat_map(|f| pose_cond(f).into_iter().take(cd)).collect();
        crate::limits::check_coords("targets", &cond)?;
        self.predict_cond(&cond, n_samples, seed)
    }

    /// The target kind this model was trained for.
    pub fn target(&self) -> Target {
        self.config.target
    }

    /// A typed error when the model's target kind is not `kind`.
    pub fn expect_target(&self, kind: Target) -> Result<()> {
        if self.config.target == kind {
            return Ok(());
        }
        let (want, got) = match self.config.target {
            Target::Position => ("positions (N, 3)", "poses"),
            Target::Pose => ("poses (N, 4, 4) or (N, 7)", "positions"),
        };
        Err(Error::invalid("targets", format!("this model was trained on {want}; got {got}")))
    }

    /// Samples for conditioning vectors `cond` (N × cond_dim, positions unscaled).
    pub(crate) fn predict_cond(&self, x: &[f64], n_samples: usize, seed: u64) -> Result<Vec<f64>> {
        let cd = self.config.cond_dim();
        let n = crate::kinematics::check_batch("x", x, cd)?;
        if n_samples == 0 {
            return Err(Error::invalid("n_samples", "must be >= 1"));
        }
        let (din, dout, d) = (self.generator.input_dim(), self.generator.output_dim(), self.dof());
        crate::limits::check_count("n_samples", n_samples, crate::limits::MAX_SAMPLES)?;
        crate::limits::check_count("predict targets", n, crate::limits::MAX_TARGETS)?;
        let per_row = 4 * (din + dout) + 8 * d;
        crate::limits::check_bytes("predict", crate::limits::bytes_of(&[n, n_samples], per_row))?;
        // Blocks of whole targets, of about BLOCK_WORK multiply-adds: a bounded interval
        // (~50 ms) between cancellation checks, and bounded scratch memory.
        let block_rows = (BLOCK_WORK / self.generator.num_params().max(1)).clamp(1024, 1 << 16);
        let per_block = (block_rows / n_samples).max(1);
        let mut out = vec![0.0; n * n_samples * d];
        for (bi, ob) in out.chunks_mut(per_block * n_samples * d).enumerate() {
            crate::cancel::check("predict")?;
            let i0 = bi * per_block;
            let nt = ob.len() / (n_samples * d);
            self.predict_block(&x[cd * i0..cd * (i0 + nt)], i0, n_samples, seed, ob);
        }
        Ok(out)
    }

    /// Samples of targets `i0..` (conditioning rows `x`) into `out`.
    fn predict_block(&self, x: &[f64], i0: usize, n_samples: usize, seed: u64, out: &mut [f64]) {
        let cd = self.config.cond_dim();
        let (din, dout, d) = (self.generator.input_dim(), self.generator.output_dim(), self.dof());
        let rows = x.len() / cd * n_samples;
        // Inputs, network and decoding all run in fixed chunks of targets (each row's noise
        // depends only on (seed, target, sample)), so the result is thread-count independent.
        let mut input = vec![0.0 as Float; rows * din];
        let chunk = 512;
        input.par_chunks_mut(chunk * n_samples * din).enumerate().for_each(|(c, block)| {
            for (k, row) in block.chunks_exact_mut(din).enumerate() {
                let (i, s) = (c * chunk + k / n_samples, k % n_samples);
                let mut r = stream(seed ^ tag::PREDICT, (i0 + i) as u64, s as u64);
                self.fill_input(&x[cd * i..cd * (i + 1)], s, &mut r, row);
            }
        });
        let mut raw = vec![0.0 as Float; rows * dout];
        self.generator.predict_batch(&input, rows, &mut raw);
        let lim = self.robot.limits();
        out.par_chunks_mut(chunk * d).zip(raw.par_chunks(chunk * dout)).enumerate().for_each(
            |(c, (oc, rc))| {
                for (k, (o, r)) in oc.chunks_exact_mut(d).zip(rc.chunks_exact(dout)).enumerate() {
                    let i = (c * chunk + k) / n_samples;
                    decode_turned(r, azimuth(&self.config, &x[cd * i..cd * (i + 1)]), lim, o);
                }
            },
        );
    }
}

/// `canonical_yaw` needs joint 1 to turn the whole arm about the base z axis: FK(q + α·e₁) =
/// Rz(α)·FK(q), checked at a few configurations (to 1e-9 m / rad).
fn check_yaw_symmetry(robot: &Robot) -> Result<()> {
    let lim = robot.limits();
    let ok = robot.joint_types().first().is_some_and(|t| t.is_angle())
        && [0.2, 0.5, 0.8].iter().all(|&u| {
            let q: Vec<f64> = lim
                .iter()
                .enumerate()
                .map(|(j, l)| {
                    let (lo, hi) = (l[0].max(-3.0), l[1].min(3.0));
                    lo + (hi - lo) * ((u + 0.13 * j as f64) % 1.0)
                })
                .collect();
            let (a, alpha) = (robot.fk(&q), 0.7);
            let mut q2 = q.clone();
            q2[0] += alpha;
            let b = robot.fk(&q2);
            let rz = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), alpha);
            (rz * a.pos - b.pos).norm() < 1e-9 && (rz.matrix() * a.rot - b.rot).norm() < 1e-9
        });
    if ok {
        return Ok(());
    }
    Err(Error::Config {
        key: "canonical_yaw".into(),
        reason: format!(
            "needs joint 1 of robot {:?} to be revolute about the base z axis through the origin \
             (FK(q + a*e1) = Rz(a)*FK(q)); it is not",
            robot.name()
        ),
    })
}

/// Multiply-adds per block of [`IkModel::predict`] (between cancellation checks).
const BLOCK_WORK: usize = 1 << 30;
