//! Printing to standard output without panicking on a closed pipe.
//!
//! Every command's `println!` and `print!` (the crate's own macros, defined
//! here) go through [`Stdout`].

/// Standard output that a closed pipe (`rfa solve plate | head`) silences
/// instead of panicking: the command still finishes its work (its journal
/// and recording intact) and exits as it would have.
pub struct Stdout;

impl std::io::Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match std::io::stdout().write(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(buf.len()),
            other => other,
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match std::io::stdout().flush() {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            other => other,
        }
    }
}

// Every print of the commands goes through `Stdout` (std's panic on a closed pipe).
macro_rules! println {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!($crate::stdout::Stdout, $($t)*);
    }};
}
macro_rules! print {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!($crate::stdout::Stdout, $($t)*);
    }};
}
