//! The inference timings of `benches/inference.rs`, as the small CSV it writes
//! (`results/inference.csv`) and the table reads: one row per family and variant, criterion's
//! median time of one decision (one state in, every action out) with its 95% confidence
//! interval, in nanoseconds.
//!
//! This file is shared: the benchmark includes it by path, so the writer and the reader use
//! one definition of the columns and of the variants' names.

use anyhow::{Result, bail};

/// Header of the CSV.
pub const HEADER: &str = "family,variant,median_ns,low_ns,high_ns";

/// The measured variants: key in the CSV, and what it is.
pub const VARIANTS: [(&str, &str); 6] = [
    (
        "csp-runtime-f32",
        "CSP formula, csp-runtime compiled Program<f32>",
    ),
    (
        "csp-runtime-f64",
        "CSP formula, csp-runtime compiled Program<f64>",
    ),
    (
        "csp-rust-f32",
        "CSP formula, csp-export's generated Rust (f32), compiled in",
    ),
    (
        "csp-rust-f64",
        "CSP formula, csp-export's generated Rust (f64), compiled in",
    ),
    (
        "pearl-candle-1thread",
        "PEARL actor in candle, batch 1, RAYON_NUM_THREADS=1",
    ),
    (
        "pearl-candle-2threads",
        "PEARL actor in candle, batch 1, RAYON_NUM_THREADS=2",
    ),
];

/// One measured variant on one family.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    pub family: String,
    pub variant: String,
    pub median_ns: f64,
    pub low_ns: f64,
    pub high_ns: f64,
}

/// The CSV text of `rows`.
pub fn to_csv(rows: &[Timing]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    for r in rows {
        s.push_str(&format!(
            "{},{},{:.3},{:.3},{:.3}\n",
            r.family, r.variant, r.median_ns, r.low_ns, r.high_ns
        ));
    }
    s
}

/// Parses the CSV; `name` (the file) is used in error messages, with the line number.
pub fn parse_csv(text: &str, name: &str) -> Result<Vec<Timing>> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim() == HEADER => {}
        Some(h) => bail!("{name}:1: expected the header `{HEADER}`, got `{h}`"),
        None => bail!("{name}: empty file, expected the header `{HEADER}`"),
    }
    let mut rows = Vec::new();
    for (k, line) in lines.enumerate() {
        let n = k + 2;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != 5 {
            bail!("{name}:{n}: {} cells, expected 5 ({HEADER})", cells.len());
        }
        if !VARIANTS.iter().any(|(v, _)| *v == cells[1]) {
            let known: Vec<&str> = VARIANTS.iter().map(|(v, _)| *v).collect();
            bail!(
                "{name}:{n}: unknown variant `{}`, expected one of {}",
                cells[1],
                known.join(", ")
            );
        }
        let num = |i: usize, col: &str| -> Result<f64> {
            match cells[i].parse::<f64>() {
                Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
                _ => bail!(
                    "{name}:{n}: column `{col}`: expected a time in ns, got `{}`",
                    cells[i]
                ),
            }
        };
        rows.push(Timing {
            family: cells[0].to_string(),
            variant: cells[1].to_string(),
            median_ns: num(2, "median_ns")?,
            low_ns: num(3, "low_ns")?,
            high_ns: num(4, "high_ns")?,
        });
    }
    Ok(rows)
}

/// The timing of `variant` on `family`, if measured.
pub fn find<'a>(rows: &'a [Timing], family: &str, variant: &str) -> Option<&'a Timing> {
    rows.iter()
        .find(|r| r.family == family && r.variant == variant)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_and_errors_name_the_line() {
        let rows = vec![Timing {
            family: "cartpole-fl-ood".into(),
            variant: "csp-rust-f64".into(),
            median_ns: 12.5,
            low_ns: 12.25,
            high_ns: 13.0,
        }];
        let text = to_csv(&rows);
        assert_eq!(parse_csv(&text, "f.csv").unwrap(), rows);
        assert!(find(&rows, "cartpole-fl-ood", "csp-rust-f64").is_some());
        assert!(find(&rows, "cartpole-fl-ood", "csp-rust-f32").is_none());
        let bad = format!("{HEADER}\ncartpole-fl-ood,csp-rust-f64,fast,1,2\n");
        let e = parse_csv(&bad, "f.csv").unwrap_err().to_string();
        assert!(e.contains("f.csv:2") && e.contains("median_ns"), "{e}");
        let e = parse_csv("a,b\n", "f.csv").unwrap_err().to_string();
        assert!(e.contains("f.csv:1"), "{e}");
        let bad = format!("{HEADER}\ncartpole-fl-ood,gpu,1,1,1\n");
        assert!(
            parse_csv(&bad, "f.csv")
                .unwrap_err()
                .to_string()
                .contains("gpu")
        );
    }
}
