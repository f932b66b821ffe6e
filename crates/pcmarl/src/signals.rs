//! SIGINT, SIGTERM and SIGHUP (a closed terminal or ssh session) as requests to stop cleanly:
//! while a training loop runs ([`Training`]), the first one sets a flag that the loop reads
//! between episodes (it then writes a checkpoint and returns); a second one ends the process at
//! once with 128 + the signal number, as a shell would report it. Outside training (loading a
//! checkpoint, building a run, between a grid's runs) nothing is in flight that a checkpoint
//! would keep, so the first signal ends the process at once.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::sync::{Mutex, OnceLock};

struct Flags {
    stop: Arc<AtomicBool>,
    which: Arc<AtomicUsize>,
    /// True while no training loop runs: a signal then ends the process at once.
    idle: Arc<AtomicBool>,
    /// Training loops running in this process (`idle` is set under this lock).
    loops: Mutex<usize>,
}

static FLAGS: OnceLock<Flags> = OnceLock::new();

fn flags() -> &'static Flags {
    FLAGS.get_or_init(|| Flags {
        stop: Arc::new(AtomicBool::new(false)),
        which: Arc::new(AtomicUsize::new(0)),
        idle: Arc::new(AtomicBool::new(true)),
        loops: Mutex::new(0),
    })
}

/// Installs the handlers (once, at program start). Without them, signals keep their default
/// action and [`requested`] stays `None`.
pub fn install() -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        let f = flags();
        for sig in [SIGINT, SIGTERM, SIGHUP] {
            // Registered first, so it sees the flag as it was before this signal: only a
            // second signal ends the process here.
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, f.stop.clone())?;
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, f.idle.clone())?;
            signal_hook::flag::register_usize(sig, f.which.clone(), sig as usize)?;
            signal_hook::flag::register(sig, f.stop.clone())?;
        }
    }
    Ok(())
}

/// A training loop in progress: while one is alive, signals are deferred to the loop (see the
/// module's doc). Loops of several threads (a grid's jobs) each hold one.
pub struct Training(());

impl Training {
    /// Marks a training loop as running until the guard is dropped.
    pub fn begin() -> Training {
        let f = flags();
        let mut loops = f.loops.lock().unwrap_or_else(|e| e.into_inner());
        *loops += 1;
        f.idle.store(false, Ordering::SeqCst);
        Training(())
    }
}

impl Drop for Training {
    fn drop(&mut self) {
        let f = flags();
        let mut loops = f.loops.lock().unwrap_or_else(|e| e.into_inner());
        *loops -= 1;
        f.idle.store(*loops == 0, Ordering::SeqCst);
    }
}

/// The signal that asked to stop, if one did.
pub fn requested() -> Option<i32> {
    let f = flags();
    f.stop
        .load(Ordering::SeqCst)
        .then(|| f.which.load(Ordering::SeqCst) as i32)
}

/// Asks every training loop of this process to stop as if `signal` had arrived (for tests and
/// for callers that stop work themselves).
pub fn request(signal: i32) {
    let f = flags();
    f.which.store(signal as usize, Ordering::SeqCst);
    f.stop.store(true, Ordering::SeqCst);
}

/// Forgets a stop request, before a run of a process that goes on after an interrupted one
/// (the Python bindings: a `KeyboardInterrupt` caught, then another `train`).
pub fn clear() {
    let f = flags();
    f.stop.store(false, Ordering::SeqCst);
    f.which.store(0, Ordering::SeqCst);
}

/// The name of a signal number, for messages.
pub fn name(signal: i32) -> &'static str {
    match signal {
        1 => "SIGHUP",
        2 => "SIGINT",
        15 => "SIGTERM",
        _ => "a signal",
    }
}
