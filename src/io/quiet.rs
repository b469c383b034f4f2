//! Catching a third-party decoder's panics without printing them: a corrupt user file that
//! makes rawler or hdf5-pure panic becomes that file's one-line error, not a crash or a
//! backtrace on the terminal (and not a crash under libFuzzer, whose hook aborts on any panic
//! it sees).

use std::cell::{Cell, RefCell};
use std::fmt::Write as _;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Once;

static QUIET_DEPTH: AtomicUsize = AtomicUsize::new(0);
static HOOK: Once = Once::new();

thread_local! {
    static QUIET_HERE: Cell<bool> = const { Cell::new(false) };
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Installs (once) a panic hook that stays silent for panics on a thread
/// that is inside [`run_quietly`] (and on rayon worker threads while any such
/// call is running, since rawler decodes some formats in parallel); the
/// message is remembered instead. Other panics go to the previous hook.
fn install_quiet_hook() {
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let here = QUIET_HERE.with(|q| q.get());
            let worker = QUIET_DEPTH.load(Ordering::SeqCst) > 0 && rayon::current_thread_index().is_some();
            if here || worker {
                let mut msg = payload_message(info.payload());
                if let Some(loc) = info.location() {
                    let _ = write!(msg, " at {}:{}", loc.file(), loc.line());
                }
                LAST_PANIC.with(|l| *l.borrow_mut() = Some(msg));
            } else {
                previous(info);
            }
        }));
    });
}

fn payload_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// Runs `f`, catching any panic without printing it. On panic returns the
/// panic message.
pub fn run_quietly<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    install_quiet_hook();
    let was = QUIET_HERE.with(|q| q.replace(true));
    QUIET_DEPTH.fetch_add(1, Ordering::SeqCst);
    LAST_PANIC.with(|l| l.borrow_mut().take());
    let result = catch_unwind(AssertUnwindSafe(f));
    QUIET_DEPTH.fetch_sub(1, Ordering::SeqCst);
    QUIET_HERE.with(|q| q.set(was));
    result.map_err(|payload| {
        LAST_PANIC
            .with(|l| l.borrow_mut().take())
            .unwrap_or_else(|| payload_message(&*payload))
    })
}

/// The message of the last panic [`run_quietly`] silenced on this thread, taken (for a decoder
/// that catches its own panics and replaces their message).
pub fn take_last_panic() -> Option<String> {
    LAST_PANIC.with(|l| l.borrow_mut().take())
}
