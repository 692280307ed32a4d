//! Long Rust work without the GIL, interruptible by Ctrl-C.
//!
//! Python runs its signal handlers only on the thread that holds the GIL, between bytecodes.
//! The work therefore runs on a scoped thread while this thread waits without the GIL and,
//! every 50 ms, takes it back to run the handlers (`check_signals`). On Ctrl-C the work's
//! [`Interrupt`] is raised (a run stops at its next step boundary and writes its final
//! outputs, as `gastrosim run` does on SIGINT), the work is awaited, and `KeyboardInterrupt`
//! is raised in Python.

use gastrosim::simulation::Interrupt;
use pyo3::prelude::*;
use std::time::Duration;

/// How often the waiting thread looks at Python's signals.
const POLL: Duration = Duration::from_millis(50);

/// SIGINT, as the interrupt records it.
const SIGINT: usize = 2;

/// Run `work` (given the interrupt it must honour) without the GIL; Ctrl-C raises the
/// interrupt, waits for `work` to return and raises `KeyboardInterrupt`.
pub fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&Interrupt) -> T + Send,
) -> PyResult<T> {
    let interrupt = Interrupt::new();
    let (result, signal) = std::thread::scope(|scope| {
        let handle = scope.spawn(|| work(&interrupt));
        let mut signal = None;
        while !handle.is_finished() {
            py.detach(|| {
                let start = std::time::Instant::now();
                while !handle.is_finished() && start.elapsed() < POLL {
                    std::thread::sleep(Duration::from_millis(2));
                }
            });
            if signal.is_none() {
                if let Err(e) = py.check_signals() {
                    interrupt.raise(SIGINT);
                    signal = Some(e);
                }
            }
        }
        let result = py.detach(|| handle.join());
        (result, signal)
    });
    let value = match result {
        Ok(v) => v,
        Err(panic) => std::panic::resume_unwind(panic),
    };
    match signal {
        Some(e) => Err(e),
        None => Ok(value),
    }
}
