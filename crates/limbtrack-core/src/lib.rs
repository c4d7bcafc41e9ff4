//! limbtrack-core: human limb motion tracking from wearable IMUs on a DH kinematic chain, by
//! Gaussian message passing in information form with unscented transforms (Ruffaldi et al.,
//! "A novel approach to motion tracking with wearable sensors based on Probabilistic Graphical
//! Models") and a full-state UKF baseline.
//!
//! Conventions: SI units; states are per-joint blocks `[q, dq, ddq]` inside the estimators and
//! all q, all dq, all ddq at the edges (CSV layout); measurements are stacked per sensor in
//! model order, channels gyr, acc, mag, axes x, y, z.

pub mod anatomy;
pub mod error;
pub mod estimators;
pub mod gaussian;
pub mod imu;
pub mod kinematics;
pub mod layout;
pub mod linalg;
pub mod measurement;
pub mod model;
pub mod simulate;
pub mod text;
pub mod tracker;
pub mod turns;
pub mod unscented;

pub use error::{Error, Result};
pub use estimators::{Algorithm, Filter, FilterParams, Reapply, Schedule};
pub use measurement::MeasurementModel;
pub use model::Model;
pub use tracker::{Init, InitStd, Smoothing, Tracker};
