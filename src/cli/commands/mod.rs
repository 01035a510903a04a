//! One function per subcommand: load, call, render. Grouped by what they work on.

mod family;
mod nightly;
mod run;
mod scores;

pub use family::{calibrate, check, families, mjcf, points, rollout, show};
pub use nightly::{nightly, nightly_report};
pub use run::{family_view, replay, run, status};
pub use scores::{aggregate, profile, report, select, sensitivity};

use crate::family::Family;
use crate::point_model::{compile_base, compile_point, PointModel};
use crate::Error;
use std::path::PathBuf;

type Out<'a> = std::io::StdoutLock<'a>;

pub(super) fn compile(f: &Family, point: &str) -> Result<PointModel, Error> {
    let p = f.point(point)?;
    Ok(compile_point(f, &compile_base(f)?, p)?)
}

pub(super) fn file_list(files: &[PathBuf]) -> String {
    files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
}
