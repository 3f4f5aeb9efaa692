//! Axis ranges, tick labels, and thinning curves to what a figure can show.

use std::ops::Range;

/// Finite `(x, y)` pairs of a curve in the plane, every `n`-th one so that
/// about `max` remain.
pub fn path_points(xs: &[f64], ys: &[f64], max: usize) -> Vec<(f64, f64)> {
    let n = xs.len().div_ceil(max.max(1)).max(1);
    xs.iter()
        .zip(ys)
        .step_by(n)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(&x, &y)| (x, y))
        .collect()
}

/// Finite `(x, y)` pairs of a function of time, thinned to about `max`
/// points by keeping the extremes of each stride, so spikes survive.
pub fn points(xs: &[f64], ys: &[f64], max: usize) -> Vec<(f64, f64)> {
    let pairs: Vec<(f64, f64)> = xs
        .iter()
        .zip(ys)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(&x, &y)| (x, y))
        .collect();
    let stride = pairs.len().div_ceil(max.max(2) / 2).max(1);
    if stride <= 1 {
        return pairs;
    }
    let mut out = Vec::with_capacity(2 * pairs.len() / stride + 2);
    for block in pairs.chunks(stride) {
        let lo = block
            .iter()
            .fold(block[0], |a, b| if b.1 < a.1 { *b } else { a });
        let hi = block
            .iter()
            .fold(block[0], |a, b| if b.1 > a.1 { *b } else { a });
        if lo.0 <= hi.0 {
            out.extend([lo, hi]);
        } else {
            out.extend([hi, lo]);
        }
    }
    out
}

/// A range covering the finite values with a margin; never empty.
pub fn span<'a>(values: impl IntoIterator<Item = &'a f64>) -> Range<f64> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1.0)
    };
    (lo - pad)..(hi + pad)
}

/// The time axis: first to last sample.
pub fn time_span(t: &[f64]) -> Range<f64> {
    let finite = || t.iter().copied().filter(|v| v.is_finite());
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi > lo {
        lo..hi
    } else if lo.is_finite() {
        lo..lo + 1.0
    } else {
        0.0..1.0
    }
}

/// A positive range for a log axis over `|values|`, reaching down to `floor`.
pub fn log_span<'a>(values: impl IntoIterator<Item = &'a f64>, floor: f64) -> Range<f64> {
    let hi = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let hi = if hi > 0.0 { hi * 2.0 } else { 1.0 };
    let lo = floor.min(hi / 10.0).max(hi * 1e-14);
    lo..hi
}

pub fn fmt_tick(v: f64) -> String {
    // Tick positions are computed in floating point: a tick at zero can come
    // out as -2e-16.
    if v.abs() < 1e-12 {
        return "0".to_string();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 || (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').to_string()
    }
}

pub fn fmt_log_tick(v: f64) -> String {
    let e = v.log10();
    if (e - e.round()).abs() < 1e-6 {
        if (-2.0..=4.0).contains(&e.round()) {
            fmt_tick(10f64.powi(e.round() as i32))
        } else {
            format!("1e{}", e.round())
        }
    } else {
        fmt_tick(v)
    }
}
