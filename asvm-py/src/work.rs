//! Long calls (training, simulation, model decode) run on a worker thread:
//!
//! - the GIL is released while it runs, so other Python threads go on;
//! - the calling thread wakes every [`POLL`] to run Python's signal handlers, so Ctrl-C raises
//!   `KeyboardInterrupt` at once; the worker is told to stop through a cancel flag, which the
//!   trainer checks before each QP solve (it then ends on its own, its result dropped);
//! - progress messages from the worker are handed to a Python callable on the calling thread;
//! - the worker has a stack of [`STACK`]: decoding a model of the standard capacity by value
//!   needs up to ~7 MB (N = 6, f64), more than a Python thread may have.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

/// The worker thread's stack.
pub const STACK: usize = 64 << 20;

/// How often the waiting thread checks for signals.
pub const POLL: Duration = Duration::from_millis(50);

enum Event<T> {
    Progress(String, String),
    Done(std::thread::Result<T>),
}

/// What the job is given: a cancel flag to pass to the trainer and a progress channel.
pub struct Reporter<T> {
    tx: Mutex<Sender<Event<T>>>,
    /// Set when the caller gave up (Ctrl-C, or the progress callable raised).
    pub cancel: Arc<AtomicBool>,
}

impl<T> Reporter<T> {
    /// Sends a progress message `(label, message)` to the caller's callable (if any).
    pub fn report(&self, label: &str, msg: String) {
        if let Ok(tx) = self.tx.lock() {
            let _ = tx.send(Event::Progress(label.to_string(), msg));
        }
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default()
}

/// Runs `job` on a worker thread with the GIL released and returns its result; Ctrl-C (or an
/// exception raised by `progress`) returns that exception at once and cancels the job.
pub fn run<T, F>(py: Python<'_>, progress: Option<&Bound<'_, PyAny>>, job: F) -> PyResult<T>
where
    T: Send + 'static,
    F: FnOnce(&Reporter<T>) -> T + Send + 'static,
{
    let cancel = Arc::new(AtomicBool::new(false));
    let (tx, rx) = channel::<Event<T>>();
    let reporter = Reporter { tx: Mutex::new(tx.clone()), cancel: cancel.clone() };
    std::thread::Builder::new()
        .name("asvm-worker".into())
        .stack_size(STACK)
        .spawn(move || {
            let r = catch_unwind(AssertUnwindSafe(|| job(&reporter)));
            let _ = tx.send(Event::Done(r));
        })
        .map_err(|e| PyRuntimeError::new_err(format!("cannot start a worker thread: {e}")))?;
    let rx = Mutex::new(rx);
    let give_up = |e: PyErr| {
        cancel.store(true, Ordering::Relaxed);
        Err(e)
    };
    loop {
        let ev = py.detach(|| match rx.lock() {
            Ok(r) => r.recv_timeout(POLL),
            Err(_) => Err(RecvTimeoutError::Disconnected),
        });
        match ev {
            Ok(Event::Progress(label, msg)) => {
                if let Some(cb) = progress {
                    if let Err(e) = cb.call1((label, msg)) {
                        return give_up(e);
                    }
                }
            }
            Ok(Event::Done(Ok(v))) => return Ok(v),
            Ok(Event::Done(Err(p))) => {
                return Err(PyRuntimeError::new_err(format!("asvm internal error (a bug): {}", panic_text(&*p))))
            }
            Err(RecvTimeoutError::Timeout) => {
                if let Err(e) = py.check_signals() {
                    return give_up(e);
                }
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(PyRuntimeError::new_err("asvm internal error (a bug): the worker ended without a result"))
            }
        }
    }
}
