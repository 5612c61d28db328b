//! The one mapping from an error to what the user sees and the exit code, for every
//! subcommand alike:
//!
//! | exit | when |
//! |---|---|
//! | 0 | success, or the output pipe was closed early (`plant inspect dump ... \| head`) |
//! | 2 | the user's input is wrong: a command-line value, a fleet file, a fault plan, a file that is not a recording of ours |
//! | 1 | anything else: a process of the run died, an I/O failure writing output, a bug |
//! | 3 | the run reached its time limit with trips unfinished: the scenario cannot finish |
//! | 128 + N | the run was stopped by signal N |
//!
//! It is decided by the error's type (anywhere in its chain of causes), never by its
//! text.

use std::process::ExitCode;

use plant::launch::{BadArgument, Stopped};
use plant::recording::reader::ReadError;
use shared::input::InputError;
use shared::policy::UnknownPolicy;

/// What an error means for the user.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The output pipe was closed by its reader: not an error of ours.
    ClosedPipe,
    /// The run stopped before its end.
    Stopped(Stopped),
    /// The user's input is wrong.
    BadInput,
    /// Anything else.
    Failure,
}

impl Verdict {
    pub fn of(e: &anyhow::Error) -> Verdict {
        for cause in e.chain() {
            if cause
                .downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            {
                return Verdict::ClosedPipe;
            }
            if let Some(s) = cause.downcast_ref::<Stopped>() {
                return Verdict::Stopped(*s);
            }
            if cause.is::<BadArgument>()
                || cause.is::<InputError>()
                || cause.is::<ReadError>()
                || cause.is::<UnknownPolicy>()
            {
                return Verdict::BadInput;
            }
        }
        Verdict::Failure
    }

    pub fn exit_code(self) -> u8 {
        match self {
            Verdict::ClosedPipe => 0,
            Verdict::BadInput => 2,
            Verdict::Stopped(Stopped::Signalled(sig)) => 128u8.saturating_add(sig as u8),
            Verdict::Stopped(Stopped::NodeFailed) | Verdict::Failure => 1,
            Verdict::Stopped(Stopped::Unfinished { .. }) => 3,
        }
    }
}

/// Tell the user what went wrong (once, with its causes) and give the exit code.
pub fn report(e: &anyhow::Error) -> ExitCode {
    let verdict = Verdict::of(e);
    match verdict {
        Verdict::ClosedPipe => {}
        Verdict::Stopped(s) => eprintln!("plant: {s}"),
        Verdict::BadInput | Verdict::Failure => eprintln!("error: {e:#}"),
    }
    ExitCode::from(verdict.exit_code())
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn the_verdict_comes_from_the_type_anywhere_in_the_chain() {
        let bad = anyhow::Error::new(BadArgument("--seeds must be at least 1".into()));
        assert_eq!(Verdict::of(&bad).exit_code(), 2);
        let wrapped = Err::<(), _>(bad).context("sweeping").unwrap_err();
        assert_eq!(Verdict::of(&wrapped), Verdict::BadInput);
        let pipe = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::BrokenPipe))
            .context("writing a line");
        assert_eq!(Verdict::of(&pipe).exit_code(), 0);
        let other = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::PermissionDenied));
        assert_eq!(Verdict::of(&other).exit_code(), 1);
        let sig = anyhow::Error::new(Stopped::Signalled(15)).context("run 3");
        assert_eq!(Verdict::of(&sig).exit_code(), 143);
        assert_eq!(
            Verdict::of(&anyhow::Error::new(Stopped::NodeFailed)).exit_code(),
            1
        );
    }
}
