//! One error type for the core, so every failure reaches the bindings as a message, never a panic.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A model file that cannot be read or describes an impossible chain.
    #[error("{0}")]
    Model(String),
    /// A caller-supplied value that is out of its domain (a parameter, a shape, a name).
    #[error("{0}")]
    Input(String),
    /// Sample `index` carries a value that is NaN or infinite.
    #[error("sample {index}: {what} is not finite ({value}); remove or interpolate the sample")]
    NotFinite { index: usize, what: String, value: f64 },
    /// Time stamps must grow strictly, since the process model needs a positive step.
    #[error("sample {index}: time {t} is not after the previous time {previous}; time must increase strictly")]
    NonIncreasingTime { index: usize, previous: f64, t: f64 },
    /// A gap in time so long that the process model's prediction over it overflows.
    #[error(
        "sample {index}: time jumps from {previous:?} s to {t:?} s, a gap too long for the process model to predict over (its covariance overflows); check the time column for a corrupted stamp or one in other units, or split the recording there"
    )]
    TimeGap { index: usize, previous: f64, t: f64 },
    /// A covariance or information matrix lost positive definiteness beyond the jitter recovery.
    #[error("{what} is not positive definite{context}; the estimate diverged (check the noise settings and the input units)")]
    NotPositiveDefinite { what: &'static str, context: String },
}

pub type Result<T> = std::result::Result<T, Error>;
