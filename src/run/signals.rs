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

/// A crash in native code (a C plugin controller, MuJoCo, a Python extension, a stack
/// overflow) would end the process without a word; this prints one line first, then lets the
/// signal take its default course, so the process still dies of it (its exit status names
/// the signal) and nothing after the fault runs in a corrupted process. A log being written
/// keeps the chunks it completed (`NAME.incomplete-<pid>`, which `millsim report` reads).
/// For the command line only: a host program embedding the Python package keeps its own
/// handlers.
pub fn report_crashes() {
    extern "C" fn on_crash(signal: libc::c_int) {
        // One line: what happened, then what to suspect and where the log is.
        macro_rules! line {
            ($what:literal, $cause:literal) => {
                concat!(
                    "\nmillsim: ",
                    $what,
                    $cause,
                    "a plugin controller, MuJoCo or a Python extension",
                    "; a log being written keeps its complete chunks as ",
                    "NAME.incomplete-<pid> (millsim report reads it)\n"
                )
                .as_bytes()
            };
        }
        let message: &[u8] = match signal {
            libc::SIGSEGV => line!(
                "crashed: SIGSEGV (an invalid memory access, or a stack overflow)",
                " in native code: "
            ),
            libc::SIGBUS => line!("crashed: SIGBUS (a bad memory access)", " in native code: "),
            libc::SIGILL => line!(
                "crashed: SIGILL (an illegal instruction)",
                " in native code: "
            ),
            libc::SIGFPE => line!(
                "crashed: SIGFPE (an arithmetic fault, e.g. an integer division by zero)",
                " in native code: "
            ),
            _ => line!(
                "aborted (SIGABRT): by the error printed above if there is one (a failed \
                 memory allocation), else by native code calling abort(): ",
                ""
            ),
        };
        // SAFETY: write(2) and raise(3) are async-signal-safe; the message is static.
        unsafe {
            libc::write(2, message.as_ptr().cast(), message.len());
            // SA_RESETHAND restored the default action: the process dies of the signal.
            libc::raise(signal);
        }
    }
    for signal in [
        libc::SIGSEGV,
        libc::SIGBUS,
        libc::SIGILL,
        libc::SIGFPE,
        libc::SIGABRT,
    ] {
        // SAFETY: a zeroed sigaction is valid; the handler only calls async-signal-safe
        // functions; SA_ONSTACK uses the alternate stack std sets up for the main thread,
        // so a stack overflow can still be reported.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_crash as extern "C" fn(libc::c_int) as usize;
            action.sa_flags = libc::SA_RESETHAND | libc::SA_ONSTACK | libc::SA_NODEFER;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}
