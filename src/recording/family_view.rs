//! The family view: per method, every point MDP placed at two chosen features and
//! coloured by its normalized score on one absolute scale.
//!
//! One 2-D panel per method and, when the family has a third feature, per value (or
//! tertile) of it; further features are in each point's label. Both features are
//! scaled to the panel (a 1:1 aspect would squash a feature of small range), y points
//! up (log-scale features on log axes), and every panel has axes with ticks and the
//! features' names and units. One colour bar under the panels: normalized score 0 (the
//! family's low anchor) to 1 (its high anchor), the same for every method, so colours
//! compare across panels. A point's label (method, id, score, other features) shows on
//! hover.

use super::layout::{grid, space2d, vertical, Node};
use super::rr;
use crate::family::{Direction, Family};
use std::collections::BTreeMap;

/// Panel width and height in view units (the x feature spans the width).
const W: f32 = 1.6;
const H: f32 = 1.0;
/// Every panel shows the same scene rectangle: the axes (y up, so negative), their tick
/// labels and titles with a margin.
const SCENE_X: [f64; 2] = [-0.45, W as f64 + 0.2];
const SCENE_Y: [f64; 2] = [-(H as f64) - 0.45, 0.3];

/// How good normalized score `s` is on the family's scale, 0 (worst) … 1 (best): the
/// score itself when higher is better, 1 − s when lower is, so the bright end of the
/// colour ramp is always the better one.
pub fn goodness(family: &Family, s: f64) -> f64 {
    match family.score.direction {
        Direction::Higher => s,
        Direction::Lower => 1.0 - s,
    }
}

/// A colour for goodness `g` (0 worst … 1 best, clamped; see [`goodness`]), on a
/// perceptually ordered ramp (viridis' ends and middle); grey where there is no score.
pub fn score_color(s: f64) -> rr::Color {
    if !s.is_finite() {
        return rr::Color::from_rgb(140, 140, 140);
    }
    const STOPS: [[f32; 3]; 5] = [[68.0, 1.0, 84.0], [59.0, 82.0, 139.0], [33.0, 145.0, 140.0], [94.0, 201.0, 98.0], [253.0, 231.0, 37.0]];
    let t = s.clamp(0.0, 1.0) as f32 * (STOPS.len() - 1) as f32;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let c = |k: usize| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8;
    rr::Color::from_rgb(c(0), c(1), c(2))
}

/// The feature that splits the shown points into panels: of the features not on the
/// axes, the one taking the most values among them (the first of ties); none when no
/// other feature varies (twelve cart-pole points of two pole masses split by the
/// constant pole length overlaid pairs of dots at every position).
fn panel_feature(family: &Family, x: usize, y: usize, shown: &[usize]) -> Option<usize> {
    let distinct = |i: usize| {
        let mut v: Vec<f64> = shown.iter().map(|&id| family.points[id].context[i]).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v.len()
    };
    let (z, n) = (0..family.features.len()).filter(|&i| i != x && i != y).map(|i| (i, distinct(i))).rev().max_by_key(|&(_, n)| n)?;
    (n > 1).then_some(z)
}

/// Where points go in panels: by feature `z`'s value when it takes at most four
/// values, else by its tertile. Returns each panel's title and its points' ids.
fn panels(family: &Family, z: Option<usize>, ids: &[usize]) -> Vec<(String, Vec<usize>)> {
    let Some(z) = z else {
        return vec![(String::new(), ids.to_vec())];
    };
    let f = &family.features[z];
    let val = |id: usize| family.points[id].context[z];
    let mut values: Vec<f64> = ids.iter().map(|&id| val(id)).collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    let bins: Vec<(f64, f64)> = if values.len() <= 4 {
        values.iter().map(|&v| (v, v)).collect()
    } else {
        let q = |p: f64| values[((values.len() - 1) as f64 * p).round() as usize];
        vec![(q(0.0), q(1.0 / 3.0)), (q(1.0 / 3.0), q(2.0 / 3.0)), (q(2.0 / 3.0), q(1.0))]
    };
    let last = bins.len() - 1;
    bins.iter()
        .enumerate()
        .map(|(b, &(lo, hi))| {
            let inside = |v: f64| {
                if lo == hi {
                    v == lo
                } else if b == last {
                    v >= lo && v <= hi
                } else {
                    v >= lo && v < hi
                }
            };
            let unit = if f.unit == "1" { "" } else { f.unit.as_str() };
            let title = if lo == hi { format!("{} = {lo} {unit}", f.name) } else { format!("{} {lo:.3}–{hi:.3} {unit}", f.name) };
            let title = title.trim_end().to_string();
            (title, ids.iter().copied().filter(|&id| inside(val(id))).collect())
        })
        .collect()
}

/// An axis: a feature's name, unit and range, on a log scale when the family says so.
struct Axis<'a> {
    name: &'a str,
    unit: &'a str,
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis<'_> {
    /// Where `v` falls, 0 at `lo` to 1 at `hi`.
    fn at(&self, v: f64) -> f32 {
        let u = |v: f64| if self.log { v.ln() } else { v };
        ((u(v) - u(self.lo)) / (u(self.hi) - u(self.lo))) as f32
    }
    fn ticks(&self) -> Vec<f64> {
        if !self.log {
            return ticks(self.lo, self.hi);
        }
        // 1, 2, 5 × 10^k inside the range; only the decades if that is too many.
        let (a, b) = (self.lo.log10().floor() as i32, self.hi.log10().ceil() as i32);
        let inside = |v: &f64| *v >= self.lo * (1.0 - 1e-9) && *v <= self.hi * (1.0 + 1e-9);
        let all: Vec<f64> = (a..=b).flat_map(|k| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(k))).filter(inside).collect();
        if all.len() <= 6 {
            all
        } else {
            (a..=b).map(|k| 10f64.powi(k)).filter(inside).collect()
        }
    }
    fn title(&self) -> String {
        let scale = if self.log { ", log scale" } else { "" };
        if self.unit == "1" || self.unit.is_empty() {
            format!("{}{scale}", self.name)
        } else {
            format!("{} ({}){scale}", self.name, self.unit)
        }
    }
}

/// A tick label: the value with no more digits than it needs.
fn short(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Round tick positions covering [lo, hi]: about four, at 1, 2 or 5 × 10^k.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    if hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / 4.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// Log the family view of `methods` (name, per-point normalized scores) under
/// `family/` and return the layout showing it: rows of panels, one row per method.
pub fn log(rec: &rr::RecordingStream, family: &Family, methods: &BTreeMap<String, Vec<(usize, f64)>>, x: usize, y: usize) -> Node {
    let (fx, fy) = (&family.features[x], &family.features[y]);
    let range = |i: usize| {
        let v = family.points.iter().map(|p| p.context[i]);
        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(c), b.max(c)));
        if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, hi + 0.5)
        }
    };
    let ((x0, x1), (y0, y1)) = (range(x), range(y));
    let ax = Axis { name: &fx.name, unit: &fx.unit, lo: x0, hi: x1, log: fx.log_scale };
    let ay = Axis { name: &fy.name, unit: &fy.unit, lo: y0, hi: y1, log: fy.log_scale };
    // View coordinates: x right, y down in rerun's 2-D view, so y is negated (up).
    let px = |v: f64| ax.at(v) * W;
    let py = |v: f64| -(ay.at(v) * H);
    let higher = family.score.direction == Direction::Higher;
    let mut views = Vec::new();
    // As many columns as the shown points fill (a run over three points of one panel
    // gets one column, not the whole family's four).
    let shown: Vec<usize> = methods.values().flatten().map(|p| p.0).collect();
    let z = panel_feature(family, x, y, &shown);
    let columns = panels(family, z, &shown).len() as u32;
    for (method, scores) in methods {
        let ids: Vec<usize> = scores.iter().map(|s| s.0).collect();
        for (k, (title, members)) in panels(family, z, &ids).into_iter().enumerate() {
            let base = format!("family/{method}/panel{k}");
            let (mut pos, mut col, mut lab) = (Vec::new(), Vec::new(), Vec::new());
            for &(id, s) in scores.iter().filter(|s| members.contains(&s.0)) {
                let c = &family.points[id].context;
                pos.push([px(c[x]), py(c[y])]);
                col.push(score_color(goodness(family, s)));
                let rest: Vec<String> =
                    (0..c.len()).filter(|&i| i != x && i != y).map(|i| format!("{} {}", family.features[i].name, c[i])).collect();
                let rest = if rest.is_empty() { String::new() } else { format!(" ({})", rest.join(", ")) };
                lab.push(format!("{method} p{id}: {s:.3}{rest}"));
            }
            // Labels on hover only: drawn, a dozen of them hide the points.
            let _ = rec.log_static(
                format!("{base}/points"),
                &rr::Points2D::new(pos).with_colors(col).with_labels(lab).with_show_labels(false).with_radii([-7.0]),
            );
            log_axes(rec, &base, &ax, &ay);
            let name = if title.is_empty() { method.clone() } else { format!("{method} — {title}") };
            views.push(space2d(&name, &format!("/{base}")).bounds(SCENE_X, SCENE_Y).node());
        }
    }
    log_colour_bar(rec, "family/legend", higher);
    vertical(vec![
        grid(views, columns.max(1)),
        space2d("colour: normalized score, the same scale for every panel", "/family/legend").node(),
    ])
    .shares(&[8.0, 1.5])
}

/// Per method, a colour for its points and lines (a colour-blind-safe palette).
pub fn method_color(k: usize) -> rr::Color {
    const P: [[u8; 3]; 6] = [[0, 114, 178], [230, 159, 0], [0, 158, 115], [204, 121, 167], [86, 180, 233], [213, 94, 0]];
    let c = P[k % P.len()];
    rr::Color::from_rgb(c[0], c[1], c[2])
}

/// The final normalized score of every point, all methods on one plot with one y scale
/// (x = point id, y = normalized score on [0, 1]: a 0.013 does not fill the panel as
/// 1.0 does). A score outside [0, 1] is drawn on the edge it passed, its label giving
/// the value; hovering a point gives method, id, score and context.
pub fn log_by_point(rec: &rr::RecordingStream, family: &Family, methods: &BTreeMap<String, Vec<(usize, f64)>>) -> Node {
    let ids = methods.values().flatten().map(|p| p.0 as f64);
    let (lo, hi) = ids.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| (a.min(c), b.max(c)));
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, hi + 0.5) };
    let ax = Axis { name: "point id", unit: "1", lo, hi, log: false };
    let ay = Axis { name: "normalized score", unit: "1", lo: 0.0, hi: 1.0, log: false };
    let mut legend = Vec::new();
    // Methods side by side around each id (spread over at most half the spacing
    // between ids): two methods with the same score would otherwise hide one another.
    let spacing = W / (hi - lo) as f32;
    let dodge = |k: usize| (k as f32 - (methods.len() as f32 - 1.0) / 2.0) * spacing / (2.0 * methods.len() as f32);
    for (k, (method, scores)) in methods.iter().enumerate() {
        let (mut pos, mut lab) = (Vec::new(), Vec::new());
        for &(id, s) in scores.iter().filter(|p| p.1.is_finite()) {
            let c = &family.points[id].context;
            let ctx: Vec<String> = family.features.iter().zip(c).map(|(f, v)| format!("{} {v}", f.name)).collect();
            pos.push([ax.at(id as f64) * W + dodge(k), -(ay.at(s.clamp(0.0, 1.0)) * H)]);
            lab.push(format!("{method} p{id}: {s:.3} ({})", ctx.join(", ")));
        }
        let points = rr::Points2D::new(pos).with_colors([method_color(k)]).with_labels(lab).with_show_labels(false).with_radii([-6.0]);
        let _ = rec.log_static(format!("by_point/{method}"), &points);
        legend.push(([W + 0.2, -H + 0.1 * k as f32], method.clone(), method_color(k)));
    }
    let (at, names, colors): (Vec<_>, Vec<_>, Vec<_>) = legend.into_iter().fold((vec![], vec![], vec![]), |mut acc, (a, n, c)| {
        acc.0.push(a);
        acc.1.push(n);
        acc.2.push(c);
        acc
    });
    let _ = rec.log_static("by_point/legend", &rr::Points2D::new(at).with_labels(names).with_colors(colors).with_radii([-6.0]));
    log_axes(rec, "by_point", &ax, &ay);
    let dir = family.score.direction.word();
    space2d(&format!("final normalized score per point, all methods on one scale ({dir}; hover a point for its context)"), "/by_point")
        .node()
}

/// Axes along the panel's left and bottom edges, ticks at round values with their
/// labels, and the features' names and units.
fn log_axes(rec: &rr::RecordingStream, base: &str, x: &Axis<'_>, y: &Axis<'_>) {
    let grey = rr::Color::from_rgb(170, 170, 170);
    // The axes run a little past the range, so points on its edges are not cut off.
    let (mut strips, mut at, mut labels) =
        (vec![vec![[0.0, 0.0], [W + 0.06, 0.0]], vec![[0.0, 0.0], [0.0, -H - 0.06]]], Vec::new(), Vec::new());
    let t = 0.02;
    for v in x.ticks() {
        let p = x.at(v) * W;
        strips.push(vec![[p, 0.0], [p, t]]);
        at.push([p, 0.07]);
        labels.push(short(v));
    }
    for v in y.ticks() {
        let p = -(y.at(v) * H);
        strips.push(vec![[0.0, p], [-t, p]]);
        at.push([-0.1, p]);
        labels.push(short(v));
    }
    at.push([W / 2.0, 0.17]);
    labels.push(format!("{} →", x.title()));
    // Above the top row, not over its points.
    at.push([0.15, -H - 0.3]);
    labels.push(format!("↑ {}", y.title()));
    let _ = rec.log_static(format!("{base}/axes"), &rr::LineStrips2D::new(strips).with_colors([grey]).with_radii([0.003]));
    let _ = rec.log_static(
        format!("{base}/ticks"),
        &rr::Points2D::new(at).with_labels(labels).with_radii([0.001]).with_colors([grey]).with_show_labels(true),
    );
}

/// The colour bar: normalized score 0 to 1 left to right, labelled.
fn log_colour_bar(rec: &rr::RecordingStream, base: &str, higher: bool) {
    let n = 20usize;
    let (w, h) = (W * 2.0 / n as f32, 0.06);
    let centres: Vec<[f32; 2]> = (0..n).map(|i| [(i as f32 + 0.5) * w, 0.0]).collect();
    let colours: Vec<rr::Color> = (0..n).map(|i| score_color((i as f64 + 0.5) / n as f64)).collect();
    // Thick line segments: rerun draws 2-D boxes as outlines only.
    let segments: Vec<Vec<[f32; 2]>> = centres.iter().map(|c| vec![[c[0] - w / 2.0, 0.0], [c[0] + w / 2.0, 0.0]]).collect();
    let _ = rec.log_static(format!("{base}/bar"), &rr::LineStrips2D::new(segments).with_colors(colours).with_radii([h / 2.0]));
    // Left to right: worst to best, whichever way the family's score runs.
    let labels: Vec<String> = if higher {
        vec!["0 (low anchor)".into(), "0.25".into(), "0.5".into(), "0.75".into(), "1 (high anchor)".into()]
    } else {
        vec!["1 (worst)".into(), "0.75".into(), "0.5".into(), "0.25".into(), "0 (best)".into()]
    };
    let raw = if higher { "higher is better" } else { "lower is better" };
    let at: Vec<[f32; 2]> = (0..5).map(|i| [i as f32 * W / 2.0, -0.1]).collect();
    let _ = rec.log_static(
        format!("{base}/labels"),
        &rr::Points2D::new(at)
            .with_labels(labels)
            .with_radii([0.001])
            .with_colors([rr::Color::from_rgb(170, 170, 170)])
            .with_show_labels(true),
    );
    let _ = rec.log_static(
        format!("{base}/title"),
        &rr::Points2D::new([[W, 0.1]])
            .with_labels([format!("normalized score ({raw}): bright = better, clamped to [0, 1]; grey: no score")])
            .with_radii([0.001])
            .with_colors([rr::Color::from_rgb(170, 170, 170)])
            .with_show_labels(true),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        assert_eq!(ticks(0.0, 1.0), vec![0.0, 0.5, 1.0]);
        assert_eq!(ticks(3.7, 41.2), vec![10.0, 20.0, 30.0, 40.0]);
        assert_eq!(ticks(2.0, 2.0), vec![2.0]);
        // Labels print the tick, not its binary rounding.
        assert_eq!(ticks(0.05, 0.45).into_iter().map(short).collect::<Vec<_>>(), ["0.1", "0.2", "0.3", "0.4"]);
        // A log axis: 1-2-5 ticks, or only the decades when those are too many.
        let a = Axis { name: "m", unit: "kg", lo: 0.05, hi: 5.0, log: true };
        assert_eq!(a.ticks(), vec![0.1, 1.0]);
        let a = Axis { name: "m", unit: "kg", lo: 0.1, hi: 10.0, log: true };
        assert_eq!(a.ticks().into_iter().map(short).collect::<Vec<_>>(), ["0.1", "1", "10"]);
        assert!((a.at(1.0) - 0.5).abs() < 1e-6);
        let a = Axis { name: "l", unit: "m", lo: 0.5, hi: 5.0, log: true };
        assert_eq!(a.ticks().into_iter().map(short).collect::<Vec<_>>(), ["0.5", "1", "2", "5"]);
    }

    #[test]
    fn panels_split_by_the_feature_that_varies_among_the_shown_points() {
        // Cart-pole points 0–11 on force_magnifier × gravity: the pole length is the
        // same for all of them, the pole mass is not (points 9–11 are heavier).
        let f = Family::load(Some("cartpole"), None).unwrap();
        let at = |name: &str| f.features.iter().position(|g| g.name == name).unwrap();
        let (x, y) = (at("force_magnifier"), at("gravity"));
        let ids: Vec<usize> = (0..12).collect();
        let z = panel_feature(&f, x, y, &ids);
        assert_eq!(z, Some(at("pole_mass")));
        let p = panels(&f, z, &ids);
        assert_eq!(p.iter().map(|(_, m)| m.len()).collect::<Vec<_>>(), [9, 3]);
        assert_eq!(p[0].0, "pole_mass = 0.01 kg");
        // Within each panel no two points share a position.
        for (_, members) in &p {
            let mut at_xy: Vec<(u64, u64)> =
                members.iter().map(|&i| (f.points[i].context[x].to_bits(), f.points[i].context[y].to_bits())).collect();
            at_xy.sort();
            at_xy.dedup();
            assert_eq!(at_xy.len(), members.len());
        }
        assert_eq!(panel_feature(&f, x, y, &[0, 1]), None, "nothing else varies between points 0 and 1");
        assert_eq!(panels(&f, None, &[0, 1]), vec![(String::new(), vec![0, 1])]);
    }

    #[test]
    fn the_colour_scale_is_absolute_and_clamped() {
        assert_eq!(score_color(0.0), rr::Color::from_rgb(68, 1, 84));
        assert_eq!(score_color(1.0), rr::Color::from_rgb(253, 231, 37));
        assert_eq!(score_color(-3.0), score_color(0.0));
        assert_eq!(score_color(7.0), score_color(1.0));
        assert_eq!(score_color(0.5), rr::Color::from_rgb(33, 145, 140));
        assert_eq!(score_color(f64::NAN), rr::Color::from_rgb(140, 140, 140));
    }
}
