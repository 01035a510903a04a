//! The subcommands that train or look at trained jobs: `run`, `status`, `replay`,
//! `family-view`.

use super::Out;
use crate::cli::{ExecutorKind, RunCmd};
use crate::export::text;
use crate::Error;
use std::io::Write;
use std::path::{Path, PathBuf};

pub fn run(out: &mut Out, r: RunCmd) -> Result<(), Error> {
    let family = r.family.load()?;
    let out_dir = r.out.unwrap_or_else(|| PathBuf::from("results").join(&family.name));
    let registry = crate::methods::Methods::load(r.method_file.as_deref())?;
    let args = crate::run::RunArgs {
        methods: registry.resolve_all(&r.methods)?,
        registry,
        points: match r.selection {
            Some(p) => crate::run::Points::Selection(p),
            None => r.points,
        },
        seeds: r.seeds,
        steps: r.steps,
        eval_episodes: r.eval_episodes,
        threads: r.threads,
        device: r.device,
        preset: r.preset,
        hyper_file: r.hyper,
        overrides: r.sets,
        retry_failed: r.retry_failed,
        rerun: r.rerun,
        seed_scheme: r.seed_scheme,
        checkpoint_every: r.checkpoint_every,
        numerics: r.numerics,
        ..crate::run::RunArgs::new(family, out_dir)
    };
    let outcome = if r.executor == ExecutorKind::Slurm {
        let slurm = crate::run::Slurm {
            options: crate::run::SlurmOptions {
                partition: r.slurm_partition,
                time: r.slurm_time,
                cpus_per_task: r.slurm_cpus_per_task.unwrap_or(args.threads),
                mem: r.slurm_mem,
                max_running: r.slurm_max_running,
                extra: r.slurm_args,
                signal_lead: r.slurm_signal_lead,
            },
            family: args.family.name.clone(),
        };
        slurm.check()?;
        crate::run::run(&args, &slurm)?
    } else {
        let workers = r.workers.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
        crate::run::run(&args, &crate::run::Local { workers })?
    };
    if !outcome.queued.is_empty() {
        writeln!(
            out,
            "{} job(s) queued on Slurm ({} submitted now, {} already queued), {} finished; follow them with `famjoco status {} --wait`",
            outcome.queued.len(),
            outcome.submitted(),
            outcome.queued.len() - outcome.submitted(),
            outcome.records.len(),
            args.out.display()
        )?;
        return outcome.problems().map_or(Ok(()), |p| Err(Error::Incomplete(p)));
    }
    text::run_table(out, &args.family, &outcome)?;
    crate::run::status::stale_note(out, &crate::results::Layout::new(&args.out))?;
    if let Some(problems) = outcome.problems() {
        return Err(Error::Incomplete(problems));
    }
    writeln!(out, "results: {}", args.out.display())?;
    Ok(())
}

pub fn replay(
    out: &mut Out,
    results: &Path,
    point: &str,
    method: &str,
    seed: u64,
    episodes: Option<usize>,
    file: &Path,
) -> Result<(), Error> {
    let r = crate::run::replay::replay(results, point, method, seed, episodes, file)?;
    let rets: Vec<String> = r.returns.iter().map(|x| format!("{x:.1}")).collect();
    let recorded = r.recorded_score.map(|s| format!("{s:.4}")).unwrap_or_else(|| "none".into());
    writeln!(out, "{}: returns [{}], score {:.4} (recorded at the end of training: {recorded})", r.key, rets.join(", "), r.score)?;
    writeln!(out, "recording: {} (open with `rerun {}`, viewer {})", file.display(), file.display(), crate::recording::RERUN_VERSION)?;
    Ok(())
}

pub fn family_view(out: &mut Out, results: &Path, x: Option<&str>, y: Option<&str>, file: &Path) -> Result<(), Error> {
    let by = crate::run::family_view::family_view(results, x, y, file)?;
    for (m, pts) in &by {
        writeln!(out, "{m}: {} points", pts.len())?;
    }
    writeln!(out, "recording: {} (open with `rerun {}`, viewer {})", file.display(), file.display(), crate::recording::RERUN_VERSION)?;
    Ok(())
}

pub fn status(out: &mut Out, results: &Path, wait: bool, poll: usize) -> Result<(), Error> {
    loop {
        let st = crate::run::status::Status::read(results)?;
        if !wait || !st.busy() {
            crate::run::status::print(out, &st)?;
            if wait {
                let outcome = st.outcome()?;
                text::run_table(out, &st.family, &outcome)?;
                if let Some(problems) = outcome.problems() {
                    return Err(Error::Incomplete(problems));
                }
            }
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_secs(poll as u64));
    }
}
