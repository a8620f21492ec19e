//! Standard output and standard error without panics: a closed standard output (`asvm … | head`)
//! ends the program quietly with status 141 (128 + SIGPIPE, what a shell reports for `cat` or
//! `grep` in the same place); another error writing it is a one-line error with status 2; a
//! failing standard error is ignored.

use std::io::Write;

/// The exit status after the reader of standard output went away.
pub const BROKEN_PIPE_EXIT: i32 = 141;

/// Writes `s` to standard output (see the module doc for errors).
pub fn out(s: &str) {
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_all(s.as_bytes()).and_then(|()| o.flush()) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(BROKEN_PIPE_EXIT);
        }
        note(format_args!("asvm: error: standard output: {e}"));
        std::process::exit(2);
    }
}

/// Writes a line to standard error, ignoring failures.
pub fn note(args: std::fmt::Arguments) {
    let _ = writeln!(std::io::stderr(), "{args}");
}

/// `println!` to standard output through [`out`].
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => { $crate::stdio::out(&format!("{}\n", format_args!($($t)*))) };
}

/// `eprintln!` that never panics ([`note`]).
#[macro_export]
macro_rules! note {
    ($($t:tt)*) => { $crate::stdio::note(format_args!($($t)*)) };
}
