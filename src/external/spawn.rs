//! One call of an external method's command: placeholders filled in, its own process
//! group (so a terminal's Ctrl-C reaches it once, through famjoco), tied to the job
//! process's life (`setpriv --pdeathsig`: a job killed outright takes its command with
//! it), stdout read line by line for the progress protocol and copied to its log,
//! stderr appended to its log, famjoco's stop signals forwarded, its time limit kept.

use crate::results::external::ExternalMethod;
use rustix::process::{kill_process_group, Pid, Signal};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The placeholders a command's arguments may hold, and what each becomes.
pub const PLACEHOLDERS: [&str; 6] = ["{spec}", "{out}", "{job}", "{seed}", "{steps}", "{point}"];

/// How long a command has to exit after famjoco signalled it before it is killed: a
/// checkpointing command gets a minute to save (Slurm's signal lead is longer).
const GRACE_CHECKPOINT: Duration = Duration::from_secs(60);
const GRACE: Duration = Duration::from_secs(10);

/// An argument's `{word}` tokens that are not placeholders (JSON such as `{"a": 1}` is
/// not a token: a placeholder is lowercase letters and `_` only).
pub fn check_placeholders(arg: &str) -> Result<(), String> {
    let mut rest = arg;
    while let Some(i) = rest.find('{') {
        let tail = &rest[i..];
        if let Some(j) = tail[1..].find('}') {
            let word = &tail[..j + 2];
            let name = &word[1..word.len() - 1];
            if !name.is_empty() && name.chars().all(|c| c.is_ascii_lowercase() || c == '_') && !PLACEHOLDERS.contains(&word) {
                return Err(format!("unknown placeholder {word} in `{arg}` (known: {})", PLACEHOLDERS.join(", ")));
            }
        }
        rest = &tail[1..];
    }
    Ok(())
}

/// What the placeholders of one job stand for.
pub struct Fill {
    pub spec: PathBuf,
    pub out: PathBuf,
    pub job: PathBuf,
    pub seed: u64,
    pub steps: u64,
    pub point: usize,
}

impl Fill {
    /// Job `key`'s values (absolute paths: the command runs in its own directory).
    pub fn of(layout: &crate::results::Layout, key: &str, seed: u64, steps: u64, point: usize) -> Fill {
        let abs = |p: PathBuf| std::path::absolute(&p).unwrap_or(p);
        Fill {
            spec: abs(layout.job_command_spec(key)),
            out: abs(layout.job_command_out(key)),
            job: abs(layout.job_dir(key)),
            seed,
            steps,
            point,
        }
    }

    pub fn apply(&self, arg: &str) -> String {
        arg.replace("{spec}", &self.spec.display().to_string())
            .replace("{out}", &self.out.display().to_string())
            .replace("{job}", &self.job.display().to_string())
            .replace("{seed}", &self.seed.to_string())
            .replace("{steps}", &self.steps.to_string())
            .replace("{point}", &self.point.to_string())
    }
}

/// famjoco's stop signals, each seen separately so the one that came is the one
/// forwarded (Slurm's time-limit signal is SIGUSR1 or SIGTERM as configured).
pub struct Forward {
    flags: Vec<(Signal, Arc<AtomicBool>)>,
}

impl Forward {
    pub fn register() -> std::io::Result<Forward> {
        let mut flags = Vec::new();
        for (raw, sig) in [(libc_sig::TERM, Signal::TERM), (libc_sig::USR1, Signal::USR1), (libc_sig::INT, Signal::INT)] {
            let f = Arc::new(AtomicBool::new(false));
            signal_hook::flag::register(raw, f.clone())?;
            flags.push((sig, f));
        }
        Ok(Forward { flags })
    }
    /// A signal that came since the last call.
    fn take(&self) -> Option<Signal> {
        self.flags.iter().find(|(_, f)| f.swap(false, Ordering::SeqCst)).map(|(s, _)| *s)
    }
}

mod libc_sig {
    pub use signal_hook::consts::{SIGINT as INT, SIGTERM as TERM, SIGUSR1 as USR1};
}

/// One call's settings.
pub struct Call<'a> {
    pub argv: Vec<String>,
    pub method: &'a ExternalMethod,
    pub env: Vec<(String, String)>,
    pub stdout_log: &'a Path,
    pub stderr_log: &'a Path,
    /// Its number among the job's calls (1 = the first), for the logs' headers.
    pub number: u32,
}

/// How a call ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    Exited(i32),
    Signalled(i32),
    /// Over its `timeout`: famjoco stopped it.
    TimedOut(u64),
    /// famjoco forwarded a stop to it (the job is unfinished, whatever the command did).
    Stopped {
        exit: Option<i32>,
    },
    /// The program could not be started.
    NotStarted(String),
}

/// What one call did.
pub struct Called {
    pub ending: Ending,
    pub seconds: f64,
}

/// A line of the progress protocol (`docs/src/external.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Report {
    /// `famjoco-progress STEPS`: env-steps done.
    Progress(u64),
    /// `famjoco-episode STEPS RETURN`: a training episode ended at STEPS with RETURN.
    Episode(u64, f64),
}

impl Report {
    pub fn parse(line: &str) -> Option<Report> {
        let mut w = line.split_whitespace();
        match (w.next()?, w.next()?.parse::<u64>().ok()?, w.next()) {
            ("famjoco-progress", n, None) => Some(Report::Progress(n)),
            ("famjoco-episode", n, Some(r)) => r.parse::<f64>().ok().filter(|r| r.is_finite()).map(|r| Report::Episode(n, r)),
            _ => None,
        }
    }
}

fn open_log(path: &Path, header: &str) -> std::io::Result<std::fs::File> {
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
    writeln!(f, "{header}")?;
    Ok(f)
}

/// Run one call to its end, reporting each protocol line to `report`.
pub fn call(c: &Call<'_>, forward: &Forward, mut report: impl FnMut(Report)) -> Called {
    let t0 = Instant::now();
    let header = format!("--- famjoco: call {} of the command: {} ---", c.number, c.argv.join(" "));
    let logs = open_log(c.stdout_log, &header).and_then(|o| Ok((o, open_log(c.stderr_log, &header)?)));
    let (mut out_log, err_log) = match logs {
        Ok(l) => l,
        Err(e) => return Called { ending: Ending::NotStarted(format!("cannot open its logs: {e}")), seconds: 0.0 },
    };
    let mut cmd = Command::new("setpriv");
    cmd.args(["--pdeathsig", "KILL", "--"]).args(&c.argv).current_dir(&c.method.workdir);
    cmd.envs(c.method.env.iter()).envs(c.env.iter().cloned()).process_group(0);
    cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::from(err_log));
    let mut child = match cmd.spawn() {
        Ok(ch) => ch,
        Err(e) => return Called { ending: Ending::NotStarted(format!("cannot start setpriv: {e}")), seconds: 0.0 },
    };
    let pgid = Pid::from_child(&child);
    let (tx, rx) = mpsc::channel::<Option<String>>();
    let stdout = child.stdout.take().expect("piped stdout");
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(Some(line)).is_err() {
                return;
            }
        }
        let _ = tx.send(None);
    });
    let mut handle = |line: String, log: &mut std::fs::File| {
        let _ = writeln!(log, "{line}");
        if let Some(r) = Report::parse(&line) {
            report(r);
        }
    };
    let timeout = c.method.timeout_seconds.map(Duration::from_secs);
    let (mut stopped, mut deadline): (bool, Option<Instant>) = (false, None);
    let mut timed_out = false;
    let status = loop {
        while let Ok(Some(line)) = rx.try_recv() {
            handle(line, &mut out_log);
        }
        if let Ok(Some(st)) = child.try_wait() {
            break st;
        }
        if let Some(sig) = forward.take() {
            let _ = kill_process_group(pgid, if c.method.checkpoint_signal { sig } else { Signal::TERM });
            stopped = true;
            let grace = if c.method.checkpoint_signal { GRACE_CHECKPOINT } else { GRACE };
            deadline.get_or_insert(Instant::now() + grace);
        }
        if !stopped && !timed_out && timeout.is_some_and(|t| t0.elapsed() > t) {
            let _ = kill_process_group(pgid, Signal::TERM);
            timed_out = true;
            deadline = Some(Instant::now() + GRACE);
        }
        if deadline.is_some_and(|d| Instant::now() > d) {
            let _ = kill_process_group(pgid, Signal::KILL);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    // The rest of its stdout (a grandchild holding the pipe open is not waited for).
    let drain_until = Instant::now() + Duration::from_secs(2);
    while let Ok(Some(line)) = rx.recv_timeout(drain_until.saturating_duration_since(Instant::now())) {
        handle(line, &mut out_log);
    }
    let seconds = t0.elapsed().as_secs_f64();
    use std::os::unix::process::ExitStatusExt;
    let ending = match (status.code(), status.signal()) {
        _ if timed_out => Ending::TimedOut(timeout.map_or(0, |t| t.as_secs())),
        // A command that checkpoints on a signal exits 75 when it stopped early: 0 is a
        // training that finished as the stop came. Without that contract famjoco cannot
        // tell a graceful 0 from a finished one, so the job stays unfinished.
        (Some(0), _) if stopped && c.method.checkpoint_signal => Ending::Exited(0),
        (code, _) if stopped => Ending::Stopped { exit: code },
        // setpriv's own failure to run the program: 126 (not executable) or 127 (not found).
        (Some(126 | 127), _) if setpriv_complaint(c.stderr_log).is_some() => {
            let why = setpriv_complaint(c.stderr_log).unwrap_or_default();
            Ending::NotStarted(format!("`{}`: {why} (working directory {})", c.argv[0], c.method.workdir.display()))
        }
        (Some(code), _) => Ending::Exited(code),
        (None, Some(sig)) => Ending::Signalled(sig),
        (None, None) => Ending::Signalled(0),
    };
    Called { ending, seconds }
}

/// Why setpriv could not run the program, when the last line of the call's stderr log
/// says so (rather than the program exiting 126/127 itself).
fn setpriv_complaint(stderr_log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(stderr_log).unwrap_or_default();
    let last = text.lines().rev().find(|l| !l.trim().is_empty())?;
    let rest = last.strip_prefix("setpriv: failed to execute ")?;
    Some(rest.split_once(": ").map_or(rest, |(_, why)| why).to_string())
}

/// The last `n` non-empty lines of a log's last call (after its last famjoco header),
/// each cut to 300 characters: what a failed record quotes.
pub fn tail(log: &Path, n: usize) -> Vec<String> {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let last_call = text.rsplit("--- famjoco: call ").next().unwrap_or("");
    let lines: Vec<&str> = last_call.lines().skip(1).filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].iter().map(|l| l.chars().take(300).collect()).collect()
}

/// The job's placeholders, environment variables for the command.
pub fn env_vars(fill: &Fill) -> Vec<(String, String)> {
    let mut v: BTreeMap<&str, String> = BTreeMap::new();
    v.insert("FAMJOCO_SPEC", fill.spec.display().to_string());
    v.insert("FAMJOCO_OUT", fill.out.display().to_string());
    v.insert("FAMJOCO_JOB_DIR", fill.job.display().to_string());
    v.into_iter().map(|(k, s)| (k.to_string(), s)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placeholders_are_checked_and_json_is_not_one() {
        assert!(check_placeholders("--spec={spec}").is_ok());
        assert!(check_placeholders(r#"{"gamma": 0.99}"#).is_ok());
        assert!(check_placeholders("{}").is_ok());
        assert_eq!(
            check_placeholders("{sepc}").unwrap_err(),
            "unknown placeholder {sepc} in `{sepc}` (known: {spec}, {out}, {job}, {seed}, {steps}, {point})"
        );
        let f = Fill { spec: "/s.json".into(), out: "/o".into(), job: "/j".into(), seed: 3, steps: 100, point: 7 };
        assert_eq!(f.apply("--spec={spec} -o {out}/x s{seed} n{steps} p{point}"), "--spec=/s.json -o /o/x s3 n100 p7");
    }

    #[test]
    fn progress_lines_parse_and_anything_else_is_log() {
        assert_eq!(Report::parse("famjoco-progress 2048"), Some(Report::Progress(2048)));
        assert_eq!(Report::parse("famjoco-episode 200 -1234.5"), Some(Report::Episode(200, -1234.5)));
        assert_eq!(Report::parse("famjoco-episode 200 nan"), None);
        assert_eq!(Report::parse("famjoco-progress 20 48"), None);
        assert_eq!(Report::parse("step 3 loss 0.1"), None);
    }
}
