//! Test fixtures shared by the tests of this layer and the layers above (solver,
//! trajectory): one dataset and one short training per test binary.

use super::*;
use crate::dataset::Dataset;
use crate::robot::preset;
use std::sync::OnceLock;

pub(crate) fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ganpso_gan_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

pub(crate) fn data() -> &'static Dataset {
    static D: OnceLock<Dataset> = OnceLock::new();
    D.get_or_init(|| Dataset::generate(&preset("paper-arm").unwrap(), 7200, 0, true).unwrap())
}

pub(crate) fn quick_cfg(epochs: usize, mode: Mode) -> TrainConfig {
    TrainConfig { epochs, mode, ..TrainConfig::default() }
}

/// A short GAN-PSO training shared by several tests.
pub(crate) fn trained() -> &'static IkModel {
    static M: OnceLock<IkModel> = OnceLock::new();
    M.get_or_init(|| {
        train(&preset("paper-arm").unwrap(), data(), &quick_cfg(30, Mode::GanPso), &mut |_| true).unwrap()
    })
}

/// An untrained pose-target model of a preset (one 8-wide hidden layer, plain GAN mode): its
/// seeds are poor, so a test of it exercises the polish, fallbacks and walks.
pub(crate) fn untrained_pose_model(robot: &str) -> IkModel {
    let cfg =
        TrainConfig { target: Target::Pose, mode: Mode::Gan, hidden: vec![8], ..TrainConfig::default() };
    IkModel::new(&preset(robot).unwrap(), &cfg).unwrap()
}
