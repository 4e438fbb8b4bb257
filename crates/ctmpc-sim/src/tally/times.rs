//! Step times of a run for their quantiles.

use super::summary::quantile_of_sorted;

/// Step times of a run for their quantiles, in memory that does not grow with the run:
/// the first [`StepTimes::EXACT`] times are kept (their quantiles are exact); beyond
/// that they are counted in a histogram of 64 logarithmic bins per octave between
/// `2^-40 s` and `2^10 s` (a quantile is then within 0.6 % of the exact one).
#[derive(Debug, Clone, Default)]
pub struct StepTimes {
    exact: Vec<f64>,
    /// Counts per bin once the exact list is full (allocated ahead by
    /// [`StepTimes::with_capacity`] for a long run).
    bins: Vec<u64>,
    histogram: bool,
    count: u64,
    min: f64,
    max: f64,
}

impl StepTimes {
    /// The number of times kept exactly.
    pub const EXACT: usize = 1 << 16;
    const PER_OCTAVE: f64 = 64.0;
    const LOWEST_OCTAVE: f64 = -40.0;
    const BINS: usize = 50 * 64;

    fn bin(t: f64) -> usize {
        let b = ((t.log2() - Self::LOWEST_OCTAVE) * Self::PER_OCTAVE).floor();
        if b.is_nan() || b < 0.0 {
            0
        } else {
            (b as usize).min(Self::BINS - 1)
        }
    }

    /// The geometric centre of bin `b`.
    fn centre(b: usize) -> f64 {
        ((b as f64 + 0.5) / Self::PER_OCTAVE + Self::LOWEST_OCTAVE).exp2()
    }

    /// Room for `steps` times without allocating while they are added.
    pub fn with_capacity(steps: usize) -> Self {
        Self {
            exact: Vec::with_capacity(steps.min(Self::EXACT)),
            bins: if steps > Self::EXACT {
                vec![0; Self::BINS]
            } else {
                Vec::new()
            },
            ..Self::default()
        }
    }

    /// Add a time (`NaN` is left out).
    pub fn push(&mut self, t: f64) {
        if t.is_nan() {
            return;
        }
        if self.count == 0 {
            (self.min, self.max) = (t, t);
        } else {
            (self.min, self.max) = (self.min.min(t), self.max.max(t));
        }
        self.count += 1;
        if !self.histogram && self.exact.len() < Self::EXACT {
            self.exact.push(t);
            return;
        }
        if !self.histogram {
            // The exact list is full: count it into the histogram and free it.
            if self.bins.len() != Self::BINS {
                self.bins = vec![0; Self::BINS];
            }
            for v in std::mem::take(&mut self.exact) {
                self.bins[Self::bin(v)] += 1;
            }
            self.histogram = true;
        }
        self.bins[Self::bin(t)] += 1;
    }

    /// The `q`-quantile (`0 <= q <= 1`) by linear interpolation between order
    /// statistics, as [`quantile`](crate::tally::quantile); `NaN` without times. Exact while at most
    /// [`StepTimes::EXACT`] times were added; otherwise from the bins' centres, kept
    /// within the least and the largest time.
    pub fn quantile(&self, q: f64) -> f64 {
        self.quantiles([q])[0]
    }

    /// Several quantiles ([`StepTimes::quantile`]) from one sorted copy of the times.
    pub fn quantiles<const K: usize>(&self, qs: [f64; K]) -> [f64; K] {
        if !self.histogram {
            let mut v = self.exact.clone();
            // Unstable: no scratch buffer; equal times are indistinguishable.
            v.sort_unstable_by(f64::total_cmp);
            return qs.map(|q| quantile_of_sorted(&v, q));
        }
        qs.map(|q| {
            let pos = q.clamp(0.0, 1.0) * (self.count - 1) as f64;
            let (lo, hi) = (pos.floor() as u64, pos.ceil() as u64);
            let frac = pos - lo as f64;
            let at = |rank: u64| {
                let mut seen = 0;
                for (b, &c) in self.bins.iter().enumerate() {
                    seen += c;
                    if seen > rank {
                        return Self::centre(b).clamp(self.min, self.max);
                    }
                }
                self.max
            };
            at(lo) * (1.0 - frac) + at(hi) * frac
        })
    }
}
