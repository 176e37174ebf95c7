//! The one run-configuration schema (TOML): `robot`, `[dataset]`, `[train]`, `[eval]`. Read
//! by the CLI, and by `gp.sweep` through the bindings (its defaults come from
//! [`RunConfig::default`]). Every section is optional; the defaults reproduce the paper.

use crate::gan::TrainConfig;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A run configuration file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Robot: a preset name or a `.urdf` file.
    pub robot: String,
    /// URDF robots: first and last link of the chain, and folders for `package://` URIs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base_link: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tip_link: Option<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub package_dirs: Vec<std::path::PathBuf>,
    pub dataset: DatasetSection,
    pub train: TrainConfig,
    pub eval: EvalSection,
}

/// `[dataset]`: the training data generated when no `--data` file is given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetSection {
    pub n: usize,
    pub seed: u64,
    pub collision_free: bool,
}

/// `[eval]`: the held-out targets of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalSection {
    pub n: usize,
    pub seed: u64,
    pub n_solutions: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            robot: "paper-arm".into(),
            base_link: None,
            tip_link: None,
            package_dirs: Vec::new(),
            dataset: DatasetSection::default(),
            train: TrainConfig::default(),
            eval: EvalSection::default(),
        }
    }
}

impl Default for DatasetSection {
    fn default() -> Self {
        DatasetSection { n: 7200, seed: 0, collision_free: true }
    }
}

impl Default for EvalSection {
    fn default() -> Self {
        EvalSection { n: 1000, seed: 999, n_solutions: 8 }
    }
}

impl RunConfig {
    /// The robot this config names (a preset or a URDF with its options).
    pub fn robot_source(&self) -> crate::urdf::RobotSource {
        crate::urdf::RobotSource {
            robot: self.robot.clone(),
            base_link: self.base_link.clone(),
            tip_link: self.tip_link.clone(),
            package_dirs: self.package_dirs.clone(),
        }
    }

    /// Parses and validates TOML text; `origin` (usually the file name) is named in errors,
    /// beside the offending key (`train.epochs`, `epoch`, ...).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self> {
        let cfg: RunConfig = toml::from_str(text).map_err(|e| toml_error(&e, text, origin))?;
        cfg.train.validate().map_err(|e| match e {
            Error::Config { key, reason } => {
                Error::Config { key: format!("train.{key}"), reason: format!("{origin}: {reason}") }
            }
            other => other,
        })?;
        Ok(cfg)
    }

    /// Reads a run configuration file ([`RunConfig::from_toml_str`]).
    pub fn load(path: &Path) -> Result<Self> {
        let text = read(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// [`RunConfig::load`], or the defaults without a file.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self> {
        path.map_or_else(|| Ok(RunConfig::default()), Self::load)
    }
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })
}

/// A TOML error as a config error naming the key (`section.key`): the key on the line the
/// error points at, under its `[section]`, else the quoted name of the message.
fn toml_error(e: &toml::de::Error, text: &str, origin: &str) -> Error {
    let on_line = || {
        let start = e.span()?.start.min(text.len());
        let line_start = text.get(..start)?.rfind('\n').map_or(0, |i| i + 1);
        let line = text[line_start..].lines().next()?.trim();
        let key = line.split('=').next()?.trim().trim_matches(['[', ']']).trim().to_string();
        let section = text[..line_start].lines().rev().map(str::trim).find(|l| l.starts_with('['));
        let section = section.filter(|_| !line.starts_with('['));
        let prefix = section.map(|s| s.trim_matches(['[', ']']).trim().to_string() + ".");
        (!key.is_empty()).then(|| prefix.unwrap_or_default() + &key)
    };
    let quoted = || e.message().split('`').nth(1).map(str::to_string);
    let key = on_line().or_else(quoted).unwrap_or_else(|| "?".into());
    Error::Config { key, reason: format!("{origin}: {e}") }
}

/// A sweep file (TOML): a run configuration whose `[train]` is the base of every trial, plus
/// `[[trial]]` tables (`name`, `n_data` and `TrainConfig` fields overriding `[train]`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepFile {
    pub run: RunConfig,
    /// The trials as `gp.sweep` takes them: `[train]` as written, updated by each trial.
    pub trials: Vec<serde_json::Map<String, serde_json::Value>>,
}

impl SweepFile {
    /// Reads and checks a sweep file (the trials' own fields are checked per trial by the
    /// sweep, which reports a bad one in its row).
    pub fn load(path: &Path) -> Result<Self> {
        let text = read(path)?;
        let origin = path.display().to_string();
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| toml_error(&e, &text, &origin))?;
        let trials = table.remove("trial");
        let run = RunConfig::from_toml_str(&toml::to_string(&table).unwrap_or_default(), &origin)?;
        let as_json = |v: toml::Value| serde_json::to_value(v).unwrap_or_default();
        let base = table.get("train").cloned().map(as_json).and_then(|v| v.as_object().cloned());
        let bad = |why: &str| Error::Config { key: "trial".into(), reason: format!("{origin}: {why}") };
        let Some(toml::Value::Array(list)) = trials else {
            return Err(bad("needs [[trial]] tables"));
        };
        let mut out = Vec::with_capacity(list.len());
        for t in list {
            let serde_json::Value::Object(over) = as_json(t) else { return Err(bad("a trial is a table")) };
            let mut trial = base.clone().unwrap_or_default();
            trial.extend(over);
            out.push(trial);
        }
        Ok(SweepFile { run, trials: out })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_key_and_the_origin() {
        let e = RunConfig::from_toml_str("[train]\nepoch = 3\n", "x.toml").unwrap_err().to_string();
        assert!(e.contains("epoch") && e.contains("x.toml"), "{e}");
        let e = RunConfig::from_toml_str("[train]\nepochs = \"many\"\n", "x.toml").unwrap_err().to_string();
        assert!(e.contains("\"train.epochs\"") && e.contains("x.toml"), "{e}");
        let e =
            RunConfig::from_toml_str("robot = \"x\"\n[eval]\nn = -1\n", "y.toml").unwrap_err().to_string();
        assert!(e.contains("\"eval.n\"") && e.contains("y.toml"), "{e}");
        let e = RunConfig::from_toml_str("robots = 1\n", "z.toml").unwrap_err().to_string();
        assert!(e.contains("\"robots\"") && e.contains("z.toml"), "{e}");
        assert_eq!(RunConfig::from_toml_str("", "z").unwrap(), RunConfig::default());
    }
}
