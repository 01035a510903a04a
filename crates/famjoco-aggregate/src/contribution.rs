//! Where a method's overall performance comes from: each point's contribution
//! `c_i = p_i · s_{R,i}` to `E_R = Σ c_i` (methodology §1; the thesis's §4.2).

use super::{ScoreTable, TableError};
use serde::Serialize;

/// One point's share of one method's `E_R`.
#[derive(Debug, Clone, Serialize)]
pub struct Contribution {
    pub method: String,
    pub point: usize,
    /// p_i (the family's importance, or the selection's weight).
    pub importance: f64,
    /// s_{R,i}: the point's mean raw score over seeds, normalized.
    pub score: f64,
    /// c_i = p_i · s_{R,i}.
    pub contribution: f64,
}

/// Every (method, point with p_i > 0) contribution, methods in table order, points in
/// id order; the contributions of a method sum to its `E_R`. Errors like `E_R` does
/// when a point with p_i > 0 has no score.
pub fn of_table(t: &ScoreTable) -> Result<Vec<Contribution>, TableError> {
    let mut out = Vec::new();
    for (m, method) in t.methods.iter().enumerate() {
        let means = t.complete_means(m)?;
        for (i, (&p, &s)) in t.importance.iter().zip(&means).enumerate().filter(|(_, (&p, _))| p > 0.0) {
            out.push(Contribution { method: method.clone(), point: t.family.points[i].id, importance: p, score: s, contribution: p * s });
        }
    }
    Ok(out)
}

/// `contributions.csv`: method, point, importance, score, contribution.
pub fn csv(rows: &[Contribution]) -> String {
    let mut s = String::from("method,point,importance,score,contribution\n");
    for r in rows {
        s.push_str(&format!("{},{},{},{},{}\n", r.method, r.point, r.importance, r.score, r.contribution));
    }
    s
}

/// Per method: `E_R` as the sum of its contributions, and the `n` points contributing
/// most — the largest `c_i` for a higher-is-better score, which for a lower-is-better
/// score are the points costing most.
pub fn markdown(rows: &[Contribution], n: usize, higher_is_better: bool) -> String {
    let mut s = String::from("| method | E_R = Σ cᵢ | largest contributions cᵢ = pᵢ · sᵢ (point: cᵢ, share of E_R) |\n|---|---|---|\n");
    let mut methods: Vec<&str> = rows.iter().map(|r| r.method.as_str()).collect();
    methods.dedup();
    for m in methods {
        let mut mine: Vec<&Contribution> = rows.iter().filter(|r| r.method == m).collect();
        let total: f64 = mine.iter().map(|r| r.contribution).sum();
        mine.sort_by(|a, b| b.contribution.total_cmp(&a.contribution).then(a.point.cmp(&b.point)));
        let top: Vec<String> = mine
            .iter()
            .take(n)
            .map(|r| match total != 0.0 {
                true => format!("p{}: {:.4} ({:.1} %)", r.point, r.contribution, 100.0 * r.contribution / total),
                false => format!("p{}: {:.4}", r.point, r.contribution),
            })
            .collect();
        let what = if higher_is_better { "" } else { " (lower is better: these points cost most)" };
        s.push_str(&format!("| {m} | {total:.4} | {}{what} |\n", top.join(", ")));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use famjoco_family::Family;

    #[test]
    fn contributions_sum_to_the_overall_performance() {
        let f = Family::shipped("pendulum5").unwrap();
        let mut t = ScoreTable::new(f, "test");
        for (i, raw) in [20.0, 40.0, 100.0, 200.0, 60.0].into_iter().enumerate() {
            t.push_raw("a", i, raw);
            t.push_raw("a", i, raw + 10.0);
        }
        let rows = of_table(&t).unwrap();
        let means = t.complete_means(0).unwrap();
        let e_r = super::super::stats::overall(&t.importance, &means);
        assert_eq!(rows.len(), 5);
        assert!((rows.iter().map(|r| r.contribution).sum::<f64>() - e_r).abs() < 1e-12);
        // Point 3: (200 + 210) / 2 steps of 200 = 1.025, weighted 1/5.
        assert!((rows[3].contribution - 0.2 * 1.025).abs() < 1e-12, "{:?}", rows[3]);
        let md = markdown(&rows, 2, false);
        assert!(md.contains("| a | 0.4450 | p3: 0.2050 (46.1 %), p2: 0.1050 (23.6 %) (lower is better"), "{md}");
        assert!(csv(&rows).starts_with("method,point,importance,score,contribution\na,0,0.2,0.125,0.025"), "{}", csv(&rows));
    }
}
