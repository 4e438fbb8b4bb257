//! Plots of a run (plotters; SVG and PNG).
//!
//! - `states`: each state against its reference over time (the paper's Fig. 2);
//! - `input`: the applied input with the input box;
//! - `disturbance`: the actual disturbance, its one-step-ahead forecast and its
//!   deterministic part;
//! - `distance`: `d(x_k, x*_k)` on a log scale with the bound `(1-beta)^{k/2} d_0`
//!   (eq. shrinking_Rdist) and the Euclidean error;
//! - `overview`: the four in one figure.
//!
//! The `x` axis is the step index `k` of the records. A series of a long run is decimated
//! before it reaches plotters (per bucket of consecutive steps its least and its largest
//! value, in order; about 4000 points per series), so that the memory and the size of the
//! files do not grow with the number of steps; runs of up to 3999 steps are drawn exactly.
//!
//! PNG text is rendered with DejaVu Sans (Bitstream Vera licence, shipped in `assets/`),
//! registered with plotters' `ab_glyph` backend, so no system font library is needed.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::{Run, SimError};

static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Distances at or below this are round-off: the run starts on the reference.
const ON_REFERENCE: f64 = 1e-12;

/// The font family name every plot uses.
pub const FONT: &str = "sans-serif";

/// Register the shipped font with plotters (once per process).
pub fn register_fonts() {
    REGISTER.call_once(|| {
        // A bundled, known-good TTF: this cannot fail; if it did, text would be missing,
        // never a panic.
        let _ = register_font(FONT, FontStyle::Normal, DEJAVU_SANS);
        let _ = register_font(FONT, FontStyle::Bold, DEJAVU_SANS);
    });
}

/// What to draw and where.
#[derive(Debug, Clone)]
pub struct PlotOptions {
    /// Output folder.
    pub dir: PathBuf,
    /// File name prefix (e.g. the scenario and controller).
    pub prefix: String,
    /// Write SVG files.
    pub svg: bool,
    /// Write PNG files.
    pub png: bool,
    /// The contraction rate for the distance bound (none: no bound drawn).
    pub beta: Option<f64>,
    /// Pixel size of a single plot.
    pub size: (u32, u32),
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
];

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Sides of a box beyond this magnitude are left out of an axis range: an unbounded box
/// written as `1e308` would make the span overflow (and the tick search never end). Data
/// are never left out (a diverging run is drawn up to where it went).
const BOX_SIDE_LIMIT: f64 = 1e12;

/// The largest magnitude of data an axis range is computed from: spans, margins and
/// headroom of values up to it stay finite.
const DATA_LIMIT: f64 = 1e300;

/// The sides of a box that may set an axis range (see [`BOX_SIDE_LIMIT`]).
fn box_sides<'a>(sides: impl Iterator<Item = &'a f64> + 'a) -> impl Iterator<Item = f64> + 'a {
    sides.copied().filter(|v| v.abs() <= BOX_SIDE_LIMIT)
}

/// `[lo, hi]` of finite values with a margin and `headroom` times the data span added on
/// top (room for a legend); `(-1, 1)` if there is no finite value.
fn range_with_headroom(values: impl Iterator<Item = f64>, headroom: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    // Values are clamped to +-DATA_LIMIT for the range only (they are drawn as they
    // are): a span of data near f64::MAX (a plant driven by noise of std 1e308) would
    // overflow to infinity and the tick search would never end.
    for v in values.filter(|v| v.is_finite()) {
        let v = v.clamp(-DATA_LIMIT, DATA_LIMIT);
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3 * hi.abs().max(1.0));
    (lo - pad, hi + pad + (hi - lo) * headroom)
}

/// A tick label with 3 significant decimals at most and no `-0`.
fn tidy(v: f64) -> String {
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

fn caption_style() -> TextStyle<'static> {
    (FONT, 20).into_font().into()
}

fn label_style() -> TextStyle<'static> {
    (FONT, 15).into_font().into()
}

/// The time axis of a run: from its first recorded step `k` to its last one plus one (the
/// step of `final_state`), taken from the records' [`crate::StepRecord::k`] and never from
/// their positions. A run without steps spans `(0, 0)`.
fn time_span<const N: usize, const M: usize, const P: usize>(run: &Run<N, M, P>) -> (f64, f64) {
    let first = run.steps.first().map_or(0, |r| r.k);
    let end = run.steps.last().map_or(first, |r| r.k + 1);
    (first as f64, end as f64)
}

/// The `x` range of a chart over steps `x0..x1` (at least one step wide).
fn step_range((x0, x1): (f64, f64)) -> std::ops::Range<f64> {
    x0..x1.max(x0 + 1.0)
}

/// The buckets a plotted series is decimated into ([`decimate`]): a plot is at most 1800
/// pixels wide, so this is more than one bucket per pixel column. Series of up to
/// `2 * PLOT_BUCKETS` points (runs of up to 3999 steps) are drawn exactly.
const PLOT_BUCKETS: usize = 2000;

/// Decimate a series for drawing, keeping its extremes: a plot of a 1e5-step run then
/// holds a few thousand points per series instead of 1e5 (plotters keeps every point it
/// is given, and the SVG text holds them all).
///
/// `points` are in `x` order; `len` is how many it yields (an upper bound will do, e.g.
/// before a filter).
///
/// - `len <= 2 * buckets`: every point, unchanged (a short run is drawn exactly).
/// - Otherwise the points are split by position into `buckets` runs of consecutive
///   points of nearly equal length, and each keeps its point of least `y` (the first of
///   equals) and its point of largest `y` (the last of equals), in their order: a spike
///   stays, a flat stretch keeps both ends, and the `x` order is kept.
/// - `y = NaN` is never a bucket's least or largest value; the first NaN point of a
///   bucket is kept in its place, so that it reaches plotters as it does undecimated
///   (the plots that leave NaN out filter it before).
///
/// At most `2 * buckets` points come out (`3 * buckets` with NaN); points beyond `len`
/// go into the last bucket, so the bound holds even when `len` is too small.
fn decimate<I>(points: I, len: usize, buckets: usize) -> Vec<(f64, f64)>
where
    I: IntoIterator<Item = (f64, f64)>,
{
    /// A kept point and its position in the series.
    type Kept = Option<(usize, (f64, f64))>;
    /// Append a bucket's kept points in series order, each once.
    fn flush(out: &mut Vec<(f64, f64)>, mut kept: [Kept; 3]) {
        kept.sort_by_key(|p| p.map(|(i, _)| i));
        let mut last = None;
        for (i, p) in kept.into_iter().flatten() {
            if last != Some(i) {
                out.push(p);
                last = Some(i);
            }
        }
    }
    // Finite values beyond +-DATA_LIMIT are drawn at it, as the axis ranges see them
    // ([`range_with_headroom`]): plotters maps a value far outside its range with an
    // integer overflow.
    let points = points.into_iter().map(|(x, y)| {
        if y.is_finite() {
            (x, y.clamp(-DATA_LIMIT, DATA_LIMIT))
        } else {
            (x, y)
        }
    });
    let buckets = buckets.max(1);
    if len <= 2 * buckets {
        let all: Vec<(f64, f64)> = points.collect();
        let n = all.len();
        return if n <= 2 * buckets {
            all
        } else {
            decimate(all, n, buckets)
        };
    }
    let mut out = Vec::with_capacity(2 * buckets);
    // The current bucket's [least, largest, first NaN].
    let mut kept: [Kept; 3] = [None; 3];
    let mut current = 0;
    for (i, p) in points.enumerate() {
        let bucket = (i.saturating_mul(buckets) / len).min(buckets - 1);
        if bucket != current {
            flush(&mut out, kept);
            kept = [None; 3];
            current = bucket;
        }
        let y = p.1;
        if y.is_nan() {
            kept[2] = kept[2].or(Some((i, p)));
            continue;
        }
        if kept[0].is_none_or(|(_, q)| y < q.1) {
            kept[0] = Some((i, p));
        }
        if kept[1].is_none_or(|(_, q)| y >= q.1) {
            kept[1] = Some((i, p));
        }
    }
    flush(&mut out, kept);
    out
}

/// The steps from the first record to the last (the number of records of a whole run;
/// more for a run thinned for its plots, [`crate::stream::Thinned`]).
fn steps_spanned<const N: usize, const M: usize, const P: usize>(run: &Run<N, M, P>) -> usize {
    match (run.steps.first(), run.steps.last()) {
        (Some(a), Some(b)) => b.k + 1 - a.k.min(b.k),
        _ => 0,
    }
}

/// The stroke width of a series of `len` points that is drawn `2` pixels wide: `1` once
/// it is decimated ([`decimate`]). A decimated series is a zigzag a fraction of a pixel
/// apart, and plotters' bitmap backend fills a polyline wider than one pixel as a single
/// even-odd polygon with unbounded inner miter joins: the zigzag would come out with
/// holes and with spikes beyond the data (one pixel lines are drawn segment by segment).
fn wide_line(len: usize) -> u32 {
    if len > 2 * PLOT_BUCKETS {
        1
    } else {
        2
    }
}

/// A chart over the steps `x0..x1` with a linear `y` range `lo..hi`, its mesh drawn in
/// the style every time plot uses.
fn time_chart<'a, DB: DrawingBackend + 'a>(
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
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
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

fn legend_style() -> TextStyle<'static> {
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
enum Which {
    States,
    Input,
    Disturbance,
    Distance,
    Overview,
}

fn draw_on<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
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
    register_fonts();
    std::fs::create_dir_all(&opts.dir)
        .map_err(|e| SimError::io("create directory", &opts.dir, e))?;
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
        if opts.svg {
            let path = opts.dir.join(format!("{stem}.svg"));
            draw_on(
                SVGBackend::new(&path, size).into_drawing_area(),
                which,
                run,
                opts.beta,
            )
            .map_err(|message| plot_err(&path, message))?;
            written.push(path);
        }
        if opts.png {
            let path = opts.dir.join(format!("{stem}.png"));
            draw_on(
                BitMapBackend::new(&path, size).into_drawing_area(),
                which,
                run,
                opts.beta,
            )
            .map_err(|message| plot_err(&path, message))?;
            written.push(path);
        }
    }
    Ok(written)
}

fn plot_err(path: &Path, message: String) -> SimError {
    SimError::Plot {
        path: path.to_path_buf(),
        message,
    }
}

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
    register_fonts();
    std::fs::create_dir_all(&opts.dir)
        .map_err(|e| SimError::io("create directory", &opts.dir, e))?;
    let size = (opts.size.0, opts.size.1 * 2);
    let mut written = Vec::new();
    let stem = format!("{}_compare", opts.prefix);
    if opts.svg {
        let path = opts.dir.join(format!("{stem}.svg"));
        comparison_on(SVGBackend::new(&path, size).into_drawing_area(), runs)
            .map_err(|m| plot_err(&path, m))?;
        written.push(path);
    }
    if opts.png {
        let path = opts.dir.join(format!("{stem}.png"));
        comparison_on(BitMapBackend::new(&path, size).into_drawing_area(), runs)
            .map_err(|m| plot_err(&path, m))?;
        written.push(path);
    }
    Ok(written)
}

fn comparison_on<DB: DrawingBackend, const N: usize, const M: usize, const P: usize>(
    area: DrawingArea<DB, Shift>,
    runs: &[&Run<N, M, P>],
) -> PlotResult {
    area.fill(&WHITE).map_err(err)?;
    draw_comparison(&area, runs)?;
    area.present().map_err(err)
}

/// The economic band's trade-off: the realised cost and the distance to the reference
/// (its maximum and its mean over the run) against the band `rho` (one point per band of
/// a [`crate::sweep::Sweep`], mean over the runs with +-1 std bars), with the line
/// `d = rho` for reference.
///
/// # Errors
/// A message from plotters.
pub fn draw_sweep<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    sweep: &crate::sweep::Sweep,
) -> PlotResult {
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
pub fn write_sweep(
    sweep: &crate::sweep::Sweep,
    opts: &PlotOptions,
) -> Result<Vec<PathBuf>, SimError> {
    register_fonts();
    std::fs::create_dir_all(&opts.dir)
        .map_err(|e| SimError::io("create directory", &opts.dir, e))?;
    let size = (opts.size.0 * 2, opts.size.1);
    let stem = format!("{}_band_sweep", opts.prefix);
    let mut written = Vec::new();
    if opts.svg {
        let path = opts.dir.join(format!("{stem}.svg"));
        sweep_on(SVGBackend::new(&path, size).into_drawing_area(), sweep)
            .map_err(|m| plot_err(&path, m))?;
        written.push(path);
    }
    if opts.png {
        let path = opts.dir.join(format!("{stem}.png"));
        sweep_on(BitMapBackend::new(&path, size).into_drawing_area(), sweep)
            .map_err(|m| plot_err(&path, m))?;
        written.push(path);
    }
    Ok(written)
}

fn sweep_on<DB: DrawingBackend>(
    area: DrawingArea<DB, Shift>,
    sweep: &crate::sweep::Sweep,
) -> PlotResult {
    area.fill(&WHITE).map_err(err)?;
    draw_sweep(&area, sweep)?;
    area.present().map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Outcome, StepRecord};
    use ctmpc_model::ForecastModel;
    use ctmpc_mpc::{Applied, Status};
    use nalgebra::SVector;

    /// A completed run with one record per step index of `ks` (a slow oscillation around
    /// a constant reference, distances that decay).
    fn run_at(ks: impl IntoIterator<Item = usize>) -> Run<2, 1, 1> {
        let record = |k: usize| {
            let s = (0.05 * k as f64).sin();
            StepRecord {
                k,
                state: SVector::from([1.0 + 0.1 * s, 1.0 - 0.1 * s]),
                reference: SVector::from([1.0, 1.0]),
                input: SVector::from([0.5 * s]),
                reference_input: SVector::zeros(),
                disturbance: SVector::from([0.1 * s]),
                deterministic: SVector::from([0.1 * s]),
                price: f64::NAN,
                predicted: SVector::from([0.1 * s]),
                distance: 0.1 * (-0.01 * k as f64).exp() + 1e-6,
                error_norm: 0.1 * s.abs() + 1e-6,
                state_in_box: true,
                input_in_box: true,
                status: Status::Solved,
                applied: Applied::Optimal,
                fallback: k.is_multiple_of(97),
                iterations: 3,
                kkt_residual: 1e-9,
                contraction_residual: -1e-3,
                step_time: 1e-4,
                faults: ctmpc_mpc::Faults::NONE,
                note: None,
            }
        };
        let steps: Vec<_> = ks.into_iter().map(record).collect();
        Run {
            scenario: "test".into(),
            controller: "ccmpc".into(),
            plant: "plant".into(),
            distance_measure: "riemannian".into(),
            forecast_model: ForecastModel::Deterministic,
            horizon: 1,
            input_lo: SVector::from([-1.0]),
            input_hi: SVector::from([1.0]),
            state_labels: vec!["x1".into(), "x2".into()],
            measured: Vec::new(),
            forecasts: steps.iter().map(|r| r.disturbance).collect(),
            final_state: SVector::from([1.0, 1.0]),
            final_state_in_box: true,
            final_reference: SVector::from([1.0, 1.0]),
            final_distance: 1e-6,
            outcome: Outcome::Completed,
            steps,
        }
    }

    /// Every plot of `run` (the four, the overview and the comparison with itself) as SVG
    /// text.
    fn svgs(run: &Run<2, 1, 1>) -> Vec<String> {
        register_fonts();
        let mut out = Vec::new();
        for which in [
            Which::States,
            Which::Input,
            Which::Disturbance,
            Which::Distance,
            Which::Overview,
        ] {
            let mut text = String::new();
            draw_on(
                SVGBackend::with_string(&mut text, (900, 420)).into_drawing_area(),
                which,
                run,
                Some(0.1),
            )
            .unwrap();
            out.push(text);
        }
        let mut text = String::new();
        comparison_on(
            SVGBackend::with_string(&mut text, (900, 840)).into_drawing_area(),
            &[run, run],
        )
        .unwrap();
        out.push(text);
        out
    }

    /// The number of points of each polyline in an SVG.
    fn polyline_lengths(svg: &str) -> Vec<usize> {
        svg.split("<polyline")
            .skip(1)
            .filter_map(|p| p.split("points=\"").nth(1))
            .filter_map(|p| p.split('"').next())
            .map(|p| p.split_whitespace().count())
            .collect()
    }

    /// A noisy series of `n` points (`y` in `[-1, 1]`) at `x = 0, 1, ...`.
    fn noise(n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| (i as f64, ((i * 7919) % 1000) as f64 / 500.0 - 1.0))
            .collect()
    }

    #[test]
    fn short_series_pass_unchanged() {
        let mut series = noise(2 * PLOT_BUCKETS);
        series[10].1 = f64::NAN;
        series[11].1 = f64::NAN;
        series[20].1 = series[21].1;
        let out = decimate(series.iter().copied(), series.len(), PLOT_BUCKETS);
        assert_eq!(out.len(), series.len());
        for (a, b) in out.iter().zip(&series) {
            assert_eq!(a.0, b.0);
            assert!(a.1 == b.1 || (a.1.is_nan() && b.1.is_nan()));
        }
        assert!(decimate(std::iter::empty(), 0, PLOT_BUCKETS).is_empty());
        assert_eq!(decimate([(0.0, 1.0)], 1, PLOT_BUCKETS), vec![(0.0, 1.0)]);
    }

    #[test]
    fn spikes_survive_decimation_and_the_output_is_bounded_and_ordered() {
        let mut series = noise(100_000);
        series[54_321].1 = 100.0;
        series[77_777].1 = -50.0;
        let out = decimate(series.iter().copied(), series.len(), PLOT_BUCKETS);
        assert!(out.len() <= 2 * PLOT_BUCKETS, "{} points", out.len());
        assert!(out.len() > PLOT_BUCKETS, "{} points", out.len());
        assert!(out.contains(&(54_321.0, 100.0)));
        assert!(out.contains(&(77_777.0, -50.0)));
        assert!(out.windows(2).all(|w| w[0].0 < w[1].0), "x order");
        // Every point is one of the series, and each stretch of 50 keeps its extremes.
        assert!(out.iter().all(|p| series[p.0 as usize] == *p));
        for bucket in series.chunks(50) {
            let lo = bucket.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let hi = bucket.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            let (x0, x1) = (bucket[0].0, bucket[bucket.len() - 1].0);
            let kept: Vec<f64> = out
                .iter()
                .filter(|p| (x0..=x1).contains(&p.0))
                .map(|p| p.1)
                .collect();
            assert!(kept.contains(&lo) && kept.contains(&hi), "bucket at {x0}");
        }
        // A `len` that is too small (or too large) still gives a bounded output.
        let out = decimate(series.iter().copied(), 5_000, PLOT_BUCKETS);
        assert!(out.len() <= 2 * PLOT_BUCKETS, "{} points", out.len());
        let out = decimate(series.iter().copied(), 10, PLOT_BUCKETS);
        assert!(out.len() <= 2 * PLOT_BUCKETS, "{} points", out.len());
        assert!(out.contains(&(54_321.0, 100.0)));
        let out = decimate(series.iter().copied().take(3_000), 100_000, PLOT_BUCKETS);
        assert!(out.len() <= 3_000 && out.contains(&(0.0, series[0].1)));
    }

    #[test]
    fn flat_stretches_keep_both_ends_and_nan_stays_in_place() {
        // Constant: each bucket keeps its first and its last point.
        let flat: Vec<(f64, f64)> = (0..100_000).map(|i| (i as f64, 0.5)).collect();
        let out = decimate(flat.iter().copied(), flat.len(), PLOT_BUCKETS);
        assert_eq!(out.len(), 2 * PLOT_BUCKETS);
        assert_eq!(out.first(), Some(&(0.0, 0.5)));
        assert_eq!(out.last(), Some(&(99_999.0, 0.5)));
        // NaN is never an extreme; a bucket's first NaN is kept in order.
        let mut series = noise(100_000);
        for p in series.iter_mut().skip(40_000).take(3) {
            p.1 = f64::NAN;
        }
        series[40_010].1 = 10.0;
        let out = decimate(series.iter().copied(), series.len(), PLOT_BUCKETS);
        let nan: Vec<f64> = out.iter().filter(|p| p.1.is_nan()).map(|p| p.0).collect();
        assert_eq!(nan, vec![40_000.0]);
        assert!(out.contains(&(40_010.0, 10.0)));
        assert!(out.windows(2).all(|w| w[0].0 < w[1].0), "x order");
        // All NaN: one point per bucket, the bound holds.
        let out = decimate(
            (0..100_000).map(|i| (i as f64, f64::NAN)),
            100_000,
            PLOT_BUCKETS,
        );
        assert_eq!(out.len(), PLOT_BUCKETS);
    }

    #[test]
    fn plots_of_long_runs_hold_a_bounded_number_of_points() {
        // 300 steps: drawn exactly (301 points with the final state).
        let short = svgs(&run_at(0..300));
        assert!(polyline_lengths(&short[0]).contains(&301));
        let long = run_at(0..100_000);
        for (i, svg) in svgs(&long).iter().enumerate() {
            let most = polyline_lengths(svg).into_iter().max().unwrap_or(0);
            assert!(
                (PLOT_BUCKETS..=2 * PLOT_BUCKETS).contains(&most),
                "plot {i}: {most} points"
            );
            assert!(svg.len() < 2_000_000, "plot {i}: {} bytes", svg.len());
        }
    }

    #[test]
    fn the_time_axis_comes_from_the_step_indices() {
        // Steps 5000..5300: positions 0..300 in `run.steps`.
        let run = run_at(5000..5300);
        assert_eq!(time_span(&run), (5000.0, 5300.0));
        assert_eq!(time_span(&run_at(0..0)), (0.0, 0.0));
        for (i, svg) in svgs(&run).iter().enumerate() {
            // A tick label at k = 5000 and none at k = 0 or 100 (positions).
            let labels: Vec<&str> = svg.lines().map(str::trim).collect();
            assert!(labels.contains(&"5000"), "plot {i}: no tick at k = 5000");
            assert!(!labels.contains(&"100"), "plot {i}: ticks at positions");
        }
    }

    #[test]
    fn axis_ranges_ignore_unbounded_box_sides() {
        // An input box of +-1e308 (an "unbounded" input) and data in [-0.3, 0.4].
        let sides = [-1e308, 1e308, f64::INFINITY];
        let (lo, hi) =
            range_with_headroom([-0.3, 0.4].into_iter().chain(box_sides(sides.iter())), 0.2);
        assert!(lo.is_finite() && hi.is_finite() && hi > lo);
        assert!(lo > -1.0 && hi < 1.0, "[{lo}, {hi}]");
        // Nothing finite: the default axis.
        assert_eq!(
            range_with_headroom(box_sides([1e308].iter()).chain([f64::NAN]), 0.2),
            (-1.0, 1.0)
        );
        // Data are never left out: a diverging run's states set the axis.
        let (_, hi) = range_with_headroom([0.5, 1e300].into_iter(), 0.2);
        assert!(hi >= 1e300);
    }
}
