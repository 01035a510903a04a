//! The point-MDP-vs-family headline (methodology §6) and its Markdown / CSV / JSON forms.

use super::profile::dominance_pairs;
use super::stats::{summarize, MethodSummary};
use super::{ScoreTable, TableError};
use famjoco_family::{Direction, SCORE_TOLERANCE};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct SpecialScores {
    /// nominal / generic / simplified.
    pub kind: String,
    pub point: usize,
    pub context: String,
    /// Per method (table order); None where the point has no score.
    pub scores: Vec<Option<f64>>,
    /// Rank per method (1 = best; ties share the mean rank).
    pub ranks: Vec<Option<f64>>,
    /// Kendall's tau-b between this point's ranking and the family (E_R) ranking.
    pub kendall_tau: Option<f64>,
    /// s_point − E_R per method.
    pub gaps: Vec<Option<f64>>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Headline {
    pub family: String,
    pub metric: String,
    pub direction: Direction,
    /// How E_R was obtained ("full family" or the selection used).
    pub estimate: String,
    pub level: f64,
    pub methods: Vec<MethodSummary>,
    pub family_ranks: Vec<f64>,
    pub special: Vec<SpecialScores>,
    /// (A, B): A's performance profile dominates B's.
    pub dominance: Vec<(String, String)>,
}

/// Equal within [`SCORE_TOLERANCE`] (relative): a tie, not a ranking.
pub fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= SCORE_TOLERANCE * (1.0 + a.abs().max(b.abs()))
}

/// Ranks, 1 = best, ties (within [`SCORE_TOLERANCE`]) get their mean rank.
pub fn ranks(values: &[f64], direction: Direction) -> Vec<f64> {
    let better = |a: f64, b: f64| {
        !same(a, b)
            && match direction {
                Direction::Higher => a > b,
                Direction::Lower => a < b,
            }
    };
    values
        .iter()
        .map(|&v| {
            let above = values.iter().filter(|&&w| better(w, v)).count() as f64;
            let ties = values.iter().filter(|&&w| same(w, v)).count() as f64;
            above + (ties + 1.0) / 2.0
        })
        .collect()
}

/// Kendall's tau-b of two paired samples (None when undefined).
pub fn kendall_tau(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len();
    let (mut conc, mut disc, mut ta, mut tb) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        for j in i + 1..n {
            let (x, y) = ((a[i] - a[j]).signum(), (b[i] - b[j]).signum());
            let (xa, ya) = (same(a[i], a[j]), same(b[i], b[j]));
            match (xa, ya) {
                (true, true) => {}
                (true, false) => ta += 1.0,
                (false, true) => tb += 1.0,
                (false, false) if x == y => conc += 1.0,
                _ => disc += 1.0,
            }
        }
    }
    let denom = ((conc + disc + ta) * (conc + disc + tb)).sqrt();
    (denom > 0.0).then(|| (conc - disc) / denom)
}

pub fn headline(table: &ScoreTable, estimate: &str, reps: usize, level: f64, seed: u64) -> Result<Headline, TableError> {
    let f = &table.family;
    let p = &table.importance;
    let mut means = Vec::new();
    let mut methods = Vec::new();
    for (m, name) in table.methods.iter().enumerate() {
        let s = table.complete_means(m)?;
        methods.push(summarize(name, p, &table.scores[m], &s, &f.score, reps, level, seed.wrapping_add(m as u64)));
        means.push(s);
    }
    let overall: Vec<f64> = methods.iter().map(|m| m.overall).collect();
    let family_ranks = ranks(&overall, f.score.direction);
    let mut special = Vec::new();
    for (kind, sp) in f.special.iter() {
        let scores: Vec<Option<f64>> = (0..table.methods.len()).map(|m| table.point_means(m)[sp.id]).collect();
        let complete: Option<Vec<f64>> = scores.iter().copied().collect();
        let point_ranks = complete.as_ref().map(|v| ranks(v, f.score.direction));
        special.push(SpecialScores {
            kind: kind.to_string(),
            point: sp.id,
            context: f.describe(&f.points[sp.id].context),
            ranks: match &point_ranks {
                Some(r) => r.iter().map(|x| Some(*x)).collect(),
                None => vec![None; scores.len()],
            },
            kendall_tau: point_ranks.as_ref().and_then(|r| kendall_tau(r, &family_ranks)),
            gaps: scores.iter().zip(&overall).map(|(s, e)| s.map(|s| s - e)).collect(),
            scores,
        });
    }
    Ok(Headline {
        family: f.name.clone(),
        metric: f.score.metric.clone(),
        direction: f.score.direction,
        estimate: estimate.to_string(),
        level,
        dominance: dominance_pairs(&table.methods, p, &means, f.score.direction),
        family_ranks,
        special,
        methods,
    })
}

fn opt(x: Option<f64>, prec: usize) -> String {
    x.map(|v| format!("{v:.prec$}")).unwrap_or_else(|| "—".into())
}

/// Markdown tables (no charts).
pub fn markdown(h: &Headline) -> String {
    let mut s = String::new();
    let lvl = (h.level * 100.0).round();
    s.push_str(&format!(
        "Family `{}`, normalized score of `{}` ({}); E_R from the {}.\n\n",
        h.family,
        h.metric,
        h.direction.word(),
        h.estimate
    ));
    s.push_str(&format!(
        "| method | E_R | {lvl}% interval | weighted median | IQM | failure mass | worst decile | family rank | points | runs |\n"
    ));
    s.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for (m, r) in h.methods.iter().zip(&h.family_ranks) {
        s.push_str(&format!(
            "| {} | {:.4} | [{:.4}, {:.4}] | {:.4} | {:.4} | {:.3} | {:.4} | {} | {} | {} |\n",
            m.method, m.overall, m.ci_low, m.ci_high, m.weighted_median, m.iqm, m.failure_mass, m.worst_decile, r, m.points, m.runs
        ));
    }
    if !h.special.is_empty() {
        s.push_str("\n**Point MDP vs family.** Score on each special point, its rank (1 = best), and the signed gap s_point − E_R.\n\n");
        s.push_str("| point | method | score | rank | gap to E_R | family rank |\n|---|---|---|---|---|---|\n");
        for sp in &h.special {
            for (k, m) in h.methods.iter().enumerate() {
                s.push_str(&format!(
                    "| {} (id {}: {}) | {} | {} | {} | {} | {} |\n",
                    sp.kind,
                    sp.point,
                    sp.context,
                    m.method,
                    opt(sp.scores[k], 4),
                    opt(sp.ranks[k], 1),
                    opt(sp.gaps[k], 4),
                    h.family_ranks[k]
                ));
            }
        }
        s.push('\n');
        for sp in &h.special {
            let changed = sp.ranks.iter().zip(&h.family_ranks).any(|(a, b)| a.is_some_and(|a| a != *b));
            s.push_str(&format!(
                "- {} point ranking vs family ranking: Kendall's tau = {}{}\n",
                sp.kind,
                opt(sp.kendall_tau, 3),
                if changed { " — **the ranking changes**" } else { " — same ranking" }
            ));
        }
    }
    s.push_str("\n**Stochastic dominance** (performance profiles): ");
    if h.dominance.is_empty() {
        s.push_str("no method dominates another.\n");
    } else {
        let pairs: Vec<String> = h.dominance.iter().map(|(a, b)| format!("{a} ≻ {b}")).collect();
        s.push_str(&pairs.join(", "));
        s.push_str(".\n");
    }
    s
}

pub fn csv(h: &Headline) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head = vec!["method", "overall", "ci_low", "ci_high", "weighted_median", "iqm", "failure_mass", "worst_decile", "family_rank"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    for sp in &h.special {
        head.push(format!("{}_score", sp.kind));
        head.push(format!("{}_rank", sp.kind));
        head.push(format!("{}_gap", sp.kind));
    }
    w.write_record(&head).expect("in-memory csv");
    for (k, m) in h.methods.iter().enumerate() {
        let mut row = vec![
            m.method.clone(),
            m.overall.to_string(),
            m.ci_low.to_string(),
            m.ci_high.to_string(),
            m.weighted_median.to_string(),
            m.iqm.to_string(),
            m.failure_mass.to_string(),
            m.worst_decile.to_string(),
            h.family_ranks[k].to_string(),
        ];
        for sp in &h.special {
            for v in [sp.scores[k], sp.ranks[k], sp.gaps[k]] {
                row.push(v.map(|x| x.to_string()).unwrap_or_default());
            }
        }
        w.write_record(&row).expect("in-memory csv");
    }
    String::from_utf8(w.into_inner().expect("in-memory csv")).expect("utf-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_with_ties_and_direction() {
        assert_eq!(ranks(&[0.9, 0.5, 0.9, 0.1], Direction::Higher), vec![1.5, 3.0, 1.5, 4.0]);
        assert_eq!(ranks(&[3.0, 1.0, 2.0], Direction::Lower), vec![3.0, 1.0, 2.0]);
    }

    #[test]
    fn kendall_tau_known_answers() {
        assert_eq!(kendall_tau(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), Some(1.0));
        assert_eq!(kendall_tau(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]), Some(-1.0));
        assert_eq!(kendall_tau(&[1.0, 2.0, 3.0, 4.0], &[1.0, 3.0, 2.0, 4.0]), Some(4.0 / 6.0));
        // tau-b with a tie: pairs (1,2) tied in a.
        let t = kendall_tau(&[1.0, 1.0, 2.0], &[1.0, 2.0, 3.0]).unwrap();
        assert!((t - 2.0 / (2.0f64 * 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(kendall_tau(&[1.0], &[1.0]), None);
    }
}
