//! Ctrl-C and SIGTERM, and the process settings a run wants before the interpreter starts.

use std::sync::atomic::{AtomicBool, Ordering};

pub fn interrupt_flag() -> &'static AtomicBool {
    static FLAG: AtomicBool = AtomicBool::new(false);
    &FLAG
}

/// Ctrl-C and SIGTERM set [`interrupt_flag`]: the loop stops before its next step and the
/// log is finished. A second signal exits at once (the log then loses its open chunk).
pub fn install_interrupt_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let installed = ctrlc::set_handler(|| {
            if interrupt_flag().swap(true, Ordering::SeqCst) {
                eprintln!("millsim: interrupted again: exiting now, the log is not finished");
                std::process::exit(130);
            }
            eprintln!(
                "\nmillsim: interrupted: finishing the step and the log (interrupt again to quit at once)"
            );
        });
        if let Err(e) = installed {
            eprintln!(
                "millsim: warning: no Ctrl-C handler ({e}): an interrupt will not finish the log"
            );
        }
    });
}

/// numpy's OpenBLAS starts a thread pool whose idle threads spin (perf: 11-14% of a run's
/// CPU in `blas_thread_server`), taking the second core from the log writer. MuJoCo steps
/// single-threaded and the plant adapter's numpy calls are on 6-vectors, so the pool buys
/// nothing here. Set before the interpreter starts (OpenBLAS reads it when numpy is
/// imported) and before any thread is spawned; a value the user set is kept.
pub fn single_threaded_blas() {
    if std::env::var_os("OPENBLAS_NUM_THREADS").is_none() {
        std::env::set_var("OPENBLAS_NUM_THREADS", "1");
    }
}
