//! A request to stop a run at the next step boundary (a signal, a Python Ctrl-C): the loop
//! ends with [`super::Status::Interrupted`] after writing what an ending run writes.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// A shared flag holding the number of the signal that asked the run to stop (0: none).
/// Cheap to clone; setting it is async-signal-safe (one atomic store).
#[derive(Debug, Clone, Default)]
pub struct Interrupt(Arc<AtomicUsize>);

impl Interrupt {
    /// A flag that is not raised.
    pub fn new() -> Self {
        Self::default()
    }
    /// Ask the run to stop, naming the cause (a signal number; any nonzero code).
    pub fn raise(&self, signal: usize) {
        self.0.store(signal.max(1), Ordering::SeqCst);
    }
    /// The cause, once raised.
    pub fn raised(&self) -> Option<usize> {
        match self.0.load(Ordering::SeqCst) {
            0 => None,
            s => Some(s),
        }
    }
    /// The atomic itself, for a signal handler to store the signal number into.
    pub fn flag(&self) -> Arc<AtomicUsize> {
        self.0.clone()
    }
}

/// The usual name of a signal number (for messages).
pub fn signal_name(signal: usize) -> String {
    match signal {
        1 => "SIGHUP".into(),
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}
