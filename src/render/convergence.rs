//! `convergence.svg`: energy per term against iteration, one panel per iterative stage
//! (the data of [`crate::record::RunRecord::convergence`]), drawn with plotters' SVG
//! backend. Energies are on a log axis; zero energies (weight-0 terms) are left out.

use crate::error::{Error, Result};
use crate::solvers::IterationRecord;
use plotters::prelude::*;
use std::collections::BTreeMap;

/// The energies drawn, clamped into [PLOT_MIN, PLOT_MAX]: plotters' log axis loops forever
/// on subnormal bounds (a weight of 1e-310 gives such energies), and nothing outside this
/// range is worth a tick.
pub const PLOT_MIN: f64 = 1e-100;
pub const PLOT_MAX: f64 = 1e100;

/// Width of the picture and height of one panel, px.
pub const WIDTH: u32 = 720;
pub const PANEL_HEIGHT: u32 = 320;

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::input(format!("convergence.svg: {e}"))
}

/// The SVG text of the convergence plot; `None` when no stage logged iterations.
pub fn convergence_svg(
    convergence: &BTreeMap<String, Vec<IterationRecord>>,
) -> Result<Option<String>> {
    let stages: Vec<(&String, &Vec<IterationRecord>)> =
        convergence.iter().filter(|(_, h)| !h.is_empty()).collect();
    if stages.is_empty() {
        return Ok(None);
    }
    let mut svg = String::new();
    {
        let height = PANEL_HEIGHT * stages.len() as u32;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let panels = root.split_evenly((stages.len(), 1));
        for ((stage, history), area) in stages.iter().zip(panels.iter()) {
            draw_stage(area, stage, history)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(Some(svg))
}

fn draw_stage(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    stage: &str,
    history: &[IterationRecord],
) -> Result<()> {
    // Series: every term, then the total.
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for rec in history {
        let items = rec
            .terms
            .iter()
            .map(|(n, e)| (n.as_str(), *e))
            .chain([("total", rec.total)]);
        for (name, e) in items {
            let k = match series.iter().position(|(n, _)| n == name) {
                Some(k) => k,
                None => {
                    series.push((name.to_string(), Vec::new()));
                    series.len() - 1
                }
            };
            if e.is_finite() && e > 0.0 {
                series[k]
                    .1
                    .push((rec.iter as f64, e.clamp(PLOT_MIN, PLOT_MAX)));
            }
        }
    }
    series.retain(|(_, p)| !p.is_empty());
    let all = series.iter().flat_map(|(_, p)| p.iter());
    let (mut lo, mut hi, mut xmax) = (f64::INFINITY, 0.0f64, 1.0f64);
    for &(x, y) in all {
        lo = lo.min(y);
        hi = hi.max(y);
        if x.is_finite() {
            xmax = xmax.max(x);
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (1e-12, 1.0);
    }
    let (lo, hi) = (lo / 2.0, hi * 2.0);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{stage}: energy per term"),
            ("sans-serif", 18).into_font(),
        )
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..xmax, (lo..hi).log_scale())
        .map_err(plot_error)?;
    chart
        .configure_mesh()
        .x_desc("iteration")
        .x_labels((xmax as usize + 1).min(12))
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("energy")
        .y_label_formatter(&|y| format!("{y:.1e}"))
        .draw()
        .map_err(plot_error)?;
    for (k, (name, points)) in series.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let style = if name == "total" {
            BLACK.stroke_width(2)
        } else {
            color.stroke_width(2)
        };
        chart
            .draw_series(LineSeries::new(points.iter().copied(), style))
            .map_err(plot_error)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 3, style.filled())))
            .map_err(plot_error)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(plot_error)?;
    Ok(())
}

/// Writes `convergence.svg` into `dir`; returns whether there was anything to draw.
pub fn write_convergence_svg(
    dir: &std::path::Path,
    convergence: &BTreeMap<String, Vec<IterationRecord>>,
) -> Result<bool> {
    let Some(svg) = convergence_svg(convergence)? else {
        return Ok(false);
    };
    let path = dir.join("convergence.svg");
    crate::io::write_atomic(&path, |w| w.write_all(svg.as_bytes()))?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Subnormal and huge energies (a weight of 1e-310 once gave them) are clamped: the plot
    /// is drawn, in bounded time.
    #[test]
    fn extreme_energies_do_not_hang_the_plot() {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut c = BTreeMap::new();
            c.insert(
                "bend2d".to_string(),
                (0..4)
                    .map(|i| IterationRecord {
                        iter: i,
                        total: 1e-310 / (i + 1) as f64,
                        terms: vec![
                            ("tiny".into(), 5e-324),
                            ("huge".into(), 1e300),
                            ("nan".into(), f64::NAN),
                        ],
                        lambda: 0.0,
                    })
                    .collect(),
            );
            tx.send(convergence_svg(&c).map(|s| s.is_some())).unwrap();
        });
        let drawn = rx
            .recv_timeout(std::time::Duration::from_secs(30))
            .expect("the plot finished");
        assert!(drawn.unwrap());
    }
}
