//! SIGINT and SIGTERM as requests to stop cleanly: the first one sets a flag that training
//! loops read between episodes (they then write a checkpoint and return); a second one ends
//! the process at once with 128 + the signal number, as a shell would report it.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::sync::OnceLock;

struct Flags {
    stop: Arc<AtomicBool>,
    which: Arc<AtomicUsize>,
}

static FLAGS: OnceLock<Flags> = OnceLock::new();

fn flags() -> &'static Flags {
    FLAGS.get_or_init(|| Flags {
        stop: Arc::new(AtomicBool::new(false)),
        which: Arc::new(AtomicUsize::new(0)),
    })
}

/// Installs the handlers (once, at program start). Without them, signals keep their default
/// action and [`requested`] stays `None`.
pub fn install() -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let f = flags();
        for sig in [SIGINT, SIGTERM] {
            // Registered first, so it sees the flag as it was before this signal: only a
            // second signal ends the process here.
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, f.stop.clone())?;
            signal_hook::flag::register_usize(sig, f.which.clone(), sig as usize)?;
            signal_hook::flag::register(sig, f.stop.clone())?;
        }
    }
    Ok(())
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

/// The name of a signal number, for messages.
pub fn name(signal: i32) -> &'static str {
    match signal {
        2 => "SIGINT",
        15 => "SIGTERM",
        _ => "a signal",
    }
}
