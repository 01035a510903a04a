//! CSV text of the report's tables.

use crate::sensitivity::SensRow;

/// Write CSV rows into a string (writing into memory cannot fail).
pub fn to_string(rows: impl IntoIterator<Item = Vec<String>>) -> String {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.write_record(&r).expect("CSV into memory");
    }
    String::from_utf8(w.into_inner().expect("CSV into memory")).expect("CSV of strings is UTF-8")
}

/// The sensitivity rows, every weighting.
pub fn sensitivity(rows: &[SensRow]) -> String {
    let head = ["weighting", "selection", "budget", "method", "truth", "mean", "std", "abs_error", "reps"].map(String::from).to_vec();
    let body = rows.iter().map(|r| {
        vec![
            r.weighting.name().to_string(),
            r.selection.name().to_string(),
            r.budget.to_string(),
            r.method.clone(),
            r.truth.to_string(),
            r.mean.to_string(),
            r.std.to_string(),
            r.abs_error.to_string(),
            r.reps.to_string(),
        ]
    });
    to_string(std::iter::once(head).chain(body))
}
