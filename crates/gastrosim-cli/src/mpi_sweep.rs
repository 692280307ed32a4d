//! `gastrosim sweep --mpi` under `mpirun -n N`: the points handed out one at a time to the
//! ranks as they become free, so that slow points do not hold the others back.
//!
//! Every rank plans the same sweep from the same file (the design is deterministic). Rank 0
//! locks the sweep folder, decides which points are left, and serves them from its main
//! thread, which polls for requests (an immediate probe, then a 2 ms sleep: it costs no core)
//! while a thread of its own runs points like every other rank. A rank asks for a point with
//! `[last finished point or −1, leaving]` (tag 1) and is answered with a point or −1 (tag 2);
//! it leaves when answered −1 or when it was interrupted. The point folders must be on a file
//! system all ranks share; the table is made by rank 0 from the folders alone, so it is the
//! same as a local sweep's.

use super::sweep::{announce, conclude, Options, Tally};
use super::{install_signal_handlers, Failure};
use gastrosim::run::RunOptions;
use gastrosim::sweep::Sweep;
use mpi::traits::*;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::Duration;

const REQUEST: i32 = 1;
const ASSIGN: i32 = 2;

fn bad(msg: String) -> Failure {
    Failure { code: 2, msg }
}

/// Run the sweep on the ranks of this MPI job.
pub fn sweep_on_ranks(o: &Options) -> Result<(), Failure> {
    let (universe, _threading) = mpi::initialize_with_threading(mpi::Threading::Funneled)
        .ok_or_else(|| Failure {
            code: 1,
            msg: "--mpi: MPI could not be initialised (run under mpirun, or without --mpi)".into(),
        })?;
    let world = universe.world();
    let (rank, size) = (world.rank(), world.size());
    let threads = o.threads.unwrap_or(1);
    // Every rank plans, and all go on only if all could: a rank's plan can differ (a file it
    // cannot see, a memory limit of its node). Rank 0 says why it refused; another rank that
    // refused says it with its rank.
    let planned = Sweep::read(o.spec, o.set, o.out);
    let mine = i32::from(planned.is_ok());
    let mut all = 0i32;
    world.all_reduce_into(&mine, &mut all, mpi::collective::SystemOperation::min());
    let sweep = match planned {
        Ok(s) if all == 1 => s,
        Err(e) if rank == 0 => return Err(bad(e.to_string())),
        Ok(_) if rank == 0 => {
            return Err(bad(
                "--mpi: another rank refused the sweep (its message above): every rank must see the files and have the memory".into(),
            ))
        }
        Err(e) => {
            eprintln!("error: rank {rank}: {e}");
            return Err(bad(String::new()));
        }
        Ok(_) => return Err(bad(String::new())),
    };
    let interrupt = gastrosim::simulation::Interrupt::new();
    install_signal_handlers(&interrupt);
    let opts = RunOptions {
        interrupt: Some(interrupt.clone()),
        max_memory_bytes: None,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Failure {
            code: 1,
            msg: format!("cannot start the worker threads: {e}"),
        })?;
    if rank != 0 {
        let root = world.process_at_rank(0);
        let mut last: i64 = -1;
        loop {
            let leaving = i64::from(interrupt.raised().is_some());
            root.send_with_tag(&[last, leaving][..], REQUEST);
            let (next, _) = root.receive_vec_with_tag::<i64>(ASSIGN);
            let Some(&i) = next.first().filter(|&&i| i >= 0 && leaving == 0) else {
                break;
            };
            pool.install(|| sweep.run_point(i as usize, &opts));
            last = i;
        }
        // Only rank 0 words the outcome.
        return match interrupt.raised() {
            Some(sig) => Err(Failure {
                code: 128 + sig as i32,
                msg: String::new(),
            }),
            None => Ok(()),
        };
    }
    // Rank 0 serves.
    let lock = sweep.prepare(o.fresh);
    let todo = match &lock {
        Ok(_) => sweep.todo(o.retry_failed),
        Err(_) => Vec::new(),
    };
    if lock.is_ok() {
        announce(
            &sweep,
            todo.len(),
            &format!("{size} MPI rank(s) × {threads} thread(s)"),
        );
    }
    let queue = Mutex::new(todo.iter().copied().collect::<VecDeque<usize>>());
    let next = || {
        if interrupt.raised().is_some() {
            return None;
        }
        queue.lock().unwrap_or_else(|e| e.into_inner()).pop_front()
    };
    let mut tally = Tally::new(todo.len());
    let local_done = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel();
    std::thread::scope(|s| {
        s.spawn(|| {
            while let Some(i) = next() {
                let outcome = pool.install(|| sweep.run_point(i, &opts));
                let _ = tx.send((i, outcome));
            }
            local_done.store(true, Ordering::SeqCst);
        });
        let mut active = size - 1;
        while active > 0 || !local_done.load(Ordering::SeqCst) {
            while let Ok((i, outcome)) = rx.try_recv() {
                tally.point(&sweep, i, &outcome);
            }
            match world
                .any_process()
                .immediate_matched_probe_with_tag(REQUEST)
            {
                Some(msg) => {
                    let (req, status) = msg.matched_receive_vec::<i64>();
                    let source = status.source_rank();
                    if let Some(&done) = req.first().filter(|&&d| d >= 0) {
                        if let Some((outcome, _)) = sweep.recorded(done as usize) {
                            tally.point(&sweep, done as usize, &outcome);
                        }
                    }
                    let leaving = req.get(1).is_some_and(|&l| l != 0);
                    let assign = if leaving { None } else { next() };
                    let answer = assign.map_or(-1, |i| i as i64);
                    world
                        .process_at_rank(source)
                        .send_with_tag(&[answer][..], ASSIGN);
                    if assign.is_none() {
                        active -= 1;
                    }
                }
                None => std::thread::sleep(Duration::from_millis(2)),
            }
        }
    });
    while let Ok((i, outcome)) = rx.try_recv() {
        tally.point(&sweep, i, &outcome);
    }
    tally.finish();
    lock.map_err(|e| bad(e.to_string()))?;
    conclude(&sweep, interrupt.raised())
}
