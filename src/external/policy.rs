//! What an external method's command leaves, acting in famjoco's evaluation: a
//! TorchScript module run in the job process, or a policy command of any language
//! speaking the line protocol on its stdin/stdout (`docs/src/external.md`):
//!
//! ```text
//! famjoco → policy:  famjoco-policy 1 OBS_DIM continuous ACT_DIM   (or: discrete N)
//!                    reset                                          (an episode starts)
//!                    obs V1 … V_OBS_DIM                             (answer one line:)
//! policy → famjoco:  A1 … A_ACT_DIM                                 (or one index 0..N-1)
//! ```
//!
//! Numbers are written in Rust's shortest round-trip form, so an `f32` read back is
//! the observation itself. The first error (a wrong length, a NaN, an index out of
//! range, a policy command that dies or does not answer in time) is kept and every
//! later action is zeros: the job then records `failed` with that error, never a score.

use crate::evaluate::Actor;
use crate::results::external::ExternalMethod;
use crate::tasks::{ActionSpace, Env};
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// The version of the policy-command protocol (its first line's second word).
pub const PROTOCOL_VERSION: u32 = 1;

enum Form {
    Script(tch::CModule),
    Process(Process),
}

struct Process {
    child: Child,
    stdin: BufWriter<ChildStdin>,
    lines: mpsc::Receiver<String>,
    timeout: Duration,
    line: String,
}

/// An external policy acting in episodes, keeping its first error.
pub struct ExternalActor {
    form: Form,
    space: ActionSpace,
    act_dim: usize,
    /// (episode, step) of the current step, for messages.
    at: (usize, usize),
    pub error: Option<String>,
}

impl ExternalActor {
    /// The TorchScript module at `path`.
    pub fn torchscript(path: &std::path::Path, env: &Env) -> Result<ExternalActor, String> {
        let m = tch::CModule::load(path)
            .map_err(|e| format!("{}: not a TorchScript module tch can load: {}", path.display(), first_line(&e.to_string())))?;
        Ok(ExternalActor::of(Form::Script(m), env))
    }

    /// The policy command `argv`, started in the method's directory and told the task's sizes.
    pub fn command(
        argv: &[String],
        ext: &ExternalMethod,
        vars: &[(String, String)],
        env: &Env,
        log: &std::path::Path,
    ) -> Result<ExternalActor, String> {
        let err = std::fs::OpenOptions::new().create(true).append(true).open(log).map_err(|e| format!("{}: {e}", log.display()))?;
        let mut child = Command::new("setpriv")
            .args(["--pdeathsig", "KILL", "--"])
            .args(argv)
            .current_dir(&ext.workdir)
            .envs(ext.env.iter())
            .envs(vars.iter().cloned())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::from(err))
            .spawn()
            .map_err(|e| format!("cannot start the policy command `{}`: {e}", argv.join(" ")))?;
        let stdin = BufWriter::new(child.stdin.take().expect("piped stdin"));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        let timeout = Duration::from_secs(ext.policy_timeout_seconds);
        let mut a = ExternalActor::of(Form::Process(Process { child, stdin, lines, timeout, line: String::new() }), env);
        let header = match a.space {
            ActionSpace::Continuous { dim } => format!("famjoco-policy {PROTOCOL_VERSION} {} continuous {dim}", env.obs_dim()),
            ActionSpace::Discrete { n } => format!("famjoco-policy {PROTOCOL_VERSION} {} discrete {n}", env.obs_dim()),
        };
        if let Form::Process(p) = &mut a.form {
            p.send(&header).map_err(|e| format!("the policy command `{}` {e}", argv.join(" ")))?;
        }
        Ok(a)
    }

    fn of(form: Form, env: &Env) -> ExternalActor {
        ExternalActor { form, space: env.action_space(), act_dim: env.act_dim(), at: (0, 0), error: None }
    }

    /// One action for `obs`, checked against the action space.
    fn answer(&mut self, obs: &[f32]) -> Result<Vec<f64>, String> {
        match &mut self.form {
            Form::Script(m) => {
                let x = tch::Tensor::from_slice(obs).view([1, obs.len() as i64]);
                let y = m.forward_ts(&[x]).map_err(|e| format!("the TorchScript policy failed: {}", first_line(&e.to_string())))?;
                let y = y.to_kind(tch::Kind::Double).flatten(0, -1);
                Vec::<f64>::try_from(&y).map_err(|e| format!("the TorchScript policy's output: {e}"))
            }
            Form::Process(p) => {
                let mut line = std::mem::take(&mut p.line);
                line.clear();
                line.push_str("obs");
                for v in obs {
                    line.push(' ');
                    line.push_str(&v.to_string());
                }
                p.send(&line).map_err(|e| format!("the policy command {e}"))?;
                p.line = line;
                let reply = p.receive()?;
                reply
                    .split_whitespace()
                    .map(|w| w.parse::<f64>().map_err(|_| format!("the policy command answered `{}`: `{w}` is not a number", reply.trim())))
                    .collect()
            }
        }
    }

    /// Write the checked answer into `action`.
    fn fill(&self, y: &[f64], action: &mut [f32]) -> Result<(), String> {
        if let Some(bad) = y.iter().find(|v| !v.is_finite()) {
            return Err(format!("the policy gave a non-finite action ({bad})"));
        }
        match self.space {
            ActionSpace::Continuous { dim } if y.len() == dim => {
                for (a, v) in action.iter_mut().zip(y) {
                    *a = *v as f32;
                }
                Ok(())
            }
            ActionSpace::Continuous { dim } => Err(format!("the policy gave {} action numbers; the task takes {dim}", y.len())),
            ActionSpace::Discrete { n } => {
                let index = match y.len() {
                    1 if y[0].fract() == 0.0 && y[0] >= 0.0 && (y[0] as usize) < n => y[0] as usize,
                    1 => return Err(format!("the policy gave action {}; the task's actions are the indices 0..{}", y[0], n - 1)),
                    k if k == n => crate::agents::policy::argmax(&y.iter().map(|v| *v as f32).collect::<Vec<_>>()),
                    k => return Err(format!("the policy gave {k} numbers; the task takes one index in 0..{} (or {n} scores)", n - 1)),
                };
                action[0] = index as f32;
                Ok(())
            }
        }
    }

    /// Stop the policy command (its stdin closed, then killed if it lingers).
    pub fn close(self) {
        if let Form::Process(mut p) = self.form {
            drop(p.stdin);
            for _ in 0..100 {
                if matches!(p.child.try_wait(), Ok(Some(_))) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
    }
}

impl Process {
    fn send(&mut self, line: &str) -> Result<(), String> {
        writeln!(self.stdin, "{line}").and_then(|_| self.stdin.flush()).map_err(|e| match self.child.try_wait() {
            Ok(Some(st)) => format!("exited ({st}) before the evaluation ended"),
            _ => format!("stopped reading its input: {e}"),
        })
    }
    fn receive(&mut self) -> Result<String, String> {
        match self.lines.recv_timeout(self.timeout) {
            Ok(l) => Ok(l),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                Err(format!("the policy command did not answer within {} s (policy_timeout)", self.timeout.as_secs()))
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let st = self.child.wait().map(|s| s.to_string()).unwrap_or_else(|e| e.to_string());
                Err(format!("the policy command exited ({st}) before the evaluation ended"))
            }
        }
    }
}

/// The gist of a libtorch message: its first line, without libtorch's prefix and the
/// advice after its first sentence.
fn first_line(s: &str) -> String {
    let l = s.lines().find(|l| !l.trim().is_empty()).unwrap_or(s).trim();
    let l = l.strip_prefix("Internal torch error: ").unwrap_or(l);
    l.split_once(". ").map_or(l, |(first, _)| first).to_string()
}

impl Actor for ExternalActor {
    fn start(&mut self, _env: &Env) {
        self.at = (self.at.0 + 1, 0);
        if self.error.is_none() {
            if let Form::Process(p) = &mut self.form {
                if let Err(e) = p.send("reset") {
                    self.error = Some(format!("the policy command {e}"));
                }
            }
        }
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> bool {
        self.at.1 += 1;
        action.iter_mut().for_each(|a| *a = 0.0);
        if self.error.is_some() {
            return true;
        }
        if let Err(e) = self.answer(obs).and_then(|y| self.fill(&y, action)) {
            action.iter_mut().for_each(|a| *a = 0.0);
            self.error = Some(format!("{e} (evaluation episode {}, step {})", self.at.0, self.at.1));
        }
        debug_assert_eq!(action.len(), self.act_dim);
        true
    }
}
