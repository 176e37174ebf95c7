//! The conditional GAN of the paper: generator G(x, z) → q, discriminator D(x, q) → logit,
//! the training loop (Algorithm 1 and the GAN-PSO variant), metrics and model files.

mod checkpoint;
mod config;
mod evaluate;
mod metrics;
mod model;
mod train;

pub use checkpoint::{load, save, FORMAT_NAME, FORMAT_VERSION};
pub use config::{Mode, TrainConfig};
pub use evaluate::{evaluate, evaluate_with, Evaluation, Report};
pub use metrics::{
    branch_coverage, centroid_gap, collision_rate, error_stats, grmse_percent, joint_distance,
    position_errors, ErrorStats,
};
pub use model::{decode_q, encode_q, History, IkModel};
pub use train::{
    raw_errors, split_for_training, train, train_checkpointed, train_from, EpochReport, TrainState,
};

#[cfg(test)]
mod tests;
