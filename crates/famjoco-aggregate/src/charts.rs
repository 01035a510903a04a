//! Charts drawn in Rust with plotters, each written as SVG and PNG.
//!
//! Text is laid out with the DejaVu Sans font from Debian's `fonts-dejavu-core`
//! (installed by the setup script), registered once at run time.

use super::profile::{Histogram, Profile};
use super::select::SelMethod;
use super::sensitivity::{SensRow, Weighting};
use famjoco_family::Direction;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";
type DynErr = Box<dyn std::error::Error>;

#[derive(Debug, thiserror::Error)]
#[error("chart {file}: {msg}")]
pub struct ChartError {
    pub file: String,
    pub msg: String,
}

fn font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let bytes = std::fs::read(FONT_PATH)
            .map_err(|e| format!("{FONT_PATH}: {e} (install Debian's fonts-dejavu-core; the setup script does)"))?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{FONT_PATH}: not a usable TrueType font"))
    })
    .clone()
}

fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
    ];
    C[i % C.len()]
}

/// Draw with `f` into `stem.svg` and `stem.png` (each written to a temp file, then renamed).
fn render(stem: &Path, size: (u32, u32), f: &dyn Fn(Area) -> Result<(), DynErr>) -> Result<Vec<PathBuf>, ChartError> {
    let err = |msg: String| ChartError { file: stem.display().to_string(), msg };
    font().map_err(err)?;
    let dir = stem.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
    let name = stem.file_name().and_then(|n| n.to_str()).unwrap_or("chart");
    let mut out = Vec::new();
    for ext in ["svg", "png"] {
        let dst = dir.join(format!("{name}.{ext}"));
        // The encoder picks the format from the extension, so the temporary keeps it.
        let tmp = dir.join(format!(".{name}.famjoco-tmp.{}.{ext}", std::process::id()));
        {
            let res = if ext == "svg" {
                let root = SVGBackend::new(&tmp, size).into_drawing_area();
                f(Area::Svg(root))
            } else {
                let root = BitMapBackend::new(&tmp, size).into_drawing_area();
                f(Area::Png(root))
            };
            if let Err(e) = res {
                // A full disk fails the drawing itself: no temporary file is left behind.
                let _ = std::fs::remove_file(&tmp);
                return Err(err(e.to_string()));
            }
        }
        famjoco_atomic::commit(&tmp, &dst).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            err(e.to_string())
        })?;
        out.push(dst);
    }
    Ok(out)
}

/// The two backends, so each chart is written once, generically.
pub enum Area<'a> {
    Svg(DrawingArea<SVGBackend<'a>, Shift>),
    Png(DrawingArea<BitMapBackend<'a>, Shift>),
}

macro_rules! on_area {
    ($area:expr, |$root:ident| $body:expr) => {
        match $area {
            Area::Svg($root) => {
                $body?;
                $root.present()?;
                Ok(())
            }
            Area::Png($root) => {
                $body?;
                $root.present()?;
                Ok(())
            }
        }
    };
}

/// Weighted performance profiles, one curve per method with its bootstrap band.
pub fn profile_chart(
    stem: &Path,
    family: &str,
    metric: &str,
    direction: Direction,
    profiles: &[Profile],
) -> Result<Vec<PathBuf>, ChartError> {
    render(stem, (900, 560), &|area| on_area!(area, |root| draw_profiles(&root, family, metric, direction, profiles)))
}

fn draw_profiles<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    family: &str,
    metric: &str,
    direction: Direction,
    profiles: &[Profile],
) -> Result<(), DynErr>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let taus = &profiles[0].taus;
    let (lo, hi) = (taus[0], *taus.last().unwrap());
    let hi = if hi > lo { hi } else { lo + 1.0 };
    let caption = format!("Performance profile — {family}");
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(lo..hi, 0.0..1.02)?;
    let rel = match direction {
        Direction::Higher => "score > τ",
        Direction::Lower => "score ≤ τ",
    };
    chart
        .configure_mesh()
        .x_desc(format!("τ: normalized {metric} ({})", direction.word()))
        .y_desc(format!("importance mass with {rel}"))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    for (i, p) in profiles.iter().enumerate() {
        let c = colour(i);
        let mut band: Vec<(f64, f64)> = p.taus.iter().zip(&p.band_high).map(|(t, y)| (*t, *y)).collect();
        band.extend(p.taus.iter().zip(&p.band_low).rev().map(|(t, y)| (*t, *y)));
        chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.18))))?;
        chart
            .draw_series(LineSeries::new(p.taus.iter().zip(&p.mass).map(|(t, y)| (*t, *y)), c.stroke_width(3)))?
            .label(p.method.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// Score histograms, one panel per method: the importance mass of the point MDPs per
/// score bin (methodology §5: each point weighs p_i), the number of points on each bar, and
/// the family's failure threshold.
#[allow(clippy::too_many_arguments)]
pub fn histogram_chart(
    stem: &Path,
    family: &str,
    metric: &str,
    direction: Direction,
    failure: f64,
    methods: &[String],
    hists: &[Histogram],
) -> Result<Vec<PathBuf>, ChartError> {
    let h = 120 + 220 * methods.len() as u32;
    render(stem, (900, h), &|area| on_area!(area, |root| draw_histograms(&root, family, metric, direction, failure, methods, hists)))
}

fn draw_histograms<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    family: &str,
    metric: &str,
    direction: Direction,
    failure: f64,
    methods: &[String],
    hists: &[Histogram],
) -> Result<(), DynErr>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root = root.titled(&format!("Scores over the family — {family}"), ("sans-serif", 22))?;
    let panels = root.split_evenly((methods.len(), 1));
    let ymax = (hists.iter().flat_map(|h| h.mass.iter()).copied().fold(0.0, f64::max) * 1.18).max(0.05);
    for (i, (panel, (m, h))) in panels.iter().zip(methods.iter().zip(hists)).enumerate() {
        let (lo, hi) = (h.edges[0], *h.edges.last().unwrap());
        // Keep the failure threshold in view when it lies just outside the scores.
        let (xlo, xhi) = (lo.min(failure), hi.max(failure));
        let pad = (xhi - xlo) * 0.03;
        let mut chart = ChartBuilder::on(panel)
            .margin(12)
            .margin_right(28)
            .caption(m.clone(), ("sans-serif", 17))
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d((xlo - pad)..(xhi + pad), 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc(format!("normalized {metric} ({})", direction.word()))
            .y_desc("importance mass")
            .y_label_formatter(&|y| format!("{y:.2}"))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .draw()?;
        let c = colour(i);
        chart.draw_series(
            h.mass.iter().enumerate().map(|(b, w)| Rectangle::new([(h.edges[b], 0.0), (h.edges[b + 1], *w)], c.mix(0.75).filled())),
        )?;
        chart.draw_series(h.count.iter().enumerate().filter(|(_, n)| **n > 0).map(|(b, n)| {
            let x = (h.edges[b] + h.edges[b + 1]) / 2.0;
            Text::new(
                format!("{n}"),
                (x, h.mass[b] + ymax * 0.02),
                TextStyle::from(("sans-serif", 12).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom)),
            )
        }))?;
        chart
            .draw_series(LineSeries::new(vec![(failure, 0.0), (failure, ymax)], RED.stroke_width(2)))?
            .label(format!("failure threshold {failure}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], RED.stroke_width(2)));
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

/// Sensitivity: estimate vs budget (log x) with a ±std band per selection method and
/// the ground-truth line; one panel per RL method; original importance only.
pub fn sensitivity_chart(
    stem: &Path,
    family: &str,
    n_points: usize,
    direction: Direction,
    methods: &[String],
    rows: &[SensRow],
) -> Result<Vec<PathBuf>, ChartError> {
    let h = 120 + 260 * methods.len() as u32;
    render(stem, (900, h), &|area| on_area!(area, |root| draw_sensitivity(&root, family, n_points, direction, methods, rows)))
}

fn draw_sensitivity<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    family: &str,
    n_points: usize,
    direction: Direction,
    methods: &[String],
    rows: &[SensRow],
) -> Result<(), DynErr>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let root =
        root.titled(&format!("Budgeted estimates of E_R — {family} ({n_points} scored points, original importance)"), ("sans-serif", 20))?;
    let rows_of = root.split_evenly((methods.len(), 1));
    for (row, m) in rows_of.iter().zip(methods) {
        let (left, right) = row.split_horizontally(row.dim_in_pixel().0 as i32 * 58 / 100);
        let mine: Vec<&SensRow> = rows.iter().filter(|r| &r.method == m && r.weighting == Weighting::Original).collect();
        let kmax = mine.iter().map(|r| r.budget).max().unwrap_or(1).max(2) as f64;
        let kmin = mine.iter().map(|r| r.budget).min().unwrap_or(1).max(1) as f64;
        let ks = (kmin / 1.5, kmax * 1.5);
        draw_estimates(&left, m, direction, &mine, ks)?;
        draw_errors(&right, &mine, ks)?;
    }
    Ok(())
}

/// One selection method's rows of `rows`, by budget.
fn by_budget<'a>(rows: &[&'a SensRow], sel: SelMethod) -> Vec<&'a SensRow> {
    let mut pts: Vec<&SensRow> = rows.iter().copied().filter(|r| r.selection == sel).collect();
    pts.sort_by_key(|r| r.budget);
    pts
}

/// The estimates of one method against its E_R, with ± std bands, over K in `ks`.
fn draw_estimates<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    m: &str,
    direction: Direction,
    mine: &[&SensRow],
    ks: (f64, f64),
) -> Result<(), DynErr>
where
    DB::ErrorType: 'static,
{
    let truth = mine.first().map(|r| r.truth).unwrap_or(0.0);
    let ylo = mine.iter().map(|r| r.mean - r.std).fold(truth, f64::min);
    let yhi = mine.iter().map(|r| r.mean + r.std).fold(truth, f64::max);
    let pad = ((yhi - ylo) * 0.08).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .caption(format!("{m}: estimate vs E_R = {truth:.4} (black); band ± std"), ("sans-serif", 15))
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d((ks.0..ks.1).log_scale(), (ylo - pad)..(yhi + pad))?;
    chart
        .configure_mesh()
        .x_desc("number of points K (log scale)")
        .x_labels(12)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc(format!("estimate of E_R ({})", direction.word()))
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .draw()?;
    chart.draw_series(LineSeries::new(vec![(ks.0, truth), (ks.1, truth)], BLACK.stroke_width(2)))?;
    for (si, sel) in SelMethod::ALL.iter().enumerate() {
        let pts = by_budget(mine, *sel);
        let c = colour(si);
        let mut band: Vec<(f64, f64)> = pts.iter().map(|r| (r.budget as f64, r.mean + r.std)).collect();
        band.extend(pts.iter().rev().map(|r| (r.budget as f64, r.mean - r.std)));
        chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.12))))?;
        chart.draw_series(LineSeries::new(pts.iter().map(|r| (r.budget as f64, r.mean)), c.stroke_width(2)))?;
        chart.draw_series(pts.iter().map(|r| Circle::new((r.budget as f64, r.mean), 3, c.filled())))?;
    }
    Ok(())
}

/// The reported metric, the mean absolute error, in its own panel with the legend
/// (errors fall with K, so the upper right is free).
fn draw_errors<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, mine: &[&SensRow], ks: (f64, f64)) -> Result<(), DynErr>
where
    DB::ErrorType: 'static,
{
    let emax = mine.iter().map(|r| r.abs_error).fold(0.0, f64::max).max(1e-6) * 1.1;
    let mut err = ChartBuilder::on(area)
        .margin(10)
        .caption("mean absolute error |estimate − E_R|", ("sans-serif", 15))
        .x_label_area_size(44)
        .y_label_area_size(64)
        .build_cartesian_2d((ks.0..ks.1).log_scale(), 0.0..emax)?;
    err.configure_mesh()
        .x_desc("number of points K (log scale)")
        .x_labels(12)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("mean abs error")
        .y_label_formatter(&|y| if emax < 0.01 { format!("{y:.1e}") } else { format!("{y:.3}") })
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .draw()?;
    for (si, sel) in SelMethod::ALL.iter().enumerate() {
        let pts = by_budget(mine, *sel);
        let c = colour(si);
        err.draw_series(LineSeries::new(pts.iter().map(|r| (r.budget as f64, r.abs_error)), c.stroke_width(2)))?
            .label(sel.name().to_uppercase())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
        err.draw_series(pts.iter().map(|r| Circle::new((r.budget as f64, r.abs_error), 3, c.filled())))?;
    }
    err.configure_series_labels()
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// One night of a trend: its value, its interval, the baseline it was compared with,
/// and whether it was flagged.
#[derive(Debug, Clone, Copy)]
pub struct TrendPoint {
    pub value: f64,
    pub interval: Option<(f64, f64)>,
    pub baseline: Option<f64>,
    pub flagged: bool,
}

/// A value over nights (x = night, labelled by name): points with their intervals as
/// error bars, the baseline each night was compared with as a grey step line, flagged
/// nights in red.
pub fn trend_chart(stem: &Path, title: &str, y_desc: &str, nights: &[String], points: &[TrendPoint]) -> Result<Vec<PathBuf>, ChartError> {
    render(stem, (900, 360), &|area| on_area!(area, |root| draw_trend(&root, title, y_desc, nights, points)))
}

/// The y range of a trend: every value, interval and baseline (one unit around a
/// single value).
fn trend_range(points: &[TrendPoint]) -> (f64, f64) {
    let lo =
        points.iter().map(|p| p.interval.map_or(p.value, |i| i.0).min(p.baseline.unwrap_or(f64::INFINITY))).fold(f64::INFINITY, f64::min);
    let hi = points
        .iter()
        .map(|p| p.interval.map_or(p.value, |i| i.1).max(p.baseline.unwrap_or(f64::NEG_INFINITY)))
        .fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (lo - 1.0, lo + 1.0)
    }
}

fn draw_trend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    nights: &[String],
    points: &[TrendPoint],
) -> Result<(), DynErr>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (lo, hi) = trend_range(points);
    let pad = (hi - lo) * 0.1;
    let n = nights.len().max(1);
    let mut chart = ChartBuilder::on(root)
        .margin(10)
        .caption(title, ("sans-serif", 16))
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), (lo - pad)..(hi + pad))?;
    let labels = nights.to_vec();
    chart
        .configure_mesh()
        .x_labels(n.min(10))
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_desc("night")
        .y_desc(y_desc)
        .label_style(("sans-serif", 11))
        .axis_desc_style(("sans-serif", 13))
        .draw()?;
    // Each night's baseline as a grey dash across its slot: it is a different median
    // for every night (and absent for the first ones).
    let grey = RGBColor(150, 150, 150);
    let dashes: Vec<PathElement<(f64, f64)>> = points
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.baseline.map(|b| PathElement::new(vec![(i as f64 - 0.35, b), (i as f64 + 0.35, b)], grey.stroke_width(3))))
        .collect();
    chart
        .draw_series(dashes)?
        .label("baseline: median of the last K good nights")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(3)));
    let red = RGBColor(214, 39, 40);
    let blue = RGBColor(31, 119, 180);
    for (flagged, c, name) in [(false, blue, "night (with its 95 % interval)"), (true, red, "flagged regression")] {
        let mine: Vec<(usize, &TrendPoint)> = points.iter().enumerate().filter(|(_, p)| p.flagged == flagged).collect();
        if mine.is_empty() {
            continue;
        }
        let bars: Vec<PathElement<(f64, f64)>> = mine
            .iter()
            .filter_map(|(i, p)| p.interval.map(|(a, b)| PathElement::new(vec![(*i as f64, a), (*i as f64, b)], c.stroke_width(2))))
            .collect();
        chart.draw_series(bars)?;
        chart
            .draw_series(mine.iter().map(|(i, p)| Circle::new((*i as f64, p.value), if flagged { 6 } else { 4 }, c.filled())))?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 9, y), 4, c.filled()));
    }
    chart
        .configure_series_labels()
        // Regressions are drops: the legend goes where drops are not.
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 11))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drawing_that_fails_leaves_no_file_behind() {
        // On a full disk the drawing itself fails; it left a 0-byte temporary SVG.
        let d = tempfile::tempdir().unwrap();
        let stem = d.path().join("chart");
        let e = render(&stem, (64, 64), &|area| {
            let drawn: Result<(), DynErr> = on_area!(area, |root| root.fill(&WHITE));
            drawn?;
            Err("No space left on device".into())
        })
        .unwrap_err();
        assert_eq!(e.to_string(), format!("chart {}: No space left on device", stem.display()));
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0, "files left behind");
        // The same drawing, succeeding, leaves exactly the two charts.
        let files = render(&stem, (64, 64), &|area| on_area!(area, |root| root.fill(&WHITE))).unwrap();
        assert_eq!(files, vec![d.path().join("chart.svg"), d.path().join("chart.png")]);
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 2);
    }
}
