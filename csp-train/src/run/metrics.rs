//! Per-iteration metrics, written as `metrics.csv` in the run directory.
//!
//! The whole file is rewritten atomically after every iteration (it is small), so it always
//! matches the newest checkpoint's history; a resumed run first drops rows the checkpoint
//! does not cover.

use crate::sac::step::StepStats;
use crate::support::fsutil::write_atomic;
use anyhow::{Context, Result, bail};
use std::path::Path;

/// Column names, in file order: the iteration's counters and returns, the gradient step's
/// statistics (named once, by [`StepStats::NAMES`]), then the schedule and the context.
pub const COLUMNS: [&str; 25] = splice(
    [
        "iteration",
        "env_steps",
        "grad_steps",
        "wall_s",
        "collect_steps_per_s",
        "ms_per_grad_step",
        "explore_return",
        "train_return",
        "test_return",
    ],
    StepStats::NAMES,
    [
        "temperature",
        "l0_target",
        "test_kept_paths",
        "train_kept_paths",
        "best_iteration",
        "z_between_within",
        "z_probe_r2",
    ],
);

/// `a`, then `b`, then `c`, as one array (a compile error unless `N` is their total length).
const fn splice<const A: usize, const B: usize, const C: usize, const N: usize>(
    a: [&'static str; A],
    b: [&'static str; B],
    c: [&'static str; C],
) -> [&'static str; N] {
    assert!(
        A + B + C == N,
        "the parts' lengths must add up to the whole's"
    );
    let mut out = [""; N];
    let mut i = 0;
    while i < N {
        out[i] = if i < A {
            a[i]
        } else if i < A + B {
            b[i - A]
        } else {
            c[i - A - B]
        };
        i += 1;
    }
    out
}

/// One row; `None` is an empty cell (e.g. no evaluation that iteration).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Row {
    pub values: Vec<Option<f64>>,
}

impl Row {
    pub fn new() -> Self {
        Self {
            values: vec![None; COLUMNS.len()],
        }
    }

    pub fn set(&mut self, column: &str, v: f64) {
        let i = COLUMNS
            .iter()
            .position(|c| *c == column)
            .unwrap_or_else(|| panic!("unknown metrics column `{column}`"));
        self.values[i] = Some(v);
    }

    pub fn get(&self, column: &str) -> Option<f64> {
        let i = COLUMNS.iter().position(|c| *c == column)?;
        self.values[i]
    }
}

/// The rows of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    pub rows: Vec<Row>,
}

impl Metrics {
    pub fn to_csv(&self) -> String {
        let mut s = COLUMNS.join(",");
        s.push('\n');
        for r in &self.rows {
            let cells: Vec<String> = r
                .values
                .iter()
                .map(|v| match v {
                    None => String::new(),
                    Some(x) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{x:.0}"),
                    Some(x) => format!("{x}"),
                })
                .collect();
            s.push_str(&cells.join(","));
            s.push('\n');
        }
        s
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        write_atomic(path, self.to_csv().as_bytes())
    }

    /// Reads a file written by [`Metrics::save`].
    pub fn load(path: &Path) -> Result<Metrics> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut lines = text.lines();
        let header = lines.next().unwrap_or_default();
        // Files of earlier versions have a prefix of today's columns (new ones are appended);
        // the missing ones read as empty cells.
        let n = header.split(',').count();
        if n > COLUMNS.len() || header != COLUMNS[..n].join(",") {
            bail!(
                "{}: unexpected header (written by another version?)",
                path.display()
            );
        }
        let mut rows = Vec::new();
        for (k, line) in lines.enumerate() {
            let mut cells: Vec<&str> = line.split(',').collect();
            if cells.len() != n {
                bail!(
                    "{}:{}: {} cells, expected {n}",
                    path.display(),
                    k + 2,
                    cells.len(),
                );
            }
            cells.resize(COLUMNS.len(), "");
            let values = cells
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    if c.is_empty() {
                        Ok(None)
                    } else {
                        c.parse::<f64>().map(Some).map_err(|_| {
                            anyhow::anyhow!(
                                "{}:{}: column `{}`: not a number: `{c}`",
                                path.display(),
                                k + 2,
                                COLUMNS[i]
                            )
                        })
                    }
                })
                .collect::<Result<_>>()?;
            rows.push(Row { values });
        }
        Ok(Metrics { rows })
    }

    /// `(x, y)` points of the rows where both columns are present.
    pub fn series(&self, x: &str, y: &str) -> Vec<(f64, f64)> {
        self.rows
            .iter()
            .filter_map(|r| Some((r.get(x)?, r.get(y)?)))
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_with_empty_cells() {
        let mut m = Metrics::default();
        let mut r = Row::new();
        r.set("iteration", 0.0);
        r.set("test_return", 187.25);
        m.rows.push(r);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        m.save(&p).unwrap();
        assert_eq!(Metrics::load(&p).unwrap(), m);
        assert_eq!(m.series("iteration", "test_return"), vec![(0.0, 187.25)]);
        assert!(m.series("iteration", "q_loss").is_empty());
    }

    #[test]
    fn older_files_with_fewer_columns_load_and_others_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        let old = &COLUMNS[..COLUMNS.len() - 1];
        let mut row = vec![""; old.len()];
        row[0] = "3";
        std::fs::write(&p, format!("{}\n{}\n", old.join(","), row.join(","))).unwrap();
        let m = Metrics::load(&p).unwrap();
        assert_eq!(m.rows[0].get("iteration"), Some(3.0));
        assert_eq!(m.rows[0].get("best_iteration"), None);
        std::fs::write(&p, "iteration,bogus\n1,2\n").unwrap();
        assert!(
            Metrics::load(&p)
                .unwrap_err()
                .to_string()
                .contains("unexpected header")
        );
        std::fs::write(&p, format!("{}\n1,2\n", old.join(","))).unwrap();
        let e = Metrics::load(&p).unwrap_err().to_string();
        assert!(e.contains("m.csv:2: 2 cells"), "{e}");
    }
}
