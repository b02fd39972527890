//! Long calls and errors.
//!
//! A long call ([`interruptible`]) runs on a worker thread that does not
//! hold the GIL, so other Python threads go on. The calling thread waits
//! for it without the GIL too, waking every [`POLL`] to run Python's
//! signal handlers (`Python::check_signals`): on Ctrl-C (a
//! `KeyboardInterrupt` raised by the handler) it sets the cancel flag that
//! the solver checks once per stage and the Monte Carlo once per trial,
//! waits for the worker to stop, and raises the `KeyboardInterrupt`.
//!
//! The libraries' errors become `ValueError` (bad input, the library's own
//! message), `MemoryError` (the machine has not the memory a table needs,
//! or the allocator refused it), `RuntimeError` (a numerical or internal
//! failure) or `KeyboardInterrupt`. A panic is caught ([`guard`]) and raised as a
//! `RuntimeError`: it never crosses into Python.

use pyo3::exceptions::{
    PyKeyboardInterrupt, PyMemoryError, PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

/// How often the waiting thread checks for Ctrl-C.
pub const POLL: Duration = Duration::from_millis(50);

/// A failure of a call, before it becomes a Python exception.
#[derive(Debug)]
pub enum Failure {
    /// Bad input: `ValueError` with this message.
    Input(String),
    /// A numerical or internal failure: `RuntimeError`.
    Internal(String),
    /// An argument of the wrong type: `TypeError`.
    Type(String),
    /// Memory ran short (the machine's, or a process limit): `MemoryError`.
    Memory(String),
    /// Stopped by the cancel flag.
    Interrupted,
}

impl Failure {
    /// Bad input with this message.
    pub fn input(msg: impl Into<String>) -> Failure {
        Failure::Input(msg.into())
    }
    /// The Python exception.
    pub fn into_pyerr(self) -> PyErr {
        match self {
            Failure::Input(m) => PyValueError::new_err(m),
            Failure::Internal(m) => PyRuntimeError::new_err(m),
            Failure::Memory(m) => PyMemoryError::new_err(m),
            Failure::Type(m) => PyTypeError::new_err(m),
            Failure::Interrupted => PyKeyboardInterrupt::new_err("interrupted"),
        }
    }
}

impl From<voi::Error> for Failure {
    fn from(e: voi::Error) -> Self {
        if matches!(e, voi::Error::Interrupted) {
            Failure::Interrupted
        } else if matches!(e, voi::Error::TooLarge { .. }) {
            Failure::Memory(e.to_string())
        } else if e.is_input_error() {
            Failure::Input(e.to_string())
        } else {
            Failure::Internal(e.to_string())
        }
    }
}

impl From<voi_solvers::SolverError> for Failure {
    fn from(e: voi_solvers::SolverError) -> Self {
        match e {
            voi_solvers::SolverError::Interrupted => Failure::Interrupted,
            voi_solvers::SolverError::Core(c) => c.into(),
            e if e.is_out_of_memory() => Failure::Memory(e.to_string()),
            e if e.is_input_error() => Failure::Input(e.to_string()),
            e => Failure::Internal(e.to_string()),
        }
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> Self {
        f.into_pyerr()
    }
}

/// Runs `f`, turning a panic into [`Failure::Internal`].
pub fn guard<T>(f: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            Err(Failure::Internal(format!(
                "internal error (a bug in voi; please report it): {what}"
            )))
        }
    }
}

/// Runs `work` on a worker thread without the GIL while this thread polls
/// for Ctrl-C every [`POLL`]; `work` gets the cancel flag to hand to the
/// library. On `KeyboardInterrupt` (or any exception a signal handler
/// raises) the flag is set, the worker is waited for and the exception is
/// raised.
pub fn interruptible<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce(&Arc<AtomicBool>) -> Result<T, Failure> + Send,
{
    let cancel = Arc::new(AtomicBool::new(false));
    std::thread::scope(|s| {
        let (tx, mut rx) = mpsc::channel::<()>();
        let flag = cancel.clone();
        let worker = s.spawn(move || {
            let r = guard(|| work(&flag));
            let _ = tx.send(());
            r
        });
        let mut signal: Option<PyErr> = None;
        loop {
            // Wait without the GIL; the receiver goes in and comes back
            // (it is not Sync, so it cannot be borrowed across).
            let (done, back) = py.detach(move || {
                let d = rx.recv_timeout(POLL);
                (d, rx)
            });
            rx = back;
            if !matches!(done, Err(RecvTimeoutError::Timeout)) {
                break;
            }
            if signal.is_none() {
                if let Err(e) = py.check_signals() {
                    cancel.store(true, Ordering::SeqCst);
                    signal = Some(e);
                }
            }
        }
        let result = worker
            .join()
            .unwrap_or_else(|_| Err(Failure::Internal("internal error: worker panicked".into())));
        match (signal, result) {
            (Some(e), Err(Failure::Interrupted)) => Err(e),
            // A signal that came too late to stop the work: the result
            // stands and the exception is raised all the same, as Python
            // would after any other call.
            (Some(e), _) => Err(e),
            (None, r) => r.map_err(Failure::into_pyerr),
        }
    })
}
