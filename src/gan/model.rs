//! The trained IK model: conditional generator G(x, z) → q (and its discriminator), the
//! robot it belongs to, its config and training history.

use super::canon::{turned_pair, Canon, LeadPoint, Turn};
use super::config::{Target, TrainConfig, LEAD_FEATURES};
use super::generator::Generator;
use crate::kinematics::{wrap_angle, Frame};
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
    /// Mean position error (m) of the raw generator on the validation targets ([`raw_errors`](super::raw_errors):
    /// one sample per code of each; models trained before that measured code 0 alone).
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
    /// With `order_codes`: `code_order[k]` is the training-time number of what is now code
    /// k (empty: the codes were not reordered).
    #[serde(default)]
    pub code_order: Vec<usize>,
    /// With `order_codes`: the median raw position error (m) of each code (in the new order)
    /// on the targets it was ranked on, when it was ranked (training the model further does
    /// not update it).
    #[serde(default, with = "nan_as_null")]
    pub code_error_median: Vec<f64>,
    /// With the correction pass (`correct_hidden`): the median raw position error (m) of its
    /// fit's validation samples (every code's sample of up to 2 000 validation targets)
    /// before the fit (entry 0: the first pass alone) and after each of its epochs.
    #[serde(default, with = "nan_as_null")]
    pub correct_val_error_median: Vec<f64>,
    /// With the correction pass: its fit's mean loss over the training rows in each epoch
    /// (the FK term's pose error of the moved samples, reach units, plus the collision term).
    #[serde(default, with = "nan_as_null")]
    pub correct_loss: Vec<f64>,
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

/// Writes a generator input row: the conditioning vector `x` (position × `scale`), turned
/// into the canonical frame of `canon` ([`Canon::canonical`]), the (cos, sin) inputs of its
/// turn, one-hot(code % codes), standard-normal noise. Returns the turn that takes the
/// generator's output back to the robot's frame.
#[inline]
pub(crate) fn fill_row(
    row: &mut [Float],
    x: &[f64],
    scale: f64,
    canon: &Canon,
    codes: usize,
    code: usize,
    r: &mut Rng,
) -> Turn {
    let mut c = x.len();
    let turn = if canon.active() {
        let mut t = [0.0; 12];
        let turn = canon.canonical(x, &mut t);
        write_cond(row, &t[..c], scale);
        c += canon.write_extra(turn, &t[..c], scale, &mut row[c..]);
        turn
    } else {
        write_cond(row, x, scale);
        Turn::default()
    };
    if codes > 0 {
        let oh = &mut row[c..c + codes];
        oh.fill(0.0);
        oh[code % codes] = 1.0;
    }
    for v in row[c + codes..].iter_mut() {
        *v = normal(r) as Float;
    }
    turn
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

/// An angle `a` in (−π, π] moved by a whole turn when that puts it inside the limits `l`
/// (a joint whose range reaches past ±π, like the Panda's joint 6 up to 3.75 rad: its values
/// above π come out of atan2 as a − 2π), else left as it is — inside or outside.
#[inline]
fn angle_turned_in(a: f64, l: [f64; 2]) -> f64 {
    const TAU: f64 = std::f64::consts::TAU;
    if a < l[0] && a + TAU <= l[1] {
        a + TAU
    } else if a > l[1] && a - TAU >= l[0] {
        a - TAU
    } else {
        a
    }
}

/// [`angle_turned_in`], then an angle still outside the limits put at the limit nearer to it
/// round the circle (3.8 rad on the Panda's joint 6, read as 3.8 − 2π, at 3.75, not at its
/// lower limit −0.02).
#[inline]
pub(crate) fn angle_into(a: f64, l: [f64; 2]) -> f64 {
    let a = angle_turned_in(a, l);
    if a >= l[0] && a <= l[1] {
        a
    } else if wrap_angle(a - l[0]).abs() <= wrap_angle(a - l[1]).abs() {
        l[0]
    } else {
        l[1]
    }
}

/// Joint angles from raw (cos, sin) pairs, put into the joint limits ([`angle_into`]). It
/// knows no robot, so it takes no Euler flip ([`IkModel::predict`] does).
#[inline]
pub fn decode_q(raw: &[Float], limits: &[[f64; 2]], out: &mut [f64]) {
    decode_turned(raw, Turn::default(), limits, &[], out);
}

/// [`decode_q`] of a generator row in the canonical frame of `turn` (its pairs turned as by
/// [`turn_output`] before they are read), taking the Euler flips `flips` ([`flip_into`]).
#[inline]
pub(crate) fn decode_turned(
    raw: &[Float],
    turn: Turn,
    limits: &[[f64; 2]],
    flips: &[usize],
    out: &mut [f64],
) {
    decode_with(raw, turn, limits, flips, out, angle_into);
}

/// Whether angle `a` lies inside the limits `l`, or does after a whole turn.
#[inline]
fn inside(a: f64, l: [f64; 2]) -> bool {
    let a = angle_turned_in(a, l);
    a >= l[0] && a <= l[1]
}

/// The Euler flip of the triple `t` (angles in (−π, π]) when one of its angles lies outside
/// its limits `l` and all three flipped ones lie inside: the same hand pose (the robot's
/// kinematics, checked by [`super::canon::euler_flips`]) inside the limits instead of a
/// clamped one off the target. Otherwise `t` stays as it is.
#[inline]
fn flip_into(t: &mut [f64], l: &[[f64; 2]]) {
    if t.iter().zip(l).all(|(&a, &l)| inside(a, l)) {
        return;
    }
    let mut f = [t[0], t[1], t[2]];
    super::canon::flip(&mut f);
    if f.iter().zip(l).all(|(&a, &l)| inside(a, l)) {
        t.copy_from_slice(&f);
    }
}

/// [`decode_turned`] with `into(angle, limits)` putting each angle into its limits.
#[inline]
fn decode_with(
    raw: &[Float],
    turn: Turn,
    limits: &[[f64; 2]],
    flips: &[usize],
    out: &mut [f64],
    into: fn(f64, [f64; 2]) -> f64,
) {
    let last = limits.len() - 1;
    for (j, o) in out.iter_mut().enumerate().take(limits.len()) {
        let (mut c, mut s) = (raw[2 * j], raw[2 * j + 1]);
        if j == 0 {
            (c, s) = turned_pair(c, s, turn.yaw);
        }
        if j == last {
            (c, s) = turned_pair(c, s, turn.roll);
        }
        *o = (s as f64).atan2(c as f64);
    }
    for &k in flips {
        flip_into(&mut out[k..k + 3], &limits[k..k + 3]);
    }
    for (o, l) in out.iter_mut().zip(limits) {
        *o = into(*o, *l);
    }
}

/// A generator with its robot; what `train` returns and `solve` uses.
#[derive(Clone, Debug)]
pub struct IkModel {
    pub robot: Robot,
    pub config: TrainConfig,
    /// One network for every code, or one per code after an expert phase.
    pub generator: Generator,
    pub discriminator: Mlp<Float>,
    pub history: History,
    /// The turns of the generator's input and output (from the config and the robot).
    pub(crate) canon: Canon,
    /// The correction pass (`TrainConfig::correct_hidden`), once fitted.
    pub corrector: Option<Mlp<Float>>,
}

impl IkModel {
    /// Fresh, untrained networks for `robot` (G: [3 + noise, hidden.., 2·dof], D: [3 + 2·dof,
    /// hidden.., 1]).
    pub fn new(robot: &Robot, config: &TrainConfig) -> Result<Self> {
        config.validate()?;
        let d = robot.dof();
        let act = Activation::LeakyRelu(config.leaky_slope);
        let canon = Canon::new(robot, config)?;
        let c = config.cond_dim();
        let mut gs = vec![config.gen_cond_dim() + config.codes + config.noise_dim];
        gs.extend(&config.hidden);
        gs.push(2 * d);
        let mut ds = vec![c + 2 * d];
        ds.extend(&config.hidden);
        ds.push(1);
        let mut rg: Rng = stream(config.seed, 0, tag::INIT_GENERATOR);
        let mut rd: Rng = stream(config.seed, 0, tag::INIT_DISCRIMINATOR);
        let gen_net = |sizes: &[usize], r: &mut Rng| {
            Mlp::new(sizes, config.generator_act(), Activation::Identity, config.generator_init(), r)
        };
        let generator = if config.lead_hidden.is_empty() {
            Generator::shared(gen_net(&gs, &mut rg)?)
        } else {
            let point = LeadPoint::of(robot).ok_or_else(|| Error::Config {
                key: "lead_hidden".into(),
                reason: format!(
                    "needs the first two and the last three joints of robot {:?} to be revolute, \
                     the last one turning the hand about a fixed axis; they are not",
                    robot.name()
                ),
            })?;
            let mut ls = vec![gs[0]];
            ls.extend(&config.lead_hidden);
            ls.push(2);
            let (last, main_out) = (gs.len() - 1, 2 * d - 2);
            gs[0] += LEAD_FEATURES;
            gs[last] = main_out;
            let main = gen_net(&gs, &mut rg)?;
            let lead = gen_net(&ls, &mut stream(config.seed, 1, tag::INIT_GENERATOR))?;
            Generator::with_lead(vec![main], vec![lead], point)
        };
        Ok(IkModel {
            robot: robot.clone(),
            config: config.clone(),
            generator,
            discriminator: Mlp::new(&ds, act, Activation::Identity, Init::He, &mut rd)?,
            history: History::default(),
            canon,
            corrector: None,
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

    /// Fills one generator input row: normalised target (turned into its canonical frame
    /// with `canonical_yaw` / `canonical_roll`), one-hot of code `sample % codes` (if the model
    /// has codes), then noise from `r`. Returns the turn the output is to be turned back by.
    pub(crate) fn fill_input(&self, x: &[f64], sample: usize, r: &mut Rng, row: &mut [Float]) -> Turn {
        fill_row(row, x, self.x_scale(), &self.canon, self.config.codes, sample, r)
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
    /// With the correction pass (`TrainConfig::correct_hidden`) the samples are the corrected
    /// ones; [`IkModel::predict_poses_first_pass`] gives them before it.
    pub fn predict_poses(&self, poses: &[Frame], n_samples: usize, seed: u64) -> Result<Vec<f64>> {
        self.predict_poses_decoded(poses, n_samples, seed, angle_into, true)
    }

    /// [`IkModel::predict_poses`] without the correction pass: the generator's decoded samples
    /// (the same as `predict_poses` for a model without the pass).
    pub fn predict_poses_first_pass(&self, poses: &[Frame], n_samples: usize, seed: u64) -> Result<Vec<f64>> {
        self.predict_poses_decoded(poses, n_samples, seed, angle_into, false)
    }

    /// [`IkModel::predict_poses`] decoding by `into` ([`decode_with`]).
    fn predict_poses_decoded(
        &self,
        poses: &[Frame],
        n_samples: usize,
        seed: u64,
        into: fn(f64, [f64; 2]) -> f64,
        pass: bool,
    ) -> Result<Vec<f64>> {
        self.expect_target(Target::Pose)?;
        let cd = self.config.cond_dim();
        let cond: Vec<f64> = poses.iter().flat_map(|f| pose_cond(f).into_iter().take(cd)).collect();
        crate::limits::check_coords("targets", &cond)?;
        self.predict_decoded(&cond, n_samples, seed, into, pass)
    }

    /// Drops the correction pass and its history rows: the pass belongs to the generator it
    /// was fitted to (a model file whose history records a pass must hold it).
    pub(crate) fn drop_correction(&mut self) {
        self.corrector = None;
        self.history.correct_val_error_median.clear();
        self.history.correct_loss.clear();
    }

    /// The target kind this model was trained for.
    pub fn target(&self) -> Target {
        self.config.target
    }

    /// This model with `robot`'s collision model (link radii, allowed pairs, ground,
    /// obstacles) in place of its own: the solver then avoids the new scene. The kinematics
    /// — DH table or joints, limits, base, tool, reach — must be the model's own, else a typed
    /// error names the first that differs (the networks were trained on them).
    pub fn with_robot(&self, robot: &Robot) -> Result<IkModel> {
        let (a, b) = (self.robot.spec(), robot.spec());
        let differs = [
            ("convention differs", a.convention == b.convention),
            ("DH table differs", a.dh == b.dh),
            ("joints differ", a.joints == b.joints),
            ("joint limits differ", a.limits == b.limits),
            ("base transform differs", a.base == b.base),
            ("tool transform differs", a.tool == b.tool),
            ("reach differs", a.reach == b.reach),
        ]
        .into_iter()
        .find(|(_, same)| !same);
        if let Some((what, _)) = differs {
            return Err(Error::invalid(
                "robot",
                format!(
                    "its {what} from the model's ({}): only the collision model (link radii, \
                     allowed pairs, ground, obstacles) may change",
                    self.robot.name()
                ),
            ));
        }
        // The input/output turns (`canon`) depend on the kinematics only: kept.
        Ok(IkModel { robot: robot.clone(), ..self.clone() })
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
        self.predict_decoded(x, n_samples, seed, angle_into, true)
    }

    /// [`IkModel::predict_poses`] with the angles as the network gave them, only moved by a
    /// whole turn into the limits ([`angle_turned_in`]) or by an Euler flip ([`flip_into`]),
    /// not clamped: [`angle_into`] of each angle gives `predict_poses`' rows (same seed), and
    /// the rows it changes are the ones decoding clamped, still outside the limits after the
    /// turn and the flip.
    pub(crate) fn predict_poses_unclamped(
        &self,
        poses: &[Frame],
        n_samples: usize,
        seed: u64,
    ) -> Result<Vec<f64>> {
        self.predict_poses_decoded(poses, n_samples, seed, angle_turned_in, false)
    }

    /// [`IkModel::predict_cond`] decoding by `into` ([`decode_with`]), then with `pass` the
    /// correction pass (when the model has one).
    fn predict_decoded(
        &self,
        x: &[f64],
        n_samples: usize,
        seed: u64,
        into: fn(f64, [f64; 2]) -> f64,
        pass: bool,
    ) -> Result<Vec<f64>> {
        let cd = self.config.cond_dim();
        let n = crate::kinematics::check_batch("x", x, cd)?;
        if n_samples == 0 {
            return Err(Error::invalid("n_samples", "must be >= 1"));
        }
        let (din, dout, d) = (self.generator.input_dim(), self.generator.output_dim(), self.dof());
        crate::limits::check_count("n_samples", n_samples, crate::limits::MAX_SAMPLES)?;
        crate::limits::check_count("predict targets", n, crate::limits::MAX_TARGETS)?;
        // The pass's inputs and outputs (f32) and the guard's first-pass error (f64).
        let pass_row = if self.corrector.is_some() { 4 * (super::correct::input_dim(d) + d) + 8 } else { 0 };
        let per_row = 4 * (din + dout) + 8 * d + pass_row;
        crate::limits::check_bytes("predict", crate::limits::bytes_of(&[n, n_samples], per_row))?;
        // Blocks of whole targets, of about BLOCK_WORK multiply-adds: a bounded interval
        // (~50 ms) between cancellation checks, and bounded scratch memory.
        let block_rows = (BLOCK_WORK / self.generator.params_per_sample().max(1)).clamp(1024, 1 << 16);
        let per_block = (block_rows / n_samples).max(1);
        let mut out = vec![0.0; n * n_samples * d];
        for (bi, ob) in out.chunks_mut(per_block * n_samples * d).enumerate() {
            crate::cancel::check("predict")?;
            let i0 = bi * per_block;
            let nt = ob.len() / (n_samples * d);
            let xb = &x[cd * i0..cd * (i0 + nt)];
            self.predict_block(xb, i0, n_samples, seed, into, ob);
            if let (true, Some(net)) = (pass, &self.corrector) {
                super::correct::apply_rows(net, &self.robot, xb, cd, n_samples, ob, true);
            }
        }
        Ok(out)
    }

    /// Samples of targets `i0..` (conditioning rows `x`) into `out`.
    fn predict_block(
        &self,
        x: &[f64],
        i0: usize,
        n_samples: usize,
        seed: u64,
        into: fn(f64, [f64; 2]) -> f64,
        out: &mut [f64],
    ) {
        let cd = self.config.cond_dim();
        let (din, dout, d) = (self.generator.input_dim(), self.generator.output_dim(), self.dof());
        let rows = x.len() / cd * n_samples;
        // Inputs, network and decoding all run in fixed chunks of targets (each row's noise
        // depends only on (seed, target, sample)), so the result is thread-count independent.
        let mut input = vec![0.0 as Float; rows * din];
        let mut turns = vec![Turn::default(); rows];
        let chunk = 512;
        input
            .par_chunks_mut(chunk * n_samples * din)
            .zip(turns.par_chunks_mut(chunk * n_samples))
            .enumerate()
            .for_each(|(c, (block, tb))| {
                for (k, (row, t)) in block.chunks_exact_mut(din).zip(tb.iter_mut()).enumerate() {
                    let (i, s) = (c * chunk + k / n_samples, k % n_samples);
                    let mut r = stream(seed ^ tag::PREDICT, (i0 + i) as u64, s as u64);
                    *t = self.fill_input(&x[cd * i..cd * (i + 1)], s, &mut r, row);
                }
            });
        let mut raw = vec![0.0 as Float; rows * dout];
        self.generator.predict_rows(&input, rows, |k| k % n_samples, &mut raw);
        let lim = self.robot.limits();
        out.par_chunks_mut(chunk * d)
            .zip(raw.par_chunks(chunk * dout))
            .zip(turns.par_chunks(chunk))
            .for_each(|((oc, rc), tc)| {
                for ((o, r), t) in oc.chunks_exact_mut(d).zip(rc.chunks_exact(dout)).zip(tc) {
                    decode_with(r, *t, lim, self.canon.flips(), o, into);
                }
            });
    }
}

/// Multiply-adds per block of [`IkModel::predict`] (between cancellation checks).
const BLOCK_WORK: usize = 1 << 30;
