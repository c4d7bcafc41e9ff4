//! What Python sees of a failure: a refused sample as a TrackingError with its index, any
//! other error of the core as a ValueError with the core's message, and a panic as a
//! ValueError too, since no `except Exception` catches a PanicException.

use limbtrack_core::Error;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};

pyo3::create_exception!(
    _core,
    TrackingError,
    PyValueError,
    "A sample the tracker could not process; `sample` is its 0-based index since the tracker's first."
);

pub(crate) fn value_error(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A core error of a tracker that had processed `samples_seen` samples: a sample it refused,
/// the next one, as a TrackingError carrying that index; any other as a ValueError.
pub(crate) fn refusal(py: Python<'_>, e: Error, samples_seen: usize) -> PyResult<PyErr> {
    match e {
        Error::NotFinite { .. }
        | Error::NonIncreasingTime { .. }
        | Error::TimeGap { .. }
        | Error::NotPositiveDefinite { .. } => {
            let err = TrackingError::new_err(e.to_string());
            err.value(py).setattr("sample", samples_seen)?;
            Ok(err)
        }
        e => Ok(value_error(e)),
    }
}

thread_local! {
    /// Where the last panic on this thread happened, for the error that replaces it.
    static PANIC_LOCATION: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Runs a core call, turning a panic into the library's error: a panic is a bug, but a
/// Python caller (and the command line, which reports ValueError in one line) must get an
/// exception it handles, not a PanicException that no `except Exception` catches.
pub(crate) fn guarded<T>(call: impl FnOnce() -> Result<T, Error>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(call)) {
        Ok(result) => result.map_err(value_error),
        Err(payload) => Err(panic_error(payload)),
    }
}

pub(crate) fn panic_error(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let message = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    let location = PANIC_LOCATION.with(|l| l.borrow_mut().take()).map(|l| format!(" at {l}")).unwrap_or_default();
    PyValueError::new_err(format!(
        "internal error in limbtrack's core{location}: {message}; this is a bug: please report it with the \
         model and the recording that caused it"
    ))
}

/// Keeps the panic's location for [`panic_error`] instead of printing it: the error carries
/// it. RUST_BACKTRACE set keeps Rust's own report as well.
pub(crate) fn install_panic_hook() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let location = info.location().map(|l| format!("{}:{}", l.file(), l.line()));
        PANIC_LOCATION.with(|l| *l.borrow_mut() = location);
        if std::env::var_os("RUST_BACKTRACE").is_some() {
            default(info);
        }
    }));
}

pub(crate) fn input_error(message: String) -> PyErr {
    PyValueError::new_err(message)
}
