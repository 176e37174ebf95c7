//! The optimiser state of a training, kept so that it can be resumed bit-exactly.

use super::config::TrainConfig;
use crate::nn::{Adam, Float, Mlp};
use rayon::prelude::*;

/// Optimiser state, kept so that a training can be resumed bit-exactly.
#[derive(Clone, Debug)]
pub struct TrainState {
    pub epoch: usize,
    pub opt_g: Adam<Float>,
    pub opt_d: Adam<Float>,
    /// CRC-32 of the training data (`q` then `x`, f64 little-endian) of a checkpointed run;
    /// resuming with other data is refused. None outside checkpointing and in older files.
    pub data: Option<u32>,
    /// The generator's weights averaged over the fine-tuning steps (`TrainConfig::ema_decay`;
    /// every network's after one another, as the optimiser's moments), empty before the
    /// phase, without the average and in older files.
    pub ema: Vec<Float>,
}

impl TrainState {
    /// A fresh state (epoch 0, Adam with the config's learning rates and β1, β2 = 0.999).
    pub fn new(cfg: &TrainConfig) -> Self {
        TrainState {
            epoch: 0,
            opt_g: Adam::with_params(cfg.lr, cfg.beta1, 0.999, 1e-8),
            opt_d: Adam::with_params(cfg.lr_d.unwrap_or(cfg.lr), cfg.beta1, 0.999, 1e-8),
            data: None,
            ema: Vec::new(),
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

impl TrainState {
    /// One step of the weight average over `nets` with `decay`: begun from their weights when
    /// it is empty or of another size (the experts' split), else `avg ← decay · avg + (1 −
    /// decay) · w`, element by element (the same on any number of threads).
    pub fn average(&mut self, nets: &[Mlp<Float>], decay: f64) {
        let total: usize = nets.iter().map(Mlp::num_params).sum();
        if self.ema.len() != total {
            self.ema = nets.iter().flat_map(|n| n.params().iter().copied()).collect();
            return;
        }
        let (d, c) = (decay as Float, (1.0 - decay) as Float);
        let mut rest = &mut self.ema[..];
        for n in nets {
            let (a, r) = std::mem::take(&mut rest).split_at_mut(n.num_params());
            rest = r;
            a.par_chunks_mut(4096).zip(n.params().par_chunks(4096)).for_each(|(a, w)| {
                for (a, &w) in a.iter_mut().zip(w) {
                    *a = d * *a + c * w;
                }
            });
        }
    }

    /// Puts the average (when there is one of their size) into `nets`' weights.
    pub fn apply_average(&self, nets: &mut [Mlp<Float>]) -> crate::error::Result<()> {
        let total: usize = nets.iter().map(Mlp::num_params).sum();
        if self.ema.is_empty() || self.ema.len() != total {
            return Ok(());
        }
        let mut at = 0;
        for n in nets {
            let k = n.num_params();
            n.set_params_flat(&self.ema[at..at + k])?;
            at += k;
        }
        Ok(())
    }
}
