//! The plots of one run.

use std::path::PathBuf;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::decimate::*;
use super::style::*;
use crate::run::Run;
use crate::SimError;

/// A chart over the steps `x0..x1` with a linear `y` range `lo..hi`, its mesh drawn in
/// the style every time plot uses.
pub(crate) fn time_chart<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    caption: impl AsRef<str>,
    span: (f64, f64),
    (lo, hi): (f64, f64),
    y_desc: impl Into<String>,
    y_labels: usize,
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption.as_ref(), caption_style())
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(step_range(span), lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("step k")
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| tidy(*v))
        .y_labels(y_labels)
        .label_style(label_style())
        .axis_desc_style(label_style())
        .light_line_style(RGBColor(245, 245, 245))
        .draw()
        .map_err(err)?;
    Ok(chart)
}
/// The series legend every chart uses: upper right, on a translucent white box.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> PlotResult {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(legend_style())
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()
        .map_err(err)
}

pub(crate) fn legend_style() -> TextStyle<'static> {
    (FONT, 14).into_font().into()
}

/// Each state against its reference, one panel per state (the paper's Fig. 2).
pub fn draw_states<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<N, M, P>,
) -> PlotResult {
    let panels = area.split_evenly((N, 1));
    let span = time_span(run);
    for (i, panel) in panels.iter().enumerate() {
        let label = run
            .state_labels
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("x{}", i + 1));
        let n = run.steps.len() + 1;
        let states = || {
            run.steps
                .iter()
                .map(|r| (r.k as f64, r.state[i]))
                .chain(std::iter::once((span.1, run.final_state[i])))
        };
        let references = || {
            run.steps
                .iter()
                .map(|r| (r.k as f64, r.reference[i]))
                .chain(std::iter::once((span.1, run.final_reference[i])))
        };
        let (lo, hi) = range_with_headroom(states().chain(references()).map(|p| p.1), 0.8);
        let xs = decimate(states(), n, PLOT_BUCKETS);
        let rs = decimate(references(), n, PLOT_BUCKETS);
        let caption = if i == 0 {
            format!(
                "{}: states and references ({})",
                run.scenario, run.controller
            )
        } else {
            String::new()
        };
        let mut chart = time_chart(panel, caption, span, (lo, hi), label.clone(), 6)?;
        let c = colour(i);
        chart
            .draw_series(LineSeries::new(
                xs,
                c.stroke_width(wide_line(steps_spanned(run) + 1)),
            ))
            .map_err(err)?
            .label(format!("{label}: plant x_k"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
        chart
            .draw_series(DashedLineSeries::new(rs, 6, 4, BLACK.stroke_width(1)))
            .map_err(err)?
            .label(format!("{label}: reference x*_k"))
            .legend(|(x, y)| {
                DashedPathElement::new([(x, y), (x + 20, y)], 5, 3, BLACK.stroke_width(1))
            });
        draw_legend(&mut chart)?;
    }
    Ok(())
}

/// The applied input with its bounds.
pub fn draw_input<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<N, M, P>,
) -> PlotResult {
    let span = time_span(run);
    let (lo, hi) = range_with_headroom(
        run.steps
            .iter()
            .flat_map(|r| r.input.iter().copied())
            .chain(box_sides(run.input_lo.iter()))
            .chain(box_sides(run.input_hi.iter())),
        0.2,
    );
    let mut chart = time_chart(
        area,
        format!("input u_k ({})", run.controller),
        span,
        (lo, hi),
        "u",
        8,
    )?;
    for j in 0..M {
        let c = colour(j);
        let pts = decimate(
            run.steps.iter().map(|r| (r.k as f64, r.input[j])),
            run.steps.len(),
            PLOT_BUCKETS,
        );
        chart
            .draw_series(LineSeries::new(
                pts,
                c.stroke_width(wide_line(steps_spanned(run))),
            ))
            .map_err(err)?
            .label(if M == 1 {
                "u_k".to_string()
            } else {
                format!("u_k[{j}]")
            })
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
        let fallbacks = || {
            run.steps
                .iter()
                .filter(|r| r.fallback)
                .map(|r| (r.k as f64, r.input[j]))
        };
        let fb = decimate(fallbacks(), fallbacks().count(), PLOT_BUCKETS);
        if !fb.is_empty() {
            chart
                .draw_series(
                    fb.into_iter()
                        .map(|p| Cross::new(p, 4, RED.stroke_width(1))),
                )
                .map_err(err)?
                .label("fallback step")
                .legend(|(x, y)| Cross::new((x + 10, y), 4, RED.stroke_width(1)));
        }
    }
    let bound = RGBColor(120, 120, 120);
    for (j, (l, h)) in run.input_lo.iter().zip(run.input_hi.iter()).enumerate() {
        for (v, first) in [(*l, true), (*h, false)] {
            // A side left out of the axis range (|v| > BOX_SIDE_LIMIT, an "unbounded"
            // input) is not drawn either: its pixel would overflow the backend's integers.
            if v.is_nan() || v.abs() > BOX_SIDE_LIMIT {
                continue;
            }
            let s = chart
                .draw_series(DashedLineSeries::new(
                    [(span.0, v), (span.1, v)],
                    8,
                    4,
                    bound.stroke_width(1),
                ))
                .map_err(err)?;
            if j == 0 && first {
                s.label("input bounds").legend(move |(x, y)| {
                    DashedPathElement::new([(x, y), (x + 20, y)], 5, 3, bound.stroke_width(1))
                });
            }
        }
    }
    draw_legend(&mut chart)?;
    Ok(())
}

/// The actual disturbance against its forecast.
pub fn draw_disturbance<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<N, M, P>,
) -> PlotResult {
    let span = time_span(run);
    let (lo, hi) = range_with_headroom(
        run.steps.iter().flat_map(|r| {
            (0..P).flat_map(move |j| [r.disturbance[j], r.predicted[j], r.deterministic[j]])
        }),
        0.3,
    );
    let caption = format!("disturbance and forecast ({:?})", run.forecast_model).to_lowercase();
    let mut chart = time_chart(area, caption, span, (lo, hi), "nu", 8)?;
    for j in 0..P {
        let sfx = if P == 1 {
            String::new()
        } else {
            format!("[{j}]")
        };
        let n = run.steps.len();
        let actual = decimate(
            run.steps.iter().map(|r| (r.k as f64, r.disturbance[j])),
            n,
            PLOT_BUCKETS,
        );
        let pred = decimate(
            run.steps.iter().map(|r| (r.k as f64, r.predicted[j])),
            n,
            PLOT_BUCKETS,
        );
        let c = colour(j);
        chart
            .draw_series(LineSeries::new(actual, c.stroke_width(1)))
            .map_err(err)?
            .label(format!("actual nu_k{sfx} (measured)"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(2)));
        let fc = colour(j + 1);
        chart
            .draw_series(LineSeries::new(
                pred,
                fc.stroke_width(wide_line(steps_spanned(run))),
            ))
            .map_err(err)?
            .label(format!("forecast nu_hat_k{sfx} (made at k-1)"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], fc.stroke_width(2)));
    }
    draw_legend(&mut chart)?;
    Ok(())
}

/// The Riemannian distance on a log scale with the bound `(1-beta)^{k/2} d_0`.
pub fn draw_distance<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<N, M, P>,
    beta: Option<f64>,
) -> PlotResult {
    let (first, end) = time_span(run);
    // The final distance (after the last step, at `end`) exists only for a completed run.
    let last = if run.completed() { Some(end) } else { None };
    let x_hi = last.unwrap_or_else(|| run.steps.last().map_or(first, |r| r.k as f64));
    let final_error = (run.final_state - run.final_reference).norm();
    let distances = || {
        run.steps
            .iter()
            .map(|r| (r.k as f64, r.distance))
            .chain(last.map(|x| (x, run.final_distance)))
    };
    let errors = || {
        run.steps
            .iter()
            .map(|r| (r.k as f64, r.error_norm))
            .chain(last.map(|x| (x, final_error)))
    };
    // The length of each distance series (before NaN is left out).
    let n = run.steps.len() + usize::from(last.is_some());
    let d0 = run.steps.first().map_or(0.0, |r| r.distance);
    // No bound for a start on the reference (d_0 at round-off): it would be noise.
    let rate = beta.filter(|_| d0 > ON_REFERENCE).map(|b| (1.0 - b).sqrt());
    // `(1-beta)^{(k - k_0)/2} d_0` at every step of the distance series.
    let bound = move || {
        rate.into_iter()
            .flat_map(move |q| distances().map(move |(x, _)| (x, q.powi((x - first) as i32) * d0)))
    };
    let positive = distances()
        .chain(errors())
        .chain(bound())
        .map(|p| p.1)
        .filter(|v| v.is_finite() && *v > 0.0);
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in positive {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        (lo, hi) = (1e-12, 1.0);
    }
    // Floor: values at machine precision make the log axis unreadable.
    let floor = (hi * 1e-12).max(1e-16);
    lo = lo.max(floor) / 2.0;
    // At least three decades, so that the axis has several labels.
    lo = lo.min(hi * 1e-3);
    hi *= 2.0 * (hi / lo).powf(0.12);
    let caption = if d0 <= ON_REFERENCE {
        format!(
            "distance to the reference ({}; starts on it: round-off level)",
            run.controller
        )
    } else {
        format!("distance to the reference ({})", run.controller)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, caption_style())
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(step_range((first, x_hi)), (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("step k")
        .y_desc("distance (log scale)")
        .y_labels(12)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(label_style())
        .axis_desc_style(label_style())
        .light_line_style(RGBColor(245, 245, 245))
        .draw()
        .map_err(err)?;
    let clamp = |v: f64| v.max(lo);
    let dc = colour(0);
    chart
        .draw_series(LineSeries::new(
            decimate(
                distances()
                    .filter(|(_, v)| v.is_finite())
                    .map(|(k, v)| (k, clamp(v))),
                n,
                PLOT_BUCKETS,
            ),
            dc.stroke_width(wide_line(steps_spanned(run) + usize::from(last.is_some()))),
        ))
        .map_err(err)?
        .label(format!(
            "Riemannian d(x_k, x*_k) [{}]",
            run.distance_measure
        ))
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], dc.stroke_width(2)));
    let ec = colour(2);
    chart
        .draw_series(LineSeries::new(
            decimate(
                errors()
                    .filter(|(_, v)| v.is_finite())
                    .map(|(k, v)| (k, clamp(v))),
                n,
                PLOT_BUCKETS,
            ),
            ec.stroke_width(1),
        ))
        .map_err(err)?
        .label("Euclidean |x_k - x*_k|")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], ec.stroke_width(1)));
    if rate.is_some() {
        let b = beta.unwrap_or(0.0);
        chart
            .draw_series(DashedLineSeries::new(
                decimate(bound().map(|(k, v)| (k, clamp(v))), n, PLOT_BUCKETS),
                8,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(err)?
            .label(format!("bound (1-beta)^(k/2) d_0, beta = {b}"))
            .legend(|(x, y)| {
                DashedPathElement::new([(x, y), (x + 20, y)], 5, 3, BLACK.stroke_width(1))
            });
    }
    draw_legend(&mut chart)?;
    Ok(())
}

/// The four plots in one figure (states | distance / input | disturbance).
pub fn draw_overview<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: &DrawingArea<DB, Shift>,
    run: &Run<N, M, P>,
    beta: Option<f64>,
) -> PlotResult {
    if N <= 2 {
        let cells = area.split_evenly((2, 2));
        draw_states(&cells[0], run)?;
        draw_distance(&cells[1], run, beta)?;
        draw_input(&cells[2], run)?;
        return draw_disturbance(&cells[3], run);
    }
    // More states: the top row as tall as the states need (the states plot's height), the
    // bottom row as one plot.
    let (width, height) = area.dim_in_pixel();
    let top = height * N as u32 * 3 / (N as u32 * 3 + 6);
    let (upper, lower) = area.split_vertically(top);
    let (states, distance) = upper.split_horizontally(width / 2);
    let (input, disturbance) = lower.split_horizontally(width / 2);
    draw_states(&states, run)?;
    draw_distance(&distance, run, beta)?;
    draw_input(&input, run)?;
    draw_disturbance(&disturbance, run)
}

#[derive(Clone, Copy)]
pub(crate) enum Which {
    States,
    Input,
    Disturbance,
    Distance,
    Overview,
}

pub(crate) fn draw_on<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: DrawingArea<DB, Shift>,
    which: Which,
    run: &Run<N, M, P>,
    beta: Option<f64>,
) -> PlotResult {
    area.fill(&WHITE).map_err(err)?;
    match which {
        Which::States => draw_states(&area, run)?,
        Which::Input => draw_input(&area, run)?,
        Which::Disturbance => draw_disturbance(&area, run)?,
        Which::Distance => draw_distance(&area, run, beta)?,
        Which::Overview => draw_overview(&area, run, beta)?,
    }
    area.present().map_err(err)
}

/// Write all plots of a run; returns the files written.
///
/// # Errors
/// [`SimError::Io`] when the folder cannot be created, [`SimError::Plot`] when a backend
/// fails.
pub fn write_plots<const N: usize, const M: usize, const P: usize>(
    run: &Run<N, M, P>,
    opts: &PlotOptions,
) -> Result<Vec<PathBuf>, SimError> {
    let (w, h) = opts.size;
    let jobs = [
        ("states", Which::States, (w, h * N as u32 * 3 / 5 + h / 5)),
        ("input", Which::Input, (w, h)),
        ("disturbance", Which::Disturbance, (w, h)),
        ("distance", Which::Distance, (w, h)),
        (
            "overview",
            Which::Overview,
            if N <= 2 {
                (2 * w, 2 * h)
            } else {
                (2 * w, h * N as u32 * 3 / 5 + h / 5 + h)
            },
        ),
    ];
    let mut written = Vec::new();
    for (name, which, size) in jobs {
        let stem = format!("{}_{name}", opts.prefix);
        written.extend(write_figure(
            &RunFigure {
                which,
                run,
                beta: opts.beta,
            },
            &opts.dir,
            &stem,
            (opts.svg, opts.png),
            size,
        )?);
    }
    Ok(written)
}

/// One panel (or the overview) of a run, as a [`Figure`].
struct RunFigure<'a, const N: usize, const M: usize, const P: usize> {
    which: Which,
    run: &'a Run<N, M, P>,
    beta: Option<f64>,
}

impl<const N: usize, const M: usize, const P: usize> Figure for RunFigure<'_, N, M, P> {
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw_on(area, self.which, self.run, self.beta)
    }
}
