//! The pipe between a run and its job processes, both ends in one place.
//!
//! A run starts each job as `famjoco job SPEC` with [`RUN_PID_ENV`] set to its pid,
//! holds the job's stdin open (EOF tells the job its run is gone), and reads the job's
//! stdout line by line: [`Line::Progress`] (`progress N`: N env-steps done, about every
//! 1 % of the job) and [`Line::Checkpointed`] (`checkpointed N`: the job saved a
//! checkpoint at env-step N and stops, exiting with
//! [`CHECKPOINTED_EXIT`](crate::error::CHECKPOINTED_EXIT)). Any other line is ignored.
//! The job's stderr is its log (`jobs/KEY/job.log`); its record, read back when it
//! exits, is the result.

use std::io::Write;

/// The environment variable through which a run tells its job processes its pid.
pub const RUN_PID_ENV: &str = "FAMJOCO_RUN_PID";

/// A line a job writes to its run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    Progress(u64),
    Checkpointed(u64),
}

impl Line {
    /// Write the line and flush it (the run reads it as it comes).
    pub fn send(self, out: &mut impl Write) -> std::io::Result<()> {
        match self {
            Line::Progress(n) => writeln!(out, "progress {n}")?,
            Line::Checkpointed(n) => writeln!(out, "checkpointed {n}")?,
        }
        out.flush()
    }

    /// The line a job wrote, if it is one of the protocol's.
    pub fn parse(line: &str) -> Option<Line> {
        let (word, n) = line.trim().split_once(' ')?;
        let n = n.trim().parse().ok()?;
        match word {
            "progress" => Some(Line::Progress(n)),
            "checkpointed" => Some(Line::Checkpointed(n)),
            _ => None,
        }
    }

    /// Send to this process's stdout (best effort: a run that went away is caught
    /// by the job's stdin watch).
    pub fn send_stdout(self) {
        let _ = self.send(&mut std::io::stdout().lock());
    }
}

/// Whether a run started this process (it reads the progress lines and records the
/// job's failure), not a batch system.
pub fn under_a_run() -> bool {
    std::env::var_os(RUN_PID_ENV).is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_read_back_as_written() {
        for l in [Line::Progress(2000), Line::Checkpointed(123_456)] {
            let mut buf = Vec::new();
            l.send(&mut buf).unwrap();
            assert_eq!(Line::parse(std::str::from_utf8(&buf).unwrap()), Some(l));
        }
        assert_eq!(Line::parse("progress x"), None);
        assert_eq!(Line::parse("famjoco job: resuming"), None);
    }
}
