//! Where a command writes (its standard output and error, or buffers in a
//! test) and the one error a command ends with: a message and its exit code.

use std::fmt;
use std::io::Write;

/// A command's two output streams.
pub struct Console<'a> {
    pub out: &'a mut dyn Write,
    pub err: &'a mut dyn Write,
}

impl Console<'_> {
    /// One line on the standard output. A closed stream is not an error of
    /// the command (its results are stored; what it prints is a summary).
    pub fn say(&mut self, line: fmt::Arguments) {
        let _ = self
            .out
            .write_fmt(line)
            .and_then(|_| self.out.write_all(b"\n"));
    }
    /// Text on the standard output, no newline added.
    pub fn put(&mut self, text: fmt::Arguments) {
        let _ = self.out.write_fmt(text);
    }
    /// One line on the standard error (warnings, progress).
    pub fn tell(&mut self, line: fmt::Arguments) {
        let _ = self
            .err
            .write_fmt(line)
            .and_then(|_| self.err.write_all(b"\n"));
    }
}

/// `say!(console, "...", args)`: a line on the standard output.
macro_rules! say {
    ($c:expr, $($t:tt)*) => { $c.say(format_args!($($t)*)) };
}
/// `tell!(console, "...", args)`: a line on the standard error.
macro_rules! tell {
    ($c:expr, $($t:tt)*) => { $c.tell(format_args!($($t)*)) };
}
pub(crate) use {say, tell};

/// Why a command stopped: the message a person reads (the binary prints it
/// after `error: `) and the exit code.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct Failure {
    /// 2: the input or the request is refused (a scenario error, flags
    /// that do not go together, a scene the preflight refuses); 1: the work
    /// failed (a run or a store that could not be written).
    pub code: u8,
    pub message: String,
}

impl Failure {
    /// Refused input (exit code 2).
    pub fn refused(message: impl fmt::Display) -> Self {
        Failure {
            code: 2,
            message: message.to_string(),
        }
    }
    /// Failed work (exit code 1).
    pub fn failed(message: impl fmt::Display) -> Self {
        Failure {
            code: 1,
            message: message.to_string(),
        }
    }
}

/// A command's result: its exit code when it did not fail (0, or 1 when
/// what it ran did not end as it should, e.g. a run not `done`, a rerun
/// that differs), or its [`Failure`].
pub type Outcome = Result<u8, Failure>;
