//! All controllers of a scenario in one overview.

use std::path::PathBuf;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::decimate::*;
use super::run::*;
use super::style::*;
use crate::run::Run;
use crate::SimError;

/// The controllers of a comparison side by side: `|x_k - x*_k|` on a log scale and the
/// inputs `u_k` (first input component), one colour per run. Runs that did not complete
/// are left out (a diverged run would flatten every other curve).
pub fn draw_comparison<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: &DrawingArea<DB, Shift>,
    runs: &[&Run<N, M, P>],
) -> PlotResult {
    let runs: Vec<&&Run<N, M, P>> = runs.iter().filter(|r| r.completed()).collect();
    let panels = area.split_evenly((2, 1));
    // One time axis for all runs: from the earliest first step to the latest final state.
    let span = runs
        .iter()
        .map(|r| time_span(r))
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
        .unwrap_or((0.0, 1.0));
    let scenario = runs.first().map_or("", |r| r.scenario.as_str());
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for r in &runs {
        for s in &r.steps {
            if s.error_norm.is_finite() && s.error_norm > 0.0 {
                lo = lo.min(s.error_norm);
                hi = hi.max(s.error_norm);
            }
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (1e-12, 1.0);
    }
    lo = lo.max(hi * 1e-14) / 2.0;
    hi *= 20.0;
    let mut chart = ChartBuilder::on(&panels[0])
        .caption(
            format!("{scenario}: tracking error by controller"),
            caption_style(),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(step_range(span), (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("step k")
        .y_desc("|x_k - x*_k| (log scale)")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(label_style())
        .axis_desc_style(label_style())
        .light_line_style(RGBColor(245, 245, 245))
        .draw()
        .map_err(err)?;
    for (i, r) in runs.iter().enumerate() {
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(
                decimate(
                    r.steps
                        .iter()
                        .filter(|s| s.error_norm.is_finite())
                        .map(|s| (s.k as f64, s.error_norm.max(lo))),
                    r.steps.len(),
                    PLOT_BUCKETS,
                ),
                c.stroke_width(wide_line(steps_spanned(r))),
            ))
            .map_err(err)?
            .label(r.controller.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    draw_legend(&mut chart)?;

    let (ulo, uhi) = range_with_headroom(
        runs.iter()
            .flat_map(|r| r.steps.iter().map(|s| s.input[0]))
            .chain(runs.iter().flat_map(|r| {
                box_sides(r.input_lo.iter().take(1)).chain(box_sides(r.input_hi.iter().take(1)))
            })),
        0.25,
    );
    let mut chart = ChartBuilder::on(&panels[1])
        .caption("input u_k by controller", caption_style())
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(step_range(span), ulo..uhi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("step k")
        .y_desc("u")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| tidy(*v))
        .label_style(label_style())
        .axis_desc_style(label_style())
        .light_line_style(RGBColor(245, 245, 245))
        .draw()
        .map_err(err)?;
    for (i, r) in runs.iter().enumerate() {
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(
                decimate(
                    r.steps.iter().map(|s| (s.k as f64, s.input[0])),
                    r.steps.len(),
                    PLOT_BUCKETS,
                ),
                c.stroke_width(1),
            ))
            .map_err(err)?
            .label(r.controller.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    draw_legend(&mut chart)?;
    Ok(())
}

/// Write `{dir}/{prefix}_compare.{svg,png}` ([`draw_comparison`]); returns the files.
///
/// # Errors
/// [`SimError::Io`], [`SimError::Plot`].
pub fn write_comparison<const N: usize, const M: usize, const P: usize>(
    runs: &[&Run<N, M, P>],
    opts: &PlotOptions,
) -> Result<Vec<PathBuf>, SimError> {
    let size = (opts.size.0, opts.size.1 * 2);
    let stem = format!("{}_compare", opts.prefix);
    write_figure(
        &ComparisonFigure(runs),
        &opts.dir,
        &stem,
        (opts.svg, opts.png),
        size,
    )
}

/// The runs of one scenario side by side, as a [`Figure`].
struct ComparisonFigure<'a, 'b, const N: usize, const M: usize, const P: usize>(
    &'a [&'b Run<N, M, P>],
);

impl<const N: usize, const M: usize, const P: usize> Figure for ComparisonFigure<'_, '_, N, M, P> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> Result<(), String> {
        comparison_on(area, self.0)
    }
}

pub(crate) fn comparison_on<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: DrawingArea<DB, Shift>,
    runs: &[&Run<N, M, P>],
) -> PlotResult {
    area.fill(&WHITE).map_err(err)?;
    draw_comparison(&area, runs)?;
    area.present().map_err(err)
}
