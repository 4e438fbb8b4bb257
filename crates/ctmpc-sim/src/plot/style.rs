//! Fonts, colours, ranges and text styles of the plots.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::run::own::Staged;
use crate::run::Run;
use crate::SimError;

pub(crate) static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
pub(crate) static REGISTER: Once = Once::new();

/// Distances at or below this are round-off: the run starts on the reference.
pub(crate) const ON_REFERENCE: f64 = 1e-12;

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

pub(crate) const COLOURS: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
];

pub(crate) fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

pub(crate) type PlotResult = Result<(), String>;

pub(crate) fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// Sides of a box beyond this magnitude are left out of an axis range: an unbounded box
/// written as `1e308` would make the span overflow (and the tick search never end). Data
/// are never left out (a diverging run is drawn up to where it went).
pub(crate) const BOX_SIDE_LIMIT: f64 = 1e12;

/// The largest magnitude of data an axis range is computed from: spans, margins and
/// headroom of values up to it stay finite.
pub(crate) const DATA_LIMIT: f64 = 1e300;

/// The sides of a box that may set an axis range (see [`BOX_SIDE_LIMIT`]).
pub(crate) fn box_sides<'a>(
    sides: impl Iterator<Item = &'a f64> + 'a,
) -> impl Iterator<Item = f64> + 'a {
    sides.copied().filter(|v| v.abs() <= BOX_SIDE_LIMIT)
}

/// `[lo, hi]` of finite values with a margin and `headroom` times the data span added on
/// top (room for a legend); `(-1, 1)` if there is no finite value.
pub(crate) fn range_with_headroom(values: impl Iterator<Item = f64>, headroom: f64) -> (f64, f64) {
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
pub(crate) fn tidy(v: f64) -> String {
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

pub(crate) fn caption_style() -> TextStyle<'static> {
    (FONT, 20).into_font().into()
}

pub(crate) fn label_style() -> TextStyle<'static> {
    (FONT, 15).into_font().into()
}

/// The time axis of a run: from its first recorded step `k` to its last one plus one (the
/// step of `final_state`), taken from the records' [`crate::StepRecord::k`] and never from
/// their positions. A run without steps spans `(0, 0)`.
pub(crate) fn time_span<const N: usize, const M: usize, const P: usize>(
    run: &Run<N, M, P>,
) -> (f64, f64) {
    let first = run.steps.first().map_or(0, |r| r.k);
    let end = run.steps.last().map_or(first, |r| r.k + 1);
    (first as f64, end as f64)
}

/// The `x` range of a chart over steps `x0..x1` (at least one step wide).
pub(crate) fn step_range((x0, x1): (f64, f64)) -> std::ops::Range<f64> {
    x0..x1.max(x0 + 1.0)
}

/// A figure that can be drawn on any plotters backend (SVG and bitmap alike).
pub(crate) trait Figure {
    /// Draw the whole figure on `area` and present it.
    ///
    /// # Errors
    /// The backend's message.
    fn draw<DB: DrawingBackend>(&self, area: DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Write `{dir}/{stem}.svg` and/or `{dir}/{stem}.png` of `figure` at `size`, each through
/// a temporary file renamed into place when complete ([`Staged`], which creates the
/// folder); returns the files. The one writer of every figure (run plots, comparisons,
/// sweeps); it registers the fonts.
///
/// # Errors
/// [`SimError::Io`], [`SimError::Plot`].
pub(crate) fn write_figure(
    figure: &impl Figure,
    dir: &Path,
    stem: &str,
    (svg, png): (bool, bool),
    size: (u32, u32),
) -> Result<Vec<PathBuf>, SimError> {
    register_fonts();
    let mut written = Vec::new();
    for (ext, wanted) in [("svg", svg), ("png", png)] {
        if !wanted {
            continue;
        }
        let path = dir.join(format!("{stem}.{ext}"));
        let staged = Staged::new(&path)?;
        let drawn = if ext == "svg" {
            figure.draw(SVGBackend::new(staged.part(), size).into_drawing_area())
        } else {
            figure.draw(BitMapBackend::new(staged.part(), size).into_drawing_area())
        };
        drawn.map_err(|message| SimError::Plot {
            path: path.clone(),
            message,
        })?;
        written.push(staged.commit()?);
    }
    Ok(written)
}
