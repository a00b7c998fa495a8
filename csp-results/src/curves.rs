//! Learning curves of both methods per family: test-task return of the deployed policy
//! against environment steps, the mean over seeds as a line and the seeds' min-max range
//! shaded, from each run's `metrics.csv` (the trainer's in-training evaluation, `eval_runs`
//! runs per task).
//!
//! Seeds are aligned by iteration: a point is drawn at an iteration every seed of the method
//! has evaluated, at the seeds' mean env-step count (the data schedule is the same for every
//! seed, so the counts agree or nearly). One PNG per family and setting
//! (`curves/<family>-<setting>.png`) and one overview with every family (`curves.png`).
//!
//! Text uses the DejaVu Sans font csp-train embeds (`csp-train/assets/`).

use anyhow::Result;
use csp_train::config::{PolicyKind, Setting};
use csp_train::run::metrics::Metrics;
use csp_train::run::plots::render_png;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

const CSP_COLOR: RGBColor = RGBColor(214, 39, 40);
const PEARL_COLOR: RGBColor = RGBColor(31, 119, 180);

/// One method's curve: per evaluated iteration, x (mean env steps), mean, min and max.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Band {
    pub seeds: usize,
    pub points: Vec<BandPoint>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BandPoint {
    pub x: f64,
    pub mean: f64,
    pub min: f64,
    pub max: f64,
}

/// The band of `runs` (one metrics table per seed): iterations where every seed has a test
/// return.
pub fn band(runs: &[Metrics]) -> Band {
    let mut by_iter: BTreeMap<i64, Vec<(f64, f64)>> = BTreeMap::new();
    for m in runs {
        for r in &m.rows {
            if let (Some(i), Some(x), Some(y)) =
                (r.get("iteration"), r.get("env_steps"), r.get("test_return"))
                && x.is_finite()
                && y.is_finite()
            {
                by_iter.entry(i as i64).or_default().push((x, y));
            }
        }
    }
    let points = by_iter
        .into_values()
        .filter(|v| v.len() == runs.len())
        .map(|v| {
            let n = v.len() as f64;
            BandPoint {
                x: v.iter().map(|p| p.0).sum::<f64>() / n,
                mean: v.iter().map(|p| p.1).sum::<f64>() / n,
                min: v.iter().map(|p| p.1).fold(f64::INFINITY, f64::min),
                max: v.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max),
            }
        })
        .collect();
    Band {
        seeds: runs.len(),
        points,
    }
}

/// The curves of one family and setting.
#[derive(Clone, Debug)]
pub struct FamilyCurves {
    pub family: String,
    pub setting: Setting,
    pub bands: Vec<(PolicyKind, Band)>,
}

fn label(p: PolicyKind, seeds: usize) -> String {
    let name = match p {
        PolicyKind::Symbolic => "CSP (deployed formula)",
        PolicyKind::Mlp => "PEARL (neural actor)",
    };
    let s = if seeds == 1 { "seed" } else { "seeds" };
    format!("{name}, {seeds} {s}")
}

fn color(p: PolicyKind) -> RGBColor {
    match p {
        PolicyKind::Symbolic => CSP_COLOR,
        PolicyKind::Mlp => PEARL_COLOR,
    }
}

/// Draws one family's chart on `area`.
fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    c: &FamilyCurves,
    font: u32,
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let pts = c.bands.iter().flat_map(|(_, b)| b.points.iter());
    let (mut x1, mut y0, mut y1) = (0.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for p in pts {
        x1 = x1.max(p.x);
        y0 = y0.min(p.min);
        y1 = y1.max(p.max);
    }
    if !y0.is_finite() {
        return Ok(());
    }
    if x1 <= 0.0 {
        x1 = 1.0;
    }
    if y1 - y0 < 1e-9 {
        y1 = y0 + 1.0;
    }
    let pad = (y1 - y0) * 0.05;
    let title = format!("{} ({} setting)", c.family, c.setting.name());
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", font + 6))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x1 * 1.02, (y0 - pad)..(y1 + pad))
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_desc("environment steps")
        .y_desc("test-task return")
        .x_label_formatter(&|v| {
            if *v >= 1e6 {
                format!("{:.1}M", v / 1e6)
            } else if *v >= 1e3 {
                format!("{:.0}k", v / 1e3)
            } else {
                format!("{v:.0}")
            }
        })
        .label_style(("sans-serif", font))
        .draw()
        .map_err(|x| e(&x))?;
    for (p, b) in &c.bands {
        if b.points.is_empty() {
            continue;
        }
        let col = color(*p);
        // The min-max range as one polygon: along the top, back along the bottom.
        let mut poly: Vec<(f64, f64)> = b.points.iter().map(|q| (q.x, q.max)).collect();
        poly.extend(b.points.iter().rev().map(|q| (q.x, q.min)));
        chart
            .draw_series(std::iter::once(Polygon::new(poly, col.mix(0.18).filled())))
            .map_err(|x| e(&x))?;
        chart
            .draw_series(LineSeries::new(
                b.points.iter().map(|q| (q.x, q.mean)),
                col.stroke_width(2),
            ))
            .map_err(|x| e(&x))?
            .label(label(*p, b.seeds))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", font))
        .draw()
        .map_err(|x| e(&x))?;
    Ok(())
}

/// File name of one family's chart.
pub fn file_name(c: &FamilyCurves) -> String {
    format!("{}-{}.png", c.family, c.setting.name())
}

/// Writes one PNG per family into `dir` and the overview (every family, two columns) to
/// `overview`. Families without any evaluated point are left out.
pub fn write(dir: &Path, overview: &Path, curves: &[FamilyCurves]) -> Result<Vec<String>> {
    let drawn: Vec<&FamilyCurves> = curves
        .iter()
        .filter(|c| c.bands.iter().any(|(_, b)| !b.points.is_empty()))
        .collect();
    let mut names = Vec::new();
    for c in &drawn {
        let name = file_name(c);
        render_png(&dir.join(&name), (900, 560), |a| draw(a, c, 15))?;
        names.push(name);
    }
    if !drawn.is_empty() {
        let cols = 2usize.min(drawn.len());
        let rows = drawn.len().div_ceil(cols);
        let size = (700 * cols as u32, 440 * rows as u32);
        render_png(overview, size, |root| {
            let cells = root.split_evenly((rows, cols));
            for (cell, c) in cells.iter().zip(&drawn) {
                draw(cell, c, 13)?;
            }
            Ok(())
        })?;
    }
    Ok(names)
}

#[cfg(test)]
mod tests {
    use super::*;
    use csp_train::run::metrics::Row;

    fn metrics(points: &[(f64, f64, Option<f64>)]) -> Metrics {
        let rows = points
            .iter()
            .map(|&(i, x, y)| {
                let mut r = Row::new();
                r.set("iteration", i);
                r.set("env_steps", x);
                if let Some(y) = y {
                    r.set("test_return", y);
                }
                r
            })
            .collect();
        Metrics { rows }
    }

    #[test]
    fn bands_keep_iterations_every_seed_evaluated() {
        let a = metrics(&[
            (0.0, 100.0, Some(10.0)),
            (1.0, 200.0, Some(20.0)),
            (2.0, 300.0, None),
        ]);
        let b = metrics(&[
            (0.0, 110.0, Some(30.0)),
            (1.0, 210.0, None),
            (2.0, 310.0, Some(5.0)),
        ]);
        let band = band(&[a, b]);
        assert_eq!(band.seeds, 2);
        assert_eq!(
            band.points,
            [BandPoint {
                x: 105.0,
                mean: 20.0,
                min: 10.0,
                max: 30.0
            }]
        );
    }

    #[test]
    fn writes_a_png_per_family_and_an_overview() {
        let m = |o: f64| metrics(&[(0.0, 0.0, Some(o)), (1.0, 1000.0, Some(o + 50.0))]);
        let curves = vec![
            FamilyCurves {
                family: "cartpole-fl-ood".into(),
                setting: Setting::Cpu,
                bands: vec![
                    (PolicyKind::Symbolic, band(&[m(10.0), m(20.0)])),
                    (PolicyKind::Mlp, band(&[m(0.0)])),
                ],
            },
            FamilyCurves {
                family: "empty".into(),
                setting: Setting::Cpu,
                bands: vec![(PolicyKind::Mlp, Band::default())],
            },
        ];
        let dir = tempfile::tempdir().unwrap();
        let names = write(dir.path(), &dir.path().join("all.png"), &curves).unwrap();
        assert_eq!(names, ["cartpole-fl-ood-cpu.png"]);
        let png = std::fs::read(dir.path().join(&names[0])).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert!(dir.path().join("all.png").is_file());
        assert!(!dir.path().join("empty-cpu.png").exists());
    }
}
