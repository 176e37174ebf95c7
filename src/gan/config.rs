//! Training configuration (defaults from the paper's Table 2 and Algorithm 1).

use crate::refine::RefineConfig;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};

crate::error::named_enum! {
    /// Which recipe trains the generator.
    pub enum Mode("mode") {
        /// Plain conditional GAN (Algorithm 1).
        Gan = "gan",
        /// GAN-PSO (eqs. 37–39): the discriminator sees the refined W(G(z)) and the generator is
        /// pulled towards it.
        GanPso = "gan-pso",
    }
}

crate::error::named_enum! {
    /// What the generator is conditioned on.
    pub enum Target("target") {
        /// End-effector positions (N, 3): the orientation is free.
        Position = "position",
        /// Full poses: position plus orientation (the first two columns of R, a continuous
        /// rotation encoding without the quaternion's sign ambiguity).
        Pose = "pose",
    }
}

crate::error::named_enum! {
    /// The generator's hidden-layer activation (the discriminator keeps LeakyReLU).
    pub enum GeneratorActivation("generator_activation") {
        /// LeakyReLU with `leaky_slope`, He-initialised (the paper's; older models).
        LeakyRelu = "leaky_relu",
        /// tanh, Xavier-initialised: a smooth network, for the fine accuracy of pose targets.
        Tanh = "tanh",
    }
}

/// A config error for `key` unless `v` is finite and > 0.
fn pos(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::Config { key: key.into(), reason: format!("must be finite and > 0, got {v}") })
    }
}

/// A config error for `key` unless `v` is finite and >= 0.
fn nonneg(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::Config { key: key.into(), reason: format!("must be finite and >= 0, got {v}") })
    }
}

/// Generator inputs `wrist_input` adds: the shoulder-to-wrist vector (3), its length, and
/// its direction in the hand's frame (3).
pub(crate) const WRIST_FEATURES: usize = 7;

/// Generator inputs the lead stage gives the main network: the last joint's (cos, sin), the
/// shoulder-to-point vector (scaled by 1 / reach), its length (scaled), its direction in a
/// frame of the last joint's parent link, and that frame's first two columns (the hand's
/// rotation at last joint angle 0).
pub(crate) const LEAD_FEATURES: usize = 15;

/// Minibatch rows of the correction pass's fit (`correct_fit`).
pub(crate) const CORRECT_BATCH: usize = 256;
/// The correction pass's input width less its 2·d (cos, sin) columns: target position and
/// two rotation columns (9), position and rotation residuals (6); see `correct::input_dim`.
pub(crate) const CORRECT_INPUT_BASE: usize = 15;

/// Weights (and biases) of an MLP with these input, hidden and output widths.
fn mlp(din: usize, hidden: &[usize], dout: usize) -> usize {
    let ins = std::iter::once(din).chain(hidden.iter().copied());
    ins.zip(hidden.iter().copied().chain([dout])).map(|(a, b)| (a + 1) * b).sum()
}

/// Everything that defines a training run. Same config (incl. seed) → same model.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Passes over the training set (paper: 5 000).
    pub epochs: usize,
    /// Minibatch size m of Algorithm 1.
    pub batch_size: usize,
    pub seed: u64,
    /// Hidden widths of G and D (paper Table 2: 3 layers of 2⁶).
    pub hidden: Vec<usize>,
    /// LeakyReLU slope (paper: 0.1).
    pub leaky_slope: f64,
    /// The generator's hidden activation: `leaky_relu` (default; older models) or `tanh`.
    pub generator_activation: GeneratorActivation,
    /// Adam learning rate of the generator.
    pub lr: f64,
    /// Adam learning rate of the discriminator (None = `lr`).
    pub lr_d: Option<f64>,
    /// Adam β1 (0.5 is the usual GAN choice).
    pub beta1: f64,
    /// Dimension of the noise z.
    pub noise_dim: usize,
    /// Discrete mode codes appended (one-hot) to the generator input; each code is a
    /// hypothesis that specialises to one IK branch (multiple-choice learning). 0 = the
    /// paper's generator, which sees noise only.
    pub codes: usize,
    /// Weight of the winner-takes-all pull: for each real (x, q) the code whose sample is
    /// nearest to q is pulled towards it (squared wrapped angle, rad²). Needs `codes > 0`.
    pub wta_weight: f64,
    /// Discriminator steps k per generator step.
    pub d_steps: usize,
    pub mode: Mode,
    /// Weight of the adversarial (non-saturating, eq. 33) generator loss.
    pub adv_weight: f64,
    /// Weight of the FK-consistency loss ‖FK(G(x,z)) − x‖² / reach² (0 = the paper's recipe).
    pub fk_weight: f64,
    /// Weight of the pull towards W(G(z)) in gan-pso mode (squared wrapped angle, rad²).
    pub pull_weight: f64,
    /// Weight of the pull of every generated row towards one damped Gauss–Newton step on its
    /// own FK residual, `|Δq|²` (rad²) with `Δq = Jᵀ(JJᵀ + λ²I)⁻¹e` (a cheap W: the FK
    /// term's gradient preconditioned by the arm's Jacobian). 0 = off (older models: 0).
    pub newton_weight: f64,
    /// In gan-pso mode, whether the discriminator's fake samples are W(G(z)) (eq. 37) or G(z).
    pub d_sees_refined: bool,
    /// Fraction of each generator minibatch refined by the swarm in gan-pso mode (1 = all).
    pub refine_fraction: f64,
    /// Refinement W used in training (and by default in `solve`).
    pub refine: RefineConfig,
    /// Fraction of the dataset held out for validation.
    pub val_fraction: f64,
    /// Validation targets evaluated per epoch (raw generator error), at most the held-out set.
    pub val_samples: usize,
    /// Global gradient-norm clip per step (0 = off).
    pub grad_clip: f64,
    /// Target kind: positions (the paper) or full poses.
    pub target: Target,
    /// Pose targets: weight of the orientation part of the FK-consistency term,
    /// `fk_weight · rot_weight · |ω|²` with ω the rotation vector (rad) from the generated
    /// hand orientation to the target's (the position part is |Δp|² / reach²).
    pub rot_weight: f64,
    /// Learning-rate decay: epoch e trains with `lr · lr_decay^e` (both networks; 1 = constant).
    pub lr_decay: f64,
    /// The last `anneal_epochs` of `epochs` ramp the learning rates down linearly: epoch e
    /// of them trains at `(epochs − e) / (anneal_epochs + 1)` of the rate the schedule gives
    /// it, so the run ends on small steps (the generator's error settles where the step size
    /// had kept it wandering). At most `epochs`; 0 = off (older models: 0).
    pub anneal_epochs: usize,
    /// Weight of the self-collision term: the mean over generated rows of
    /// `(max(0, collision_margin − clearance) / reach)²` (0 = off; older models: 0).
    pub collision_weight: f64,
    /// Clearance (m) below which the collision term pushes a generated configuration away.
    pub collision_margin: f64,
    /// The last `late_collision_epochs` of `epochs` train the self-collision term at
    /// `late_collision_weight` instead of `collision_weight`: a network that has learnt the
    /// targets at a gentle weight is pushed harder out of contact at the end, which costs less
    /// accuracy and diversity than the harder weight throughout. At most `epochs`; 0 = off
    /// (older models: 0).
    pub late_collision_epochs: usize,
    /// The collision weight of those epochs (unused when `late_collision_epochs` is 0).
    pub late_collision_weight: f64,
    /// Weight of the joint-limit term: the mean over generated rows of `Σⱼ δⱼ²`, δⱼ the angle
    /// (rad) by which joint j's atan2 lies outside its limits (0 inside). The training
    /// losses see the unclamped angles and `predict` clamps them into the limits: without
    /// this term a row the FK term drove past a limit is clamped off its target. 0 = off
    /// (older models: 0).
    pub limit_weight: f64,
    /// The last `finetune_epochs` of `epochs` are a fine-tuning phase on accuracy: no
    /// adversarial term (the discriminator rests), the winner-takes-all pull at
    /// `finetune_wta_weight`, Adam restarted at `finetune_lr` (decaying by `lr_decay` from
    /// there). The FK and collision terms stay. 0 = off (older models: 0).
    pub finetune_epochs: usize,
    /// Generator learning rate at the start of the fine-tuning phase.
    pub finetune_lr: f64,
    /// Winner-takes-all weight in the fine-tuning phase (a little keeps the codes spread).
    pub finetune_wta_weight: f64,
    /// The last `wta_free_epochs` of the fine-tuning phase train without the winner-takes-all
    /// pull: by then the codes have spread, and pulling a code to the one dataset solution of
    /// each target (a 7-DoF arm has a curve of them) only costs accuracy. At most
    /// `finetune_epochs`; 0 = the pull throughout (older models: 0).
    pub wta_free_epochs: usize,
    /// Adam β1 of the generator in the fine-tuning phase (None = `beta1`; older models:
    /// None). The GAN phase's 0.5 damps momentum against the moving discriminator; a plain
    /// regression usually converges better at 0.9.
    pub finetune_beta1: Option<f64>,
    /// `newton_weight` in the fine-tuning phase (older models: 0).
    pub finetune_newton_weight: f64,
    /// Pose targets: columns of the rotation matrix in the conditioning vector, 2 (the
    /// continuous 6-D encoding; older models) or 3 (the third column too: the cross product
    /// of the first two, which a ReLU network would otherwise have to approximate).
    pub rot_columns: usize,
    /// The generator works in the target's own azimuth frame: the target is turned about the
    /// base z axis (joint 1's axis — the robot must have joint 1 turn about it) into the
    /// half-plane y = 0, x ≥ 0, and joint 1 comes out relative to the target's azimuth φ. IK
    /// is equivariant under that turn (q solves T ⇔ q + φ·e₁ solves Rz(φ)·T), so the network
    /// fits one slice of the workspace instead of all of it. False for older models.
    pub canonical_yaw: bool,
    /// With `canonical_yaw`: (cos φ, sin φ) are generator inputs too — for an arm whose
    /// joint 1 covers less than a turn, which configurations are in limits depends on φ.
    pub azimuth_input: bool,
    /// Pose targets: the generator works in the hand's own roll frame — the target's
    /// rotation is turned about the last joint's axis onto a reference that depends only on
    /// where that axis points, and the last joint comes out relative to the target's roll β
    /// (q solves T ⇔ q + β·eₙ solves T·S(β); the robot must have its last joint turn the hand
    /// about one axis of the hand's frame). False for older models.
    pub canonical_roll: bool,
    /// With `canonical_roll`: (cos β, sin β) are generator inputs too (last-joint limits
    /// narrower than a turn).
    pub roll_input: bool,
    /// The last `expert_epochs` of `epochs` train one generator network per mode code (an
    /// "expert"), each starting as a copy of the shared network at the first of them (Adam
    /// restarted there); `epochs` = from the start. A sample still runs through one network
    /// (the same time per sample), but each code gets the whole network instead of a share.
    /// Needs `codes >= 2`. 0 = one shared network throughout (older models: 0).
    pub expert_epochs: usize,
    /// At the end of training, renumber the mode codes by their raw accuracy: code 0 becomes
    /// the one with the smallest median position error on a fixed set of reachable targets,
    /// and so on (ties keep their order), so `predict(x, 1)` and the solver's first samples
    /// come from the most accurate code. The weights are permuted, not changed: code k
    /// computes what code `code_order[k]` did for the same input (bit for bit when the first
    /// hidden width is a multiple of 8, else to rounding); a sample's noise still follows its
    /// index, so figures over every code move by their noise, and ranking an ordered model
    /// again may reorder it. Checkpoints keep the training order (a resumed run reorders at
    /// its own end). Needs `codes >= 2`; false for older models.
    pub order_codes: bool,
    /// Pose targets: seven more generator inputs, the wrist seen from the shoulder: the vector
    /// from the shoulder (the point of joint 1's axis nearest joint 2's) to the wrist (the
    /// point of the last joint's axis nearest the joint before it's, fixed in the hand's
    /// frame), scaled by 1 / reach like the position, its length, and its direction in the
    /// hand's frame. Both points come from the kinematics; the length (what the elbow angle
    /// follows) and the direction (what the wrist joints follow) are a square root and a
    /// product the network would otherwise have to approximate. Needs revolute first two and
    /// last two joints; false for older models.
    pub wrist_input: bool,
    /// Pose targets: a two-stage generator. A lead network of these hidden widths gives the
    /// last joint's angle first (from the same input row); then the main network (`hidden`)
    /// gives the other joints from the row and where that angle puts the last joint's parent
    /// link: the point of the second-to-last joint's axis nearest the one before it (the
    /// Panda's O6, where joints 5 and 6 meet), the shoulder-to-point vector, its length and
    /// its direction in that link's frame ([`super::LeadPoint`]). On a redundant arm the
    /// last joint's angle chooses the place on the self-motion manifold, and the others are
    /// then a finite IK the main network solves for that angle, so the two agree instead of
    /// being guessed in one pass. Each network has its own copy per code with
    /// `expert_epochs`. Empty (one stage) for older models. Needs revolute first two and last
    /// three joints, the last one turning the hand about a fixed axis.
    pub lead_hidden: Vec<usize>,
    /// The fine-tuning phase keeps an exponential moving average of the generator's weights,
    /// `avg ← ema_decay⁴ · avg + (1 − ema_decay⁴) · w` after every fourth step (`EMA_EVERY`;
    /// a per-step decay of `ema_decay`), begun from the weights at the phase's first such
    /// step and again when the networks split into experts, and a
    /// finished run ends with the average as its generator. The average smooths out the
    /// wandering a nonzero step size keeps the weights in. In [0, 1); 0 = off (older models).
    pub ema_decay: f64,
    /// Pose targets: hidden widths of the correction pass (`super::correct`), a network that
    /// moves each decoded sample by a joint change computed from the target, the sample and
    /// the sample's own FK residual; fitted at the end of a finished run for
    /// `correct_epochs` epochs. Empty (no pass) for older models.
    pub correct_hidden: Vec<usize>,
    /// Epochs of the correction pass's fit (with `correct_hidden`; 0 without).
    pub correct_epochs: usize,
    /// The fit's Adam learning rate, decayed by `correct_lr_decay` per epoch.
    pub correct_lr: f64,
    pub correct_lr_decay: f64,
    /// The fit's self-collision term counts clearances below this (m; weighted as the
    /// training's `collision_weight` relative to `fk_weight`). Smaller than the training's
    /// `collision_margin`: a step of millimetres only needs to stay out of contact.
    pub correct_margin: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 5000,
            batch_size: 64,
            seed: 0,
            hidden: vec![64, 64, 64],
            leaky_slope: 0.1,
            generator_activation: GeneratorActivation::LeakyRelu,
            lr: 1e-3,
            lr_d: None,
            beta1: 0.5,
            noise_dim: 3,
            codes: 4,
            wta_weight: 10.0,
            d_steps: 1,
            mode: Mode::GanPso,
            adv_weight: 1.0,
            fk_weight: 1.0,
            pull_weight: 1.0,
            newton_weight: 0.0,
            d_sees_refined: true,
            refine_fraction: 0.25,
            refine: RefineConfig::default(),
            val_fraction: 0.1,
            val_samples: 500,
            grad_clip: 10.0,
            target: Target::Position,
            rot_weight: 1.0,
            lr_decay: 1.0,
            anneal_epochs: 0,
            collision_weight: 0.0,
            collision_margin: 0.01,
            late_collision_epochs: 0,
            late_collision_weight: 0.0,
            limit_weight: 0.0,
            finetune_epochs: 0,
            finetune_lr: 1e-3,
            finetune_wta_weight: 0.0,
            wta_free_epochs: 0,
            finetune_beta1: None,
            finetune_newton_weight: 0.0,
            rot_columns: 2,
            canonical_yaw: false,
            azimuth_input: true,
            canonical_roll: false,
            roll_input: true,
            expert_epochs: 0,
            order_codes: false,
            wrist_input: false,
            lead_hidden: Vec::new(),
            ema_decay: 0.0,
            correct_hidden: Vec::new(),
            correct_epochs: 0,
            correct_lr: 1e-3,
            correct_lr_decay: 0.9,
            correct_margin: 0.005,
        }
    }
}

impl TrainConfig {
    /// The paper's recipe as published: GAN-PSO (or `gan`), noise-only generator, no
    /// FK-consistency term, no mode codes. `TrainConfig::default()` adds this project's
    /// improvements (codes + winner-takes-all, FK term), which fix the mode collapse.
    pub fn paper(mode: Mode) -> Self {
        TrainConfig {
            mode,
            codes: 0,
            wta_weight: 0.0,
            fk_weight: 0.0,
            pull_weight: 10.0,
            refine_fraction: 1.0,
            ..TrainConfig::default()
        }
    }

    /// The generator's hidden activation (`generator_activation`, `leaky_slope`).
    pub(crate) fn generator_act(&self) -> crate::nn::Activation {
        match self.generator_activation {
            GeneratorActivation::LeakyRelu => crate::nn::Activation::LeakyRelu(self.leaky_slope),
            GeneratorActivation::Tanh => crate::nn::Activation::Tanh,
        }
    }

    /// The generator's initialisation: He for LeakyReLU, Xavier for tanh (whose slope at 0 is
    /// 1, so He's doubled variance would start its units near saturation).
    pub(crate) fn generator_init(&self) -> crate::nn::Init {
        match self.generator_activation {
            GeneratorActivation::LeakyRelu => crate::nn::Init::He,
            GeneratorActivation::Tanh => crate::nn::Init::Xavier,
        }
    }

    /// Length of the generator's conditioning vector: position (3), plus for pose targets
    /// `rot_columns` columns of the rotation (3 each).
    pub fn cond_dim(&self) -> usize {
        match self.target {
            Target::Position => 3,
            Target::Pose => 3 + 3 * self.rot_columns,
        }
    }

    /// Length of the generator's conditioning input: the conditioning vector, plus
    /// (cos φ, sin φ) of the target's azimuth with `canonical_yaw` and `azimuth_input`, and
    /// (cos β, sin β) of its roll with `canonical_roll` and `roll_input`, and the wrist's
    /// seven with `wrist_input`.
    pub fn gen_cond_dim(&self) -> usize {
        self.cond_dim()
            + if self.canonical_yaw && self.azimuth_input { 2 } else { 0 }
            + if self.canonical_roll && self.roll_input { 2 } else { 0 }
            + if self.wrist_input { WRIST_FEATURES } else { 0 }
    }

    /// Whether epoch `e` (0-based) is one of the last `k` of `epochs` (never for k = 0): the
    /// fine-tuning, pull-free and expert phases all end with the run.
    fn in_last(&self, k: usize, e: usize) -> bool {
        k > 0 && e + k >= self.epochs
    }

    /// Whether epoch `e` (0-based) is in the fine-tuning phase.
    pub fn in_finetune(&self, e: usize) -> bool {
        self.in_last(self.finetune_epochs, e)
    }

    /// The loss weights epoch `e` trains with: the config's own, or in the fine-tuning
    /// phase no adversarial term and the fine-tuning winner-takes-all weight (none in its
    /// last `wta_free_epochs`); its `collision_weight` is `late_collision_weight` in the last
    /// `late_collision_epochs`.
    pub fn for_epoch(&self, e: usize) -> TrainConfig {
        let mut c = self.clone();
        if self.in_last(self.late_collision_epochs, e) {
            c.collision_weight = self.late_collision_weight;
        }
        if !self.in_finetune(e) {
            return c;
        }
        let wta_free = self.in_last(self.wta_free_epochs, e);
        TrainConfig {
            adv_weight: 0.0,
            wta_weight: if wta_free { 0.0 } else { self.finetune_wta_weight },
            newton_weight: self.finetune_newton_weight,
            ..c
        }
    }

    /// The generator's Adam β1 in epoch `e`: `finetune_beta1` (else `beta1`) in the
    /// fine-tuning phase, `beta1` before it.
    pub fn beta1_g(&self, e: usize) -> f64 {
        match self.finetune_beta1 {
            Some(b) if self.in_finetune(e) => b,
            _ => self.beta1,
        }
    }

    /// The factor on epoch `e`'s learning rates: 1, or in the last `anneal_epochs` the
    /// linear ramp `(epochs − e) / (anneal_epochs + 1)`.
    pub fn anneal(&self, e: usize) -> f64 {
        if self.in_last(self.anneal_epochs, e) {
            self.epochs.saturating_sub(e) as f64 / (self.anneal_epochs + 1) as f64
        } else {
            1.0
        }
    }

    /// Whether epoch `e` (0-based) trains one generator network per code.
    pub fn in_experts(&self, e: usize) -> bool {
        self.in_last(self.expert_epochs, e)
    }

    /// Generator networks at the end of training (1, or `codes` with experts).
    pub fn generator_nets(&self) -> usize {
        if self.expert_epochs > 0 {
            self.codes.max(1)
        } else {
            1
        }
    }

    /// Generator rows per real sample in a training step (one per code).
    pub fn rows_per_sample(&self) -> usize {
        self.codes.max(1)
    }

    /// The sizes against `crate::limits` (widths, depth, noise, batch, epochs) and the
    /// memory of both networks with their Adam state and one minibatch's activations.
    fn check_limits(&self) -> Result<()> {
        use crate::limits::{self as l, check_count};
        check_count("hidden (layers)", self.hidden.len(), l::MAX_HIDDEN_LAYERS)?;
        for &w in &self.hidden {
            check_count("hidden (width)", w, l::MAX_HIDDEN_WIDTH)?;
        }
        check_count("lead_hidden (layers)", self.lead_hidden.len(), l::MAX_HIDDEN_LAYERS)?;
        for &w in &self.lead_hidden {
            check_count("lead_hidden (width)", w, l::MAX_HIDDEN_WIDTH)?;
        }
        check_count("noise_dim", self.noise_dim, l::MAX_NOISE_DIM)?;
        check_count("batch_size", self.batch_size, l::MAX_BATCH_SIZE)?;
        check_count("epochs", self.epochs, l::MAX_EPOCHS)?;
        check_count("d_steps", self.d_steps, l::MAX_ITERATIONS)?;
        check_count("val_samples", self.val_samples, l::MAX_DATASET)?;
        let din = 3 + self.codes.min(64) + self.noise_dim;
        let lead = !self.lead_hidden.is_empty();
        let main_in = din + if lead { LEAD_FEATURES } else { 0 };
        let weights = mlp(main_in, &self.hidden, 1) + if lead { mlp(din, &self.lead_hidden, 2) } else { 0 };
        let widest = self.hidden.iter().chain(&self.lead_hidden).copied().chain([main_in]).max().unwrap_or(1);
        // G and D, each with gradients and two Adam moments (f32), and with `ema_decay` the
        // average (counted for D too: an over-estimate); activations of a batch.
        let nets = 1 + self.generator_nets().min(64);
        let net = l::bytes_of(&[weights, nets], 4 * (4 + usize::from(self.ema_decay > 0.0)));
        let lead_layers = if lead { 2 * (self.lead_hidden.len() + 2) } else { 0 };
        let act = l::bytes_of(
            &[self.batch_size, self.rows_per_sample(), widest, 2 * (self.hidden.len() + 2) + lead_layers],
            4,
        );
        l::check_bytes("model", net.zip(act).and_then(|(a, b)| a.checked_add(b)))
    }

    /// The correction pass's fields: both or neither of `correct_hidden` and
    /// `correct_epochs`, pose targets only.
    fn check_correction(&self) -> Result<()> {
        use crate::limits::{self as l, check_count};
        let bad = |key: &str, reason: String| Err(Error::Config { key: key.into(), reason });
        check_count("correct_hidden (layers)", self.correct_hidden.len(), l::MAX_HIDDEN_LAYERS)?;
        for &w in &self.correct_hidden {
            check_count("correct_hidden (width)", w, l::MAX_HIDDEN_WIDTH)?;
        }
        check_count("correct_epochs", self.correct_epochs, l::MAX_EPOCHS)?;
        // The pass's weights with gradients and two Adam moments (f32), at the largest arm's
        // input and output widths (`correct::input_dim`), and one minibatch's activations.
        let dof = crate::kinematics::MAX_DOF;
        let weights = mlp(CORRECT_INPUT_BASE + 2 * dof, &self.correct_hidden, dof);
        let widest = self.correct_hidden.iter().copied().max().unwrap_or(0).max(CORRECT_INPUT_BASE + 2 * dof);
        let net = l::bytes_of(&[weights], 16);
        let act = l::bytes_of(&[CORRECT_BATCH, widest, 2 * (self.correct_hidden.len() + 2)], 4);
        l::check_bytes("correction pass (correct_hidden)", net.zip(act).and_then(|(a, b)| a.checked_add(b)))?;
        pos("correct_lr", self.correct_lr)?;
        nonneg("correct_margin", self.correct_margin)?;
        if self.correct_margin > l::MAX_LENGTH {
            return bad(
                "correct_margin",
                format!("must be <= {:e} m, got {}", l::MAX_LENGTH, self.correct_margin),
            );
        }
        if !(self.correct_lr_decay > 0.0 && self.correct_lr_decay <= 1.0) {
            return bad("correct_lr_decay", format!("must be in (0, 1], got {}", self.correct_lr_decay));
        }
        match (self.correct_hidden.is_empty(), self.correct_epochs == 0) {
            (true, true) => return Ok(()),
            (false, true) => return bad("correct_epochs", "correct_hidden needs correct_epochs >= 1".into()),
            (true, false) => return bad("correct_hidden", "correct_epochs needs the pass's widths".into()),
            (false, false) => {}
        }
        if self.correct_hidden.contains(&0) {
            return bad("correct_hidden", format!("no width may be 0, got {:?}", self.correct_hidden));
        }
        if self.target != Target::Pose {
            return bad(
                "correct_hidden",
                "the correction pass reads the pose residual: needs target = \"pose\"".into(),
            );
        }
        Ok(())
    }

    /// The fine-tuning and expert phases' fields.
    fn check_phases(&self) -> Result<()> {
        let bad = |key: &str, reason: String| Err(Error::Config { key: key.into(), reason });
        pos("finetune_lr", self.finetune_lr)?;
        if !(0.0..1.0).contains(&self.ema_decay) {
            return bad("ema_decay", format!("must be in [0, 1), got {}", self.ema_decay));
        }
        if self.ema_decay > 0.0 && self.finetune_epochs == 0 {
            return bad(
                "ema_decay",
                "the average is kept in the fine-tuning phase: needs finetune_epochs > 0".into(),
            );
        }
        nonneg("finetune_wta_weight", self.finetune_wta_weight)?;
        nonneg("finetune_newton_weight", self.finetune_newton_weight)?;
        if self.finetune_epochs >= self.epochs {
            return bad(
                "finetune_epochs",
                format!("must be < epochs ({}), got {}", self.epochs, self.finetune_epochs),
            );
        }
        if self.finetune_epochs > 0 && self.fk_weight == 0.0 {
            return bad(
                "finetune_epochs",
                "the fine-tuning phase trains the FK term: needs fk_weight > 0".into(),
            );
        }
        nonneg("late_collision_weight", self.late_collision_weight)?;
        if self.late_collision_epochs > self.epochs {
            return bad(
                "late_collision_epochs",
                format!("must be <= epochs ({}), got {}", self.epochs, self.late_collision_epochs),
            );
        }
        if self.anneal_epochs > self.epochs {
            return bad(
                "anneal_epochs",
                format!("must be <= epochs ({}), got {}", self.epochs, self.anneal_epochs),
            );
        }
        if self.wta_free_epochs > self.finetune_epochs {
            return bad(
                "wta_free_epochs",
                format!(
                    "must be <= finetune_epochs ({}): the pull is lifted only in the fine-tuning phase, got {}",
                    self.finetune_epochs, self.wta_free_epochs
                ),
            );
        }
        if self.expert_epochs > self.epochs {
            return bad(
                "expert_epochs",
                format!("must be <= epochs ({}), got {}", self.epochs, self.expert_epochs),
            );
        }
        if self.expert_epochs > 0 && self.codes < 2 {
            return bad(
                "expert_epochs",
                format!("one network per code needs codes >= 2, got {}", self.codes),
            );
        }
        if self.order_codes && self.codes < 2 {
            return bad("order_codes", format!("ordering the codes needs codes >= 2, got {}", self.codes));
        }
        if self.finetune_wta_weight > 0.0 && self.codes == 0 {
            return bad("finetune_wta_weight", "winner-takes-all needs codes > 0".into());
        }
        Ok(())
    }

    /// Checks every field; the error names the key.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, reason: String| Err(Error::Config { key: key.into(), reason });
        if self.epochs == 0 {
            return bad("epochs", "must be >= 1".into());
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1".into());
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", format!("needs at least one layer and no width 0, got {:?}", self.hidden));
        }
        if self.noise_dim == 0 {
            return bad("noise_dim", "must be >= 1".into());
        }
        if self.d_steps == 0 {
            return bad("d_steps", "must be >= 1".into());
        }
        self.check_limits()?;
        pos("lr", self.lr)?;
        if let Some(l) = self.lr_d {
            pos("lr_d", l)?;
        }
        nonneg("leaky_slope", self.leaky_slope)?;
        if self.leaky_slope > 1.0 {
            // A slope > 1 grows activations layer by layer (1e100 gave NaN predictions).
            return bad("leaky_slope", format!("must be in [0, 1], got {}", self.leaky_slope));
        }
        for (key, b) in [("beta1", Some(self.beta1)), ("finetune_beta1", self.finetune_beta1)] {
            match b {
                Some(b) if !(0.0..1.0).contains(&b) => {
                    return bad(key, format!("must be in [0, 1), got {b}"))
                }
                _ => {}
            }
        }
        nonneg("adv_weight", self.adv_weight)?;
        nonneg("fk_weight", self.fk_weight)?;
        nonneg("wta_weight", self.wta_weight)?;
        if self.codes > 64 {
            return bad("codes", format!("must be <= 64, got {}", self.codes));
        }
        if self.wta_weight > 0.0 && self.codes == 0 {
            return bad("wta_weight", "winner-takes-all needs codes > 0".into());
        }
        nonneg("pull_weight", self.pull_weight)?;
        nonneg("newton_weight", self.newton_weight)?;
        nonneg("grad_clip", self.grad_clip)?;
        nonneg("rot_weight", self.rot_weight)?;
        nonneg("collision_weight", self.collision_weight)?;
        nonneg("collision_margin", self.collision_margin)?;
        nonneg("limit_weight", self.limit_weight)?;
        if self.canonical_roll && self.target != Target::Pose {
            return bad("canonical_roll", "turns the hand's rotation: needs target = \"pose\"".into());
        }
        if self.wrist_input && self.target != Target::Pose {
            return bad(
                "wrist_input",
                "the wrist point needs the hand's rotation: needs target = \"pose\"".into(),
            );
        }
        if !self.lead_hidden.is_empty() {
            if self.target != Target::Pose {
                return bad(
                    "lead_hidden",
                    "the lead point needs the hand's rotation: needs target = \"pose\"".into(),
                );
            }
            if self.lead_hidden.contains(&0) {
                return bad("lead_hidden", format!("no width may be 0, got {:?}", self.lead_hidden));
            }
        }
        self.check_correction()?;
        if !(2..=3).contains(&self.rot_columns) {
            return bad("rot_columns", format!("must be 2 or 3, got {}", self.rot_columns));
        }
        self.check_phases()?;
        if !(self.lr_decay > 0.0 && self.lr_decay <= 1.0) {
            return bad("lr_decay", format!("must be in (0, 1], got {}", self.lr_decay));
        }
        if self.adv_weight + self.fk_weight + self.pull_weight + self.wta_weight + self.newton_weight == 0.0 {
            return bad("adv_weight", "all generator loss weights are 0".into());
        }
        if !(0.0..=1.0).contains(&self.refine_fraction) {
            return bad("refine_fraction", format!("must be in [0, 1], got {}", self.refine_fraction));
        }
        if !(0.0..0.9).contains(&self.val_fraction) {
            return bad("val_fraction", format!("must be in [0, 0.9), got {}", self.val_fraction));
        }
        self.refine.validate().map_err(|e| Error::Config { key: "refine".into(), reason: e.to_string() })
    }
}
