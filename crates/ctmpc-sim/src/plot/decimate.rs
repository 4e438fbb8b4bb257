//! Decimation of long series before they reach plotters.

use super::style::DATA_LIMIT;
use crate::run::Run;

/// The buckets a plotted series is decimated into ([`decimate`]): a plot is at most 1800
/// pixels wide, so this is more than one bucket per pixel column. Series of up to
/// `2 * PLOT_BUCKETS` points (runs of up to 3999 steps) are drawn exactly.
pub(crate) const PLOT_BUCKETS: usize = 2000;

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
pub(crate) fn decimate<I>(points: I, len: usize, buckets: usize) -> Vec<(f64, f64)>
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
pub(crate) fn steps_spanned<const N: usize, const M: usize, const P: usize>(
    run: &Run<N, M, P>,
) -> usize {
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
pub(crate) fn wide_line(len: usize) -> u32 {
    if len > 2 * PLOT_BUCKETS {
        1
    } else {
        2
    }
}
