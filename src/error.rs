//! The crate's one error type. Every variant carries the values that explain it, so the
//! message a user sees names what was wrong and where. The Python layer maps each variant to
//! one exception class (see `python/errors.rs`).

use std::path::PathBuf;

/// Result alias used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in ganpso_rs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An array or table has the wrong shape or length.
    #[error("{what}: expected shape {expected}, got {got}")]
    Shape { what: String, expected: String, got: String },
    /// A NaN or infinite number where a finite one is required.
    #[error("{what}: non-finite value {value} at index {index}")]
    NonFinite { what: String, index: usize, value: f64 },
    /// A value outside its valid range or otherwise invalid.
    #[error("{what}: {reason}")]
    InvalidValue { what: String, reason: String },
    /// A joint value outside the robot's joint limits.
    #[error("joint {joint}: value {value} outside limits [{min}, {max}]")]
    JointLimit { joint: usize, value: f64, min: f64, max: f64 },
    /// An unknown robot preset name.
    #[error("unknown robot preset {name:?}; valid presets: {valid}")]
    UnknownPreset { name: String, valid: String },
    /// A model, dataset or checkpoint file that is corrupt, truncated or foreign.
    #[error("{}: {reason}", path.display())]
    File { path: PathBuf, reason: String },
    /// An operating-system I/O failure.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A configuration key that is unknown or has a bad value.
    #[error("config {key:?}: {reason}")]
    Config { key: String, reason: String },
    /// An iterative method that did not converge where convergence was required.
    #[error("did not converge: {what}")]
    Convergence { what: String },
    /// A user callback (e.g. a Python objective) failed; the message is the callback's.
    #[error("callback failed: {0}")]
    Callback(String),
    /// A size above its stated limit or a request above the memory budget (`crate::limits`).
    #[error("{what}: {reason}")]
    Resource { what: String, reason: String },
    /// The work was cancelled (Ctrl-C) before it finished (`crate::cancel`).
    #[error("cancelled: {what}")]
    Cancelled { what: String },
}

impl Error {
    /// Shorthand for [`Error::InvalidValue`].
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidValue { what: what.into(), reason: reason.into() }
    }

    /// Shorthand for [`Error::Shape`].
    pub fn shape(what: impl Into<String>, expected: impl Into<String>, got: impl Into<String>) -> Self {
        Error::Shape { what: what.into(), expected: expected.into(), got: got.into() }
    }

    /// Shorthand for [`Error::File`].
    pub fn file(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::File { path: path.into(), reason: reason.into() }
    }
}

/// Checks that every value of `values` is finite; names the first offender.
pub fn ensure_finite(what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(Error::NonFinite { what: what.to_string(), index, value: values[index] }),
    }
}

/// Declares a unit enum whose variants have string names, and derives from those names
/// serde (de)serialisation, `FromStr` (an `InvalidValue` error naming `$what` and listing
/// the valid names), `name()` and `NAMES` — one definition for every string enum.
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident ($what:literal) {
            $($(#[$vmeta:meta])* $variant:ident = $s:literal),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
        $vis enum $name {
            $($(#[$vmeta])* #[serde(rename = $s)] $variant),+
        }

        impl $name {
            /// Every variant's name, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$($s),+];
            /// The variant's name (as in configs, the CLI and the Python API).
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $s),+
                }
            }
        }

        impl std::str::FromStr for $name {
            type Err = $crate::Error;
            fn from_str(s: &str) -> $crate::Result<Self> {
                match s {
                    $($s => Ok($name::$variant),)+
                    other => {
                        let valid: Vec<String> = Self::NAMES.iter().map(|n| format!("{n:?}")).collect();
                        Err($crate::Error::invalid(
                            $what,
                            format!("unknown {} {other:?}; valid: {}", $what, valid.join(", ")),
                        ))
                    }
                }
            }
        }
    };
}
pub(crate) use named_enum;
