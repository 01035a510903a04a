//! A job process's life, tied to the run that started it.

use super::super::protocol::RUN_PID_ENV;
use std::io::{Read, Write};

/// Tie this job process's life to the run that started it, so no job outlives its run
/// and writes into a directory a resumed run already owns:
/// - the kernel sends SIGKILL when the run's spawning thread dies (`PR_SET_PDEATHSIG`;
///   the run's worker threads wait on their job, so that is when the run dies), and a
///   run that died before the signal was armed is caught by comparing the parent pid;
/// - belt and braces, EOF on stdin (the run holds the pipe open) ends the process with
///   SIGKILL too: no destructors run, so libtorch is never torn down under the training
///   thread, and the message to a possibly closed stderr cannot panic.
///
/// A job started by a batch system (no run pid in the environment: a Slurm array task)
/// has no run to follow; it dies with its parent (the batch step) only.
pub fn die_with_the_run() {
    let _ = rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::KILL));
    let Some(run) = std::env::var(RUN_PID_ENV).ok().and_then(|v| v.parse::<i32>().ok()) else { return };
    if rustix::process::getppid().map(|p| p.as_raw_nonzero().get()) != Some(run) {
        kill_self("the run that started this job is gone before it began");
    }
    std::thread::spawn(|| {
        let mut sink = [0u8; 64];
        let mut stdin = std::io::stdin();
        while let Ok(n) = stdin.read(&mut sink) {
            if n == 0 {
                break;
            }
        }
        kill_self("the run that started this job went away");
    });
}

fn kill_self(why: &str) -> ! {
    let _ = writeln!(std::io::stderr(), "error: {why}; stopping");
    let _ = rustix::process::kill_process(rustix::process::getpid(), rustix::process::Signal::KILL);
    std::process::abort() // not reached: SIGKILL cannot be caught
}
