//! The paper's Algorithm 2: a swarm whose particles are training hyper-parameters — the
//! learning rate (searched as log10) and the hidden width — scored by the validation error
//! of a short training. The trainings of one swarm iteration run in parallel.

use crate::dataset::Dataset;
use crate::gan::{raw_errors, split_for_training, train, TrainConfig};
use crate::pso::{minimize, BatchFn, Bounds, PsoConfig};
use crate::robot::Robot;
use crate::{Error, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Mutex;

/// Search space and budget of [`tune`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneConfig {
    /// The swarm over (log10 lr, width); paper coefficients by default.
    pub pso: PsoConfig,
    /// Epochs of each trial training.
    pub epochs: usize,
    pub lr_min: f64,
    pub lr_max: f64,
    /// Hidden width range; the width is rounded to the nearest power of two (paper Table 2:
    /// 2^n for n = 2..10).
    pub width_min: usize,
    pub width_max: usize,
}

impl Default for TuneConfig {
    fn default() -> Self {
        TuneConfig {
            pso: PsoConfig { particles: 8, iterations: 4, ..PsoConfig::default() },
            epochs: 20,
            lr_min: 1e-4,
            lr_max: 1e-2,
            width_min: 16,
            width_max: 256,
        }
    }
}

/// One scored trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub lr: f64,
    pub width: usize,
    /// Mean raw-generator validation error (m).
    pub val_error: f64,
}

/// The best hyper-parameters found and every trial in evaluation order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TuneResult {
    pub best: Trial,
    pub trials: Vec<Trial>,
    /// Best fitness after each swarm iteration.
    pub history: Vec<f64>,
}

fn width_of(v: f64, lo: usize, hi: usize) -> usize {
    let p = v.clamp((lo as f64).log2(), (hi as f64).log2()).round();
    (2f64.powf(p) as usize).clamp(lo, hi)
}

impl TuneConfig {
    /// Checks the budget and the search ranges (the swarm settings are checked by the swarm).
    pub fn validate(&self) -> Result<()> {
        if self.epochs == 0 {
            return Err(Error::Config { key: "epochs".into(), reason: "must be >= 1".into() });
        }
        if !(self.lr_min > 0.0 && self.lr_min < self.lr_max && self.lr_max.is_finite()) {
            return Err(Error::Config {
                key: "lr_min".into(),
                reason: format!("need 0 < lr_min < lr_max, got {} and {}", self.lr_min, self.lr_max),
            });
        }
        crate::limits::check_count("width_max", self.width_max, crate::limits::MAX_HIDDEN_WIDTH)?;
        if !(self.width_min >= 1 && self.width_min <= self.width_max) {
            return Err(Error::Config {
                key: "width_min".into(),
                reason: format!(
                    "need 1 <= width_min <= width_max, got {} and {}",
                    self.width_min, self.width_max
                ),
            });
        }
        Ok(())
    }

    /// The swarm's box: (log10 lr, log2 width).
    pub fn bounds(&self) -> Result<Bounds> {
        self.validate()?;
        Bounds::new(
            vec![self.lr_min.log10(), (self.width_min as f64).log2()],
            vec![self.lr_max.log10(), (self.width_max as f64).log2()],
        )
    }

    /// A particle's position (log10 lr, log2 width) as (lr, width); the width is rounded to
    /// the nearest power of two inside the range.
    pub fn decode(&self, p: &[f64]) -> (f64, usize) {
        // Clamped into the range like the width (a position outside the box, e.g. from a
        // caller, must not decode to a learning rate the search never allowed).
        let e = p[0].clamp(self.lr_min.log10(), self.lr_max.log10());
        (10f64.powf(e), width_of(p[1], self.width_min, self.width_max))
    }
}

/// One trial of the tuner: `base` with learning rate `lr` and every hidden layer `width` wide,
/// trained for `epochs`, scored by the mean raw-generator error (m) on the validation part of
/// `data` (the same split and noise as [`tune`] uses). Depends only on its arguments.
pub fn score_trial(
    robot: &Robot,
    data: &Dataset,
    base: &TrainConfig,
    epochs: usize,
    lr: f64,
    width: usize,
) -> Result<Trial> {
    crate::cancel::check("tuner trial")?;
    let tc = TrainConfig { epochs, lr, hidden: vec![width; base.hidden.len()], ..base.clone() };
    tc.validate()?;
    let (_, val) = split_for_training(data, &tc)?;
    let m = train(robot, data, &tc, &mut |_| true)?;
    let n = tc.val_samples.min(val.len()).max(1);
    let e = raw_errors(&m, &val.x[..3 * n.min(val.len())], tc.seed)?;
    Ok(Trial { lr, width, val_error: e.iter().sum::<f64>() / e.len() as f64 })
}

/// Tunes `base`'s learning rate and hidden width (all hidden layers get the same width) on
/// `data`. Deterministic for a given seed: trial i's training depends only on its parameters.
/// [`crate::pso::Swarm`] + [`score_trial`] give the same run step by step (the Ray Tune
/// searcher of the Python package does exactly that).
pub fn tune(robot: &Robot, data: &Dataset, base: &TrainConfig, cfg: &TuneConfig) -> Result<TuneResult> {
    let bounds = cfg.bounds()?;
    base.validate()?;
    data.check_robot(robot)?;
    split_for_training(data, base)?;
    let trials = Mutex::new(Vec::<Trial>::new());
    let obj = BatchFn(|x: &[f64], _d: usize, out: &mut [f64]| -> Result<()> {
        let scored: Vec<Result<Trial>> = x
            .par_chunks(2)
            .map(|p| {
                let (lr, width) = cfg.decode(p);
                score_trial(robot, data, base, cfg.epochs, lr, width)
            })
            .collect();
        let mut t = trials.lock().unwrap();
        for (o, s) in out.iter_mut().zip(scored) {
            let s = s?;
            *o = s.val_error;
            t.push(s);
        }
        Ok(())
    });
    let res = minimize(&obj, &bounds, &cfg.pso, None)?;
    let trials = trials.into_inner().unwrap();
    let (lr, width) = cfg.decode(&res.best_x);
    let best = Trial { lr, width, val_error: res.best_cost };
    Ok(TuneResult { best, trials, history: res.history })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::preset;

    #[test]
    fn tuner_finds_a_better_setting_than_a_bad_one_and_is_deterministic() {
        let robot = preset("paper-arm").unwrap();
        let data = Dataset::generate(&robot, 1200, 0, true).unwrap();
        let base = TrainConfig { mode: crate::gan::Mode::Gan, val_samples: 100, ..TrainConfig::default() };
        let cfg = TuneConfig {
            pso: PsoConfig { particles: 4, iterations: 2, ..PsoConfig::default() },
            epochs: 3,
            ..TuneConfig::default()
        };
        let run = |t: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
                .install(|| tune(&robot, &data, &base, &cfg).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a, b);
        assert_eq!(a.trials.len(), 4 * 3);
        assert!(a.trials.iter().all(|t| t.val_error >= a.best.val_error));
        assert!(a.history.windows(2).all(|w| w[1] <= w[0]));
        // The best is at least as good as the worst trial by a clear margin.
        let worst = a.trials.iter().map(|t| t.val_error).fold(0.0, f64::max);
        assert!(a.best.val_error < worst);
        let bad = TuneConfig { lr_min: 1.0, lr_max: 0.1, ..cfg.clone() };
        assert!(tune(&robot, &data, &base, &bad).is_err());
    }

    #[test]
    fn decode_clamps_positions_outside_the_box_into_the_ranges() {
        // Fuzz find: (4.035, -9.3) decoded to lr 10843 (the width was already clamped).
        let c = TuneConfig::default();
        assert_eq!(c.decode(&[4.035, -9.3]), (10f64.powf(c.lr_max.log10()), c.width_min));
        let (lr, w) = c.decode(&[1e308, 1e308]);
        assert!(lr.is_finite() && (lr - c.lr_max).abs() <= 1e-15 && w == c.width_max);
        assert!((c.decode(&[-1e308, 5.0]).0 - c.lr_min).abs() <= 1e-18);
        // inside the box nothing changes
        assert_eq!(c.decode(&[-3.0, 5.0]), (10f64.powf(-3.0), 32));
    }
}
