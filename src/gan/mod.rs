//! The conditional GAN of the paper: generator G(x, z) → q, discriminator D(x, q) → logit,
//! the training loop (Algorithm 1 and the GAN-PSO variant), metrics and model files.

mod batch;
mod canon;
mod checkpoint;
mod config;
mod correct;
mod correct_fit;
mod generator;
mod losses;
mod model;
mod state;
mod train;

pub use canon::encode_q;
pub use canon::LeadPoint;
pub use checkpoint::{from_bytes, load, save, to_bytes, FORMAT_NAME, FORMAT_VERSION};
pub use config::{GeneratorActivation, Mode, Target, TrainConfig};
pub use generator::{GenCache, GenGrads, GenWorkspace, Generator};
pub(crate) use model::{angle_into, decode_turned};
pub use model::{decode_q, pose_cond, History, IkModel};
pub use state::TrainState;
pub use train::{
    fit_correction, order_codes, raw_errors, split_for_training, train, train_checkpointed, train_from,
    train_resumable, Checkpointing, EpochReport, CODE_ORDER_TARGETS,
};

#[cfg(test)]
mod correct_tests;
#[cfg(test)]
pub(crate) mod testing;
#[cfg(test)]
mod tests;
