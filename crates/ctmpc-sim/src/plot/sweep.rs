//! The band sweep's trade-off figure.

use std::path::PathBuf;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::run::*;
use super::style::*;
use crate::study::Sweep;
use crate::SimError;

/// The economic band's trade-off: the realised cost and the distance to the reference
/// (its maximum and its mean over the run) against the band `rho` (one point per band of
/// a [`Sweep`], mean over the runs with +-1 std bars), with the line
/// `d = rho` for reference.
///
/// # Errors
/// A message from plotters.
pub fn draw_sweep<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, sweep: &Sweep) -> PlotResult {
    let panels = area.split_evenly((1, 2));
    let rhos: Vec<f64> = sweep.points.iter().map(|p| p.band).collect();
    let x_hi = rhos.iter().copied().fold(0.0, f64::max).max(1e-9) * 1.05;
    let series = [
        (
            &panels[0],
            format!("{}: cost vs band", sweep.scenario),
            format!("cost [{}]", sweep.cost_label),
            sweep
                .points
                .iter()
                .map(|p| (p.band, p.cost))
                .collect::<Vec<_>>(),
        ),
        (
            &panels[1],
            format!("{}: distance to the reference vs band", sweep.scenario),
            "Riemannian distance".to_string(),
            sweep
                .points
                .iter()
                .map(|p| (p.band, p.max_distance))
                .collect(),
        ),
    ];
    for (i, (panel, caption, y_desc, points)) in series.into_iter().enumerate() {
        let values = points
            .iter()
            .flat_map(|(_, s)| [s.mean - s.std, s.mean + s.std])
            .chain(if i == 1 { vec![0.0, x_hi] } else { vec![] });
        let (lo, hi) = range_with_headroom(values, 0.15);
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, caption_style())
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..x_hi, lo..hi)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("band rho (Riemannian radius)")
            .y_desc(y_desc)
            .x_label_formatter(&|v| tidy(*v))
            .y_label_formatter(&|v| format!("{v:.4}"))
            .label_style(label_style())
            .axis_desc_style(label_style())
            .light_line_style(RGBColor(245, 245, 245))
            .draw()
            .map_err(err)?;
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|(r, s)| (*r, s.mean)),
                c.stroke_width(2),
            ))
            .map_err(err)?
            .label(if i == 0 { "mean cost" } else { "max_k d_k" })
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(points.iter().map(|(r, s)| {
                PathElement::new(vec![(*r, s.mean - s.std), (*r, s.mean + s.std)], c)
            }))
            .map_err(err)?;
        chart
            .draw_series(
                points
                    .iter()
                    .map(|(r, s)| Circle::new((*r, s.mean), 4, c.filled())),
            )
            .map_err(err)?;
        if i == 1 {
            let c2 = colour(2);
            chart
                .draw_series(LineSeries::new(
                    sweep.points.iter().map(|p| (p.band, p.mean_distance.mean)),
                    c2.stroke_width(2),
                ))
                .map_err(err)?
                .label("mean_k d_k")
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c2.stroke_width(2))
                });
            chart
                .draw_series(
                    sweep
                        .points
                        .iter()
                        .map(|p| Circle::new((p.band, p.mean_distance.mean), 4, c2.filled())),
                )
                .map_err(err)?;
            let grey = RGBColor(120, 120, 120);
            chart
                .draw_series(std::iter::once(DashedPathElement::new(
                    vec![(0.0, 0.0), (x_hi, x_hi)],
                    5,
                    3,
                    grey.stroke_width(1),
                )))
                .map_err(err)?
                .label("d = rho")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
        }
        draw_legend(&mut chart)?;
    }
    Ok(())
}

/// Write `{dir}/{prefix}_band_sweep.{svg,png}` ([`draw_sweep`]); returns the files.
///
/// # Errors
/// [`SimError::Io`], [`SimError::Plot`].
pub fn write_sweep(sweep: &Sweep, opts: &PlotOptions) -> Result<Vec<PathBuf>, SimError> {
    let size = (opts.size.0 * 2, opts.size.1);
    let stem = format!("{}_band_sweep", opts.prefix);
    write_figure(
        &SweepFigure(sweep),
        &opts.dir,
        &stem,
        (opts.svg, opts.png),
        size,
    )
}

/// The band sweep as a [`Figure`].
struct SweepFigure<'a>(&'a Sweep);

impl Figure for SweepFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> Result<(), String> {
        sweep_on(area, self.0)
    }
}

pub(crate) fn sweep_on<DB: DrawingBackend>(
    area: DrawingArea<DB, Shift>,
    sweep: &Sweep,
) -> PlotResult {
    area.fill(&WHITE).map_err(err)?;
    draw_sweep(&area, sweep)?;
    area.present().map_err(err)
}
