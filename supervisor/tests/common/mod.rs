#![allow(dead_code)]

use nbeam_shared::Scenario;
use nbeam_supervisor::scenarios;

pub fn paper(name: &str) -> Scenario {
    scenarios::PAPER
        .iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no embedded scenario {name}"))
        .load()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Exact solution of `s' = -δ s - μ sig(s)^r`, `0 < r < 1`: with
/// `w = |s|^(1-r)`, `w' = -(1-r)(δ w + μ)`, so `w` decays exponentially to
/// `-μ/δ` and `s` is zero from the time `w` reaches zero.
pub fn reaching_law_solution(s0: f64, delta: f64, mu: f64, r: f64, t: f64) -> f64 {
    let w0 = s0.abs().powf(1.0 - r);
    let w = (w0 + mu / delta) * (-(1.0 - r) * delta * t).exp() - mu / delta;
    if w <= 0.0 {
        0.0
    } else {
        s0.signum() * w.powf(1.0 / (1.0 - r))
    }
}
