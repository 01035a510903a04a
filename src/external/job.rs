//! An external method's job, in the job process (`famjoco job SPEC`, as for a built-in:
//! local worker or Slurm array task): write its command's spec and the point's
//! verified model, call the command (again while it exits 75 unasked, or on the next
//! run after it checkpointed for a stop), then evaluate what it left with famjoco's
//! own protocol and write the ordinary record, plus how the command ran. The command
//! never reports a score; a command that fails in any way gives a `failed` record
//! with the reason and its log's tail.

use super::command_spec::CommandSpec;
use super::policy::ExternalActor;
use super::spawn::{self, Call, Called, Ending, Fill, Forward, Report};
use crate::recording::Recording;
use crate::results::external::{CommandHistory, CommandRun, ExternalMethod, PolicyForm, EXIT_CHECKPOINTED};
use crate::results::lock::hold_jobs_lock;
use crate::results::{write_record, JobRecord, JobStatus};
use crate::run::job::{eval_seed, evaluate_recorded_actor, score_into, Loaded};
use crate::run::protocol::{under_a_run, Line};
use crate::Error;
use std::path::Path;
use std::time::Instant;

/// Calls of the command in one job process that each exit 75 unasked (a command that
/// splits its training into chunks); beyond it the job fails rather than loop.
const MAX_CALLS: u32 = 1000;

/// Train with the external command, evaluate, record.
pub fn run(j: &Loaded, ext: &ExternalMethod) -> Result<(), Error> {
    let _jobs_lock = hold_jobs_lock(&j.layout)?;
    tch::set_num_threads(j.spec.threads as i32);
    let key = j.spec.key();
    let env = j.model.env(&j.family, j.spec.stream_seed())?;
    let mut history = prepare(j)?;
    let forward = Forward::register().map_err(|e| Error::Io { path: "signal handlers".into(), source: e })?;
    let fill = fill(j);
    let (called, argv) = train(j, ext, &env, &fill, &forward, &mut history)?;
    let run = CommandRun {
        command: argv,
        exit_status: match called.ending {
            Ending::Exited(c) | Ending::Stopped { exit: Some(c) } => Some(c),
            _ => None,
        },
        signal: match called.ending {
            Ending::Signalled(s) => Some(s),
            _ => None,
        },
        calls: history.calls,
        seconds: history.seconds,
        stdout: j.layout.relative(&j.layout.job_command_stdout(&key)),
        stderr: j.layout.relative(&j.layout.job_command_stderr(&key)),
        policy_form: ext.policy,
    };
    if let Ending::Stopped { .. } = called.ending {
        Line::Checkpointed(history.progress).send_stdout();
        eprintln!(
            "famjoco job {key}: the command stopped for famjoco's stop signal after call {}; run again to call it again",
            history.calls
        );
        return Err(Error::Checkpointed { step: history.progress });
    }
    let mut rec = JobRecord::blank(&j.family, &j.spec);
    rec.provenance = Some(crate::numerics::provenance(Some(j.spec.numerics)));
    (rec.train_seconds, rec.train_curve, rec.train_steps) = (history.seconds, history.curve.clone(), j.spec.settings.steps);
    rec.steps_per_second = rec.train_steps as f64 / rec.train_seconds.max(1e-9);
    rec.resumed_at = history.resumed_at.clone();
    let t0 = Instant::now();
    let mut recording = Recording::open(j.spec.rerun, &j.layout.job_recording(&key), &format!("{} {key}", j.family.name))?;
    recording.context(&j.family, &j.point, Some(j.spec.method.as_str()), Some(j.spec.seed));
    recording.no_updates_note(&format!(
        "An external method: its training is its command's. Its losses and statistics are wherever it logged them: `{}` and `{}`.",
        run.stdout, run.stderr
    ));
    recording.job_layout(j.spec.settings.steps, false);
    for &(step, ret) in &history.curve {
        recording.scalar("env_step", step, "train/episode_return", ret);
    }
    match failure(&called.ending, &run, j) {
        Some(reason) => (rec.status, rec.reason) = (JobStatus::Failed, Some(reason)),
        None => evaluate(j, ext, &fill, &mut recording, &mut rec)?,
    }
    rec.command = Some(run);
    if rec.status == JobStatus::Failed {
        recording.abandon();
    } else {
        recording.job_layout(j.spec.settings.steps, true);
        if let Some(p) = recording.finish()? {
            rec.recording = Some(j.layout.relative(&p));
        }
    }
    rec.wall_seconds = history.seconds + t0.elapsed().as_secs_f64();
    rec.finished_at = crate::results::record::now();
    write_record(&j.spec.record, &rec)?;
    // The record exists: the next call of this job (`--retry-failed`) starts afresh.
    remove(&j.layout.job_command_history(&key))
}

/// The placeholders' values (absolute paths: the command runs in its own directory).
fn fill(j: &Loaded) -> Fill {
    Fill::of(&j.layout, &j.spec.key(), j.spec.seed, j.spec.settings.steps, j.spec.point)
}

/// The job's directory made ready: the point's verified model written, and the
/// history of earlier calls read — or, with none of these settings, an empty output
/// directory and a new history.
fn prepare(j: &Loaded) -> Result<CommandHistory, Error> {
    let key = j.spec.key();
    let model = j.layout.job_point_model(&key);
    crate::atomic::write(&model, j.model.xml.as_bytes()).map_err(|e| Error::io(&model, e))?;
    let settings = crate::results::record::fnv_hex(&serde_json::to_vec(&j.spec.settings).expect("settings serialize"));
    let path = j.layout.job_command_history(&key);
    let earlier: Option<CommandHistory> = std::fs::read(&path).ok().and_then(|b| serde_json::from_slice(&b).ok());
    if let Some(h) = earlier.filter(|h| h.settings == settings && h.calls > 0) {
        return Ok(h);
    }
    let out = j.layout.job_command_out(&key);
    if out.exists() {
        std::fs::remove_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    }
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    Ok(CommandHistory { settings, ..CommandHistory::default() })
}

fn save_history(j: &Loaded, h: &CommandHistory) -> Result<(), Error> {
    let path = j.layout.job_command_history(&j.spec.key());
    crate::atomic::write(&path, &serde_json::to_vec(h).expect("history serializes")).map_err(|e| Error::io(&path, e))
}

fn remove(path: &Path) -> Result<(), Error> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::io(path, e)),
        _ => Ok(()),
    }
}

/// Call the command until it exits for good (anything but 75 unasked), or stops for
/// famjoco's signal; the history saved before and after every call.
fn train(
    j: &Loaded,
    ext: &ExternalMethod,
    env: &crate::tasks::Env,
    fill: &Fill,
    forward: &Forward,
    history: &mut CommandHistory,
) -> Result<(Called, Vec<String>), Error> {
    let key = j.spec.key();
    let (stdout_log, stderr_log) = (j.layout.job_command_stdout(&key), j.layout.job_command_stderr(&key));
    let argv: Vec<String> = ext.command.iter().map(|a| fill.apply(a)).collect();
    let steps = j.spec.settings.steps;
    let mut sent = history.progress;
    for _ in 0..MAX_CALLS {
        history.calls += 1;
        if history.calls > 1 {
            history.resumed_at.push(history.progress);
        }
        let spec_path = j.layout.job_command_spec(&key);
        let spec = serde_json::to_vec_pretty(&CommandSpec::new(j, ext, env, history.calls)).expect("spec serializes");
        crate::atomic::write(&spec_path, &spec).map_err(|e| Error::io(&spec_path, e))?;
        save_history(j, history)?;
        let call = Call {
            argv: argv.clone(),
            method: ext,
            env: spawn::env_vars(fill),
            stdout_log: &stdout_log,
            stderr_log: &stderr_log,
            number: history.calls,
        };
        let called = spawn::call(&call, forward, |r| match r {
            Report::Progress(n) => {
                history.progress = history.progress.max(n.min(steps));
                if under_a_run() && (history.progress >= sent + steps / 100 || history.progress == steps) && history.progress > sent {
                    Line::Progress(history.progress).send_stdout();
                    sent = history.progress;
                }
            }
            Report::Episode(n, ret) => history.curve.push((n, ret)),
        });
        history.seconds += called.seconds;
        save_history(j, history)?;
        if called.ending != Ending::Exited(EXIT_CHECKPOINTED) {
            return Ok((called, argv));
        }
        eprintln!("famjoco job {key}: the command checkpointed (exit status 75) after call {}: calling it again", history.calls);
    }
    Err(Error::Usage(format!("{}: the command exited 75 (checkpointed) {MAX_CALLS} times in a row without finishing", ext.source)))
}

/// Why a call's ending gives no score, with the log's last lines.
fn failure(ending: &Ending, run: &CommandRun, j: &Loaded) -> Option<String> {
    let what = match ending {
        Ending::Exited(0) => return None,
        Ending::Exited(c) => format!("the command exited with status {c}"),
        Ending::Signalled(s) => format!("the command was killed by signal {s}"),
        Ending::TimedOut(t) => format!("the command overran its timeout of {t} s and was stopped"),
        Ending::NotStarted(e) => return Some(format!("the command could not be started: {e}")),
        Ending::Stopped { .. } => unreachable!("a stopped command is unfinished, not failed"),
    };
    let key = j.spec.key();
    let (err, out) = (j.layout.job_command_stderr(&key), j.layout.job_command_stdout(&key));
    let (tail, log) = match spawn::tail(&err, 5) {
        t if t.is_empty() => (spawn::tail(&out, 5), &run.stdout),
        t => (t, &run.stderr),
    };
    let quoted = if tail.is_empty() { "its logs are empty".to_string() } else { format!("{log} ends: {}", tail.join(" | ")) };
    Some(format!("{what} (call {}); {quoted}", run.calls))
}

/// Evaluate what the command left, as every built-in job is evaluated.
fn evaluate(j: &Loaded, ext: &ExternalMethod, fill: &Fill, recording: &mut Recording, rec: &mut JobRecord) -> Result<(), Error> {
    let key = j.spec.key();
    let t1 = Instant::now();
    let mut env = j.model.env(&j.family, eval_seed(j.spec.stream_seed()))?;
    let (policy_path, mut actor) = match open_policy(&j.layout, &key, ext, fill, &env) {
        Ok(pa) => pa,
        Err(why) => {
            (rec.status, rec.reason) = (JobStatus::Failed, Some(why));
            return Ok(());
        }
    };
    rec.policy = Some(j.layout.relative(&policy_path));
    rec.policy_digest = Some(super::digest(&policy_path).map_err(|e| Error::io(&policy_path, e))?);
    let steps = j.spec.settings.steps;
    let eps = evaluate_recorded_actor(&mut env, j.spec.settings.eval_episodes, &mut actor, recording, &j.model.model, steps);
    rec.eval_seconds = t1.elapsed().as_secs_f64();
    let error = actor.error.take();
    actor.close();
    match error {
        Some(why) => (rec.status, rec.reason) = (JobStatus::Failed, Some(why)),
        None => score_into(j, &eps, recording, rec),
    }
    Ok(())
}

/// What job `key`'s command left, ready to act in `env`: its path (the TorchScript file,
/// or the output directory a policy command reads) and the actor; or why not.
pub fn open_policy(
    layout: &crate::results::Layout,
    key: &str,
    ext: &ExternalMethod,
    fill: &Fill,
    env: &crate::tasks::Env,
) -> Result<(std::path::PathBuf, ExternalActor), String> {
    match ext.policy {
        PolicyForm::Torchscript => {
            let p = layout.job_torchscript_policy(key);
            if !p.is_file() {
                return Err(format!("the command exited 0 but left no policy: {} does not exist", layout.relative(&p)));
            }
            let actor = ExternalActor::torchscript(&p, env)?;
            Ok((p, actor))
        }
        PolicyForm::Command => {
            let argv: Vec<String> = ext.policy_command.iter().map(|a| fill.apply(a)).collect();
            let actor = ExternalActor::command(&argv, ext, &spawn::env_vars(fill), env, &layout.job_command_stderr(key))?;
            Ok((fill.out.clone(), actor))
        }
    }
}
