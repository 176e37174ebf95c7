//! The optimiser state of a training, kept so that it can be resumed bit-exactly.

use super::config::TrainConfig;
use crate::nn::{Adam, Float};

/// Optimiser state, kept so that a training can be resumed bit-exactly.
#[derive(Clone, Debug)]
pub struct TrainState {
    pub epoch: usize,
    pub opt_g: Adam<Float>,
    pub opt_d: Adam<Float>,
    /// CRC-32 of the training data (`q` then `x`, f64 little-endian) of a checkpointed run;
    /// resuming with other data is refused. None outside checkpointing and in older files.
    pub data: Option<u32>,
}

impl TrainState {
    /// A fresh state (epoch 0, Adam with the config's learning rates and β1, β2 = 0.999).
    pub fn new(cfg: &TrainConfig) -> Self {
        TrainState {
            epoch: 0,
            opt_g: Adam::with_params(cfg.lr, cfg.beta1, 0.999, 1e-8),
            opt_d: Adam::with_params(cfg.lr_d.unwrap_or(cfg.lr), cfg.beta1, 0.999, 1e-8),
            data: None,
        }
    }

    /// Sets both learning rates for epoch `e`: the config's rates times `lr_decay^e`; in the
    /// fine-tuning phase `finetune_lr` times `lr_decay^(e − its first epoch)`, the generator's
    /// Adam moments restarted on its first epoch with β1 = `cfg.beta1_g(e)` (the
    /// discriminator does not train then). Both times [`TrainConfig::anneal`] in the run's
    /// last `anneal_epochs`.
    pub fn schedule(&mut self, cfg: &TrainConfig, e: usize) {
        let decay = |k: usize| cfg.lr_decay.powi(k.min(i32::MAX as usize) as i32) * cfg.anneal(e);
        if cfg.in_finetune(e) {
            let first = cfg.epochs - cfg.finetune_epochs;
            if e == first {
                self.opt_g = Adam::with_params(cfg.finetune_lr, cfg.beta1_g(e), 0.999, 1e-8);
            }
            self.opt_g.lr = cfg.finetune_lr * decay(e - first);
            return;
        }
        let f = decay(e);
        self.opt_g.lr = cfg.lr * f;
        self.opt_d.lr = cfg.lr_d.unwrap_or(cfg.lr) * f;
    }
}
