//! PNG plots of a run's metrics (plotters, drawn in memory, encoded with `png`, written
//! atomically):
//!
//! * `returns.png`: deployed-policy returns on the train and test tasks against environment
//!   steps (the learning curves);
//! * `l0.png`: the expected L0 norm ratio of the masks and its scheduled target against
//!   iterations (the appendix's Figure 2);
//! * `penalty.png`: the operator penalty L_penalty (the appendix's Figure 1);
//! * `losses.png`: critic loss, actor loss and KL;
//! * `context.png`: the linear probe's R^2 from z to the train tasks' parameters (runs with an
//!   encoder);
//!
//! and [`ablation_chart`], the context ablation's returns per test task.
//!
//! Text is drawn with DejaVu Sans, embedded from `assets/` (plotters' `ab_glyph` backend needs
//! a TrueType font; its license is in `assets/DejaVuSans-LICENSE.txt`).

use crate::run::metrics::Metrics;
use crate::support::fsutil::write_atomic;
use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
const SIZE: (u32, u32) = (900, 560);
static REGISTER: Once = Once::new();

/// Registers the embedded font as plotters' `sans-serif` (once per process): the charts' text
/// must not depend on the fonts a machine has.
fn register_font() {
    REGISTER.call_once(|| {
        // The embedded file is a valid TrueType font; a failure would only lose the text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a chart.
#[derive(Debug)]
pub struct Series<'a> {
    pub label: &'a str,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
}

fn bounds(series: &[Series]) -> Option<((f64, f64), (f64, f64))> {
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return None;
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    Some(((x0, x1), (y0 - pad, y1 + pad)))
}

/// Draws a line chart into a PNG file; does nothing when no series has points.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
) -> Result<()> {
    let Some(((x0, x1), (y0, y1))) = bounds(series) else {
        return Ok(());
    };
    render_png(path, SIZE, |root| {
        let err = |e: &dyn std::fmt::Display| e.to_string();
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| err(&e))?;
        for s in series.iter().filter(|s| !s.points.is_empty()) {
            let color = s.color;
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))
                .map_err(|e| err(&e))?
                .label(s.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(|e| err(&e))
    })
}

/// Renders into an RGB buffer of `size` with `f` (on a white background, with the embedded
/// font) and writes it as a PNG, atomically. Every chart of csp-train and csp-results goes
/// through here.
pub fn render_png(
    path: &Path,
    size: (u32, u32),
    f: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
) -> Result<()> {
    register_font();
    let (w, h) = size;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        f(&root).map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
        root.present()
            .map_err(|e| anyhow!("drawing {}: {e}", path.display()))?;
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc
            .write_header()
            .map_err(|e| anyhow!("encoding {}: {e}", path.display()))?;
        wr.write_image_data(&buf)
            .map_err(|e| anyhow!("encoding {}: {e}", path.display()))?;
    }
    write_atomic(path, &bytes)
}

const BLUE_: RGBColor = RGBColor(31, 119, 180);
const ORANGE_: RGBColor = RGBColor(255, 127, 14);
const GREEN_: RGBColor = RGBColor(44, 160, 44);
const RED_: RGBColor = RGBColor(214, 39, 40);

/// Writes every plot of a run into `dir`.
pub fn write_all(dir: &Path, m: &Metrics, title: &str) -> Result<()> {
    line_chart(
        &dir.join("returns.png"),
        &format!("{title}: return of the deployed policy"),
        "environment steps",
        "return",
        &[
            Series {
                label: "test tasks",
                points: m.series("env_steps", "test_return"),
                color: RED_,
            },
            Series {
                label: "train tasks",
                points: m.series("env_steps", "train_return"),
                color: BLUE_,
            },
            Series {
                label: "exploration (train)",
                points: m.series("env_steps", "explore_return"),
                color: GREEN_,
            },
        ],
    )?;
    line_chart(
        &dir.join("l0.png"),
        &format!("{title}: L0 norm ratio of the masks"),
        "iteration",
        "ratio of all weights",
        &[
            Series {
                label: "expected L0 (sum p / weights)",
                points: m.series("iteration", "expected_l0"),
                color: BLUE_,
            },
            Series {
                label: "target l_target",
                points: m.series("iteration", "l0_target"),
                color: ORANGE_,
            },
        ],
    )?;
    line_chart(
        &dir.join("penalty.png"),
        &format!("{title}: operator penalty"),
        "iteration",
        "L_penalty",
        &[Series {
            label: "L_penalty (mean over the iteration)",
            points: m.series("iteration", "penalty"),
            color: RED_,
        }],
    )?;
    line_chart(
        &dir.join("losses.png"),
        &format!("{title}: losses"),
        "iteration",
        "loss",
        &[
            Series {
                label: "critic",
                points: m.series("iteration", "q_loss"),
                color: BLUE_,
            },
            Series {
                label: "actor (SAC part)",
                points: m.series("iteration", "actor_loss"),
                color: ORANGE_,
            },
            Series {
                label: "KL",
                points: m.series("iteration", "kl"),
                color: GREEN_,
            },
        ],
    )?;
    line_chart(
        &dir.join("context.png"),
        &format!("{title}: how much z tells the train tasks apart"),
        "iteration",
        "cross-validated R^2",
        &[Series {
            label: "linear probe z -> task parameters",
            points: m.series("iteration", "z_probe_r2"),
            color: BLUE_,
        }],
    )
}

/// The context ablation's mean return per test task under each choice of z.
pub fn ablation_chart(
    path: &Path,
    title: &str,
    a: &crate::inference::ablation::ContextAblation,
) -> Result<()> {
    let colors = [RED_, BLUE_, GREEN_, ORANGE_];
    let labels = [
        "own z",
        "far train task's z",
        "next test task's z",
        "prior mean z = 0",
    ];
    let series: Vec<Series> = a
        .per_task
        .iter()
        .zip(colors.into_iter().zip(labels))
        .map(|(returns, (color, label))| Series {
            label,
            points: returns
                .iter()
                .enumerate()
                .map(|(k, &r)| (k as f64, r))
                .collect(),
            color,
        })
        .collect();
    line_chart(
        path,
        title,
        "test task",
        "return of the deployed policy",
        &series,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::metrics::Row;

    #[test]
    fn writes_png_files() {
        let mut m = Metrics::default();
        for i in 0..5 {
            let mut r = Row::new();
            r.set("iteration", i as f64);
            r.set("env_steps", 1000.0 * i as f64);
            r.set("test_return", 20.0 * i as f64);
            r.set("expected_l0", 1.0 / (1.0 + i as f64));
            m.rows.push(r);
        }
        let dir = tempfile::tempdir().unwrap();
        write_all(dir.path(), &m, "test").unwrap();
        let png = std::fs::read(dir.path().join("returns.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        assert!(dir.path().join("l0.png").exists());
        // No points: no file, no error.
        assert!(!dir.path().join("penalty.png").exists());
    }
}
