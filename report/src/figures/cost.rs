//! The tuner's progress: cost per generation.

use std::path::Path;

use super::panel::{linear, log_y, Curve, Panel};
use super::scales::span;
use super::style::{BLUE, ORANGE};
use super::{render, titled};
use crate::ReportError;

/// The tuner's progress: best and mean cost per generation, as
/// `(generation, best, mean)`. The cost axis is logarithmic when every cost
/// is positive and they span more than two decades.
pub fn plot_cost_history(generations: &[(u32, f64, f64)], path: &Path) -> Result<(), ReportError> {
    let g: Vec<f64> = generations.iter().map(|r| f64::from(r.0)).collect();
    let best: Vec<f64> = generations.iter().map(|r| r.1).collect();
    let mean: Vec<f64> = generations.iter().map(|r| r.2).collect();
    let all: Vec<f64> = best
        .iter()
        .chain(&mean)
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let use_log = lo > 0.0 && hi / lo > 100.0;
    render(path, |root| {
        let area = titled(root, "Tuning: cost per generation")?;
        let mut p = Panel::new(
            format!("{} generations", generations.len()),
            if use_log { "cost, log scale" } else { "cost" },
        );
        p.x_desc = "generation".to_string();
        p.curves
            .push(Curve::new("mean cost of the swarm", &g, &mean, ORANGE));
        p.curves
            .push(Curve::new("best cost so far", &g, &best, BLUE).width(3));
        let x = span(g.iter());
        if use_log {
            log_y(&area, &p, x, (lo / 2.0)..(hi * 2.0))
        } else {
            linear(&area, &p, x, span(all.iter()))
        }
    })
}
