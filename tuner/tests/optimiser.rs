//! The swarm on standard test functions, and its contract: bounds, the
//! velocity limit, the inertia schedule, the stall stop, seeded
//! reproducibility whatever the thread count.
//!
//! Budgets and tolerances are stated per test; each holds for every one of
//! the seeds 1..=10 (the settings are the tuner's defaults: inertia 0.9 → 0.4,
//! C1 = C2 = 1.5, V_max = 0.2 of each range).

use std::ops::ControlFlow;

use nbeam_tuner::pso::{minimise, minimise_parallel, Inertia, Outcome, Settings, StopReason};

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

fn rosenbrock(x: &[f64]) -> f64 {
    x.windows(2)
        .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
        .sum()
}

fn rastrigin(x: &[f64]) -> f64 {
    10.0 * x.len() as f64
        + x.iter()
            .map(|v| v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos())
            .sum::<f64>()
}

fn settings(particles: usize, generations: u32, seed: u64) -> Settings {
    Settings {
        particles,
        generations,
        inertia: Inertia::Linear {
            start: 0.9,
            end: 0.4,
        },
        c1: 1.5,
        c2: 1.5,
        vmax_fraction: 0.2,
        stall_generations: None,
        seed,
    }
}

/// Run every seed 1..=10; check the best cost and the distance of the best
/// position from the known optimum.
fn reaches(
    f: fn(&[f64]) -> f64,
    dim: usize,
    (lower, upper): (f64, f64),
    (particles, generations): (usize, u32),
    optimum: f64,
    cost_tol: f64,
    x_tol: f64,
) {
    for seed in 1..=10 {
        let s = settings(particles, generations, seed);
        let o = minimise_parallel(&s, &vec![lower; dim], &vec![upper; dim], f).expect("valid");
        let (x, cost) = o.best.expect("a best");
        assert_eq!(o.trials, (particles as u64) * u64::from(generations));
        assert!(
            cost < cost_tol,
            "seed {seed}: cost {cost:e} ≥ {cost_tol:e} at {x:?}"
        );
        for (d, xi) in x.iter().enumerate() {
            assert!(
                (xi - optimum).abs() < x_tol,
                "seed {seed}: x[{d}] = {xi} is not within {x_tol} of {optimum}"
            );
        }
    }
}

#[test]
fn sphere_5d_within_2000_evaluations() {
    // 20 particles x 100 generations; f < 1e-8, |x_i| < 1e-4.
    reaches(sphere, 5, (-5.0, 5.0), (20, 100), 0.0, 1e-8, 1e-4);
}

#[test]
fn rosenbrock_2d_within_6000_evaluations() {
    // 30 x 200 on [-2, 2]²; f < 1e-6, |x_i - 1| < 5e-3.
    reaches(rosenbrock, 2, (-2.0, 2.0), (30, 200), 1.0, 1e-6, 5e-3);
}

#[test]
fn rosenbrock_3d_within_30000_evaluations() {
    // The curved valley is slow for a global-best swarm: 30 x 1000 on
    // [-2, 2]³ reach f < 1e-3, |x_i - 1| < 0.1.
    reaches(rosenbrock, 3, (-2.0, 2.0), (30, 1000), 1.0, 1e-3, 0.1);
}

#[test]
fn rastrigin_2d_and_3d_find_the_global_minimum() {
    // Many local minima (one per integer lattice point): 30 x 150 in 2-D and
    // 40 x 200 in 3-D on [-5.12, 5.12]ⁿ; f < 1e-6, |x_i| < 1e-4.
    reaches(rastrigin, 2, (-5.12, 5.12), (30, 150), 0.0, 1e-6, 1e-4);
    reaches(rastrigin, 3, (-5.12, 5.12), (40, 200), 0.0, 1e-6, 1e-4);
}

/// Every position the swarm evaluates, per generation.
fn trace(s: &Settings, lower: &[f64], upper: &[f64], f: fn(&[f64]) -> f64) -> Swarms {
    let mut seen = Vec::new();
    minimise(
        s,
        lower,
        upper,
        &[],
        |_, xs| Some(xs.iter().map(|x| f(x)).collect()),
        |g| {
            seen.push(g.positions.to_vec());
            ControlFlow::Continue(())
        },
    )
    .expect("valid");
    seen
}

#[test]
fn positions_stay_in_bounds_and_steps_within_vmax() {
    // An optimum far outside the box drives the swarm into its walls.
    let outside = |x: &[f64]| x.iter().map(|v| (v - 50.0).powi(2)).sum::<f64>();
    let lower = [-1.0, 0.0, 10.0];
    let upper = [1.0, 1e-3, 20.0];
    for seed in 1..=5 {
        let mut s = settings(15, 40, seed);
        s.vmax_fraction = 0.3;
        let seen = trace(&s, &lower, &upper, outside);
        assert_eq!(seen.len(), 40);
        for (g, swarm) in seen.iter().enumerate() {
            for x in swarm {
                for d in 0..3 {
                    assert!(
                        (lower[d]..=upper[d]).contains(&x[d]),
                        "seed {seed} generation {g}: x[{d}] = {} outside [{}, {}]",
                        x[d],
                        lower[d],
                        upper[d]
                    );
                }
            }
        }
        for g in 1..seen.len() {
            for (a, b) in seen[g - 1].iter().zip(&seen[g]) {
                for d in 0..3 {
                    let vmax = 0.3 * (upper[d] - lower[d]);
                    assert!(
                        (b[d] - a[d]).abs() <= vmax * (1.0 + 1e-12),
                        "seed {seed} generation {g}: a step of {} exceeds V_max {vmax}",
                        (b[d] - a[d]).abs()
                    );
                }
            }
        }
        // The best is at the upper corner, which the swarm reaches exactly.
        let last = seen.last().expect("generations");
        assert!(last.iter().any(|x| x == &upper.to_vec()), "seed {seed}");
    }
}

/// Positions of every generation: generation, particle, dimension.
type Swarms = Vec<Vec<Vec<f64>>>;

fn run_with_pool(threads: usize, seed: u64) -> (Outcome, Swarms, Vec<Vec<f64>>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        use rayon::prelude::*;
        let mut positions = Vec::new();
        let mut costs = Vec::new();
        let s = settings(16, 30, seed);
        let o = minimise(
            &s,
            &[-5.12; 4],
            &[5.12; 4],
            &[],
            |_, xs| Some(xs.par_iter().map(|x| rastrigin(x)).collect()),
            |g| {
                positions.push(g.positions.to_vec());
                costs.push(g.costs.to_vec());
                ControlFlow::Continue(())
            },
        )
        .expect("valid");
        (o, positions, costs)
    })
}

fn bits(v: &Swarms) -> Vec<u64> {
    v.iter().flatten().flatten().map(|x| x.to_bits()).collect()
}

#[test]
fn a_seed_reproduces_the_search_bit_for_bit_whatever_the_thread_count() {
    let (a, pa, ca) = run_with_pool(1, 7);
    let (b, pb, cb) = run_with_pool(2, 7);
    let (c, pc, cc) = run_with_pool(2, 7);
    assert_eq!(
        bits(&pa),
        bits(&pb),
        "positions differ between 1 and 2 threads"
    );
    assert_eq!(bits(&pb), bits(&pc), "positions differ between two runs");
    let cbits = |c: &[Vec<f64>]| c.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(cbits(&ca), cbits(&cb));
    assert_eq!(cbits(&cb), cbits(&cc));
    let best_bits = |o: &Outcome| {
        let (x, c) = o.best.clone().expect("best");
        (
            x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            c.to_bits(),
        )
    };
    assert_eq!(best_bits(&a), best_bits(&b));
    assert_eq!(best_bits(&b), best_bits(&c));
    // Another seed is another search.
    let (_, pd, _) = run_with_pool(2, 8);
    assert_ne!(bits(&pa), bits(&pd));
}

#[test]
fn linear_inertia_runs_from_start_to_end() {
    let w = Inertia::Linear {
        start: 0.9,
        end: 0.4,
    };
    assert_eq!(w.at(1, 11), 0.9);
    assert!((w.at(5, 11) - (0.9 - 0.5 * 4.0 / 9.0)).abs() < 1e-15);
    assert_eq!(w.at(10, 11), 0.4);
    assert_eq!(Inertia::Constant(0.7).at(3, 11), 0.7);
    // Two generations: one update, at the start weight.
    assert_eq!(w.at(1, 2), 0.9);
}

#[test]
fn the_stall_stop_ends_a_search_that_no_longer_improves() {
    // A constant cost never improves after generation 0.
    let mut s = settings(5, 100, 1);
    s.stall_generations = Some(4);
    let o = minimise(
        &s,
        &[0.0],
        &[1.0],
        &[],
        |_, xs| Some(vec![1.0; xs.len()]),
        |_| ControlFlow::Continue(()),
    )
    .expect("valid");
    assert_eq!(o.stop, StopReason::Stalled);
    assert_eq!(o.generations, 5, "generation 0, then 4 without improvement");
    assert_eq!(o.trials, 25);
}

#[test]
fn a_seeded_particle_starts_where_it_is_told_and_nan_never_wins() {
    let s = settings(4, 1, 3);
    let mut first = Vec::new();
    let o = minimise(
        &s,
        &[0.0, 0.0],
        &[1.0, 1.0],
        &[vec![0.25, 2.0]],
        |_, xs| {
            first = xs.to_vec();
            // NaN for every particle but the last.
            Some(
                (0..xs.len())
                    .map(|i| if i + 1 == xs.len() { 5.0 } else { f64::NAN })
                    .collect(),
            )
        },
        |_| ControlFlow::Continue(()),
    )
    .expect("valid");
    assert_eq!(first[0], vec![0.25, 1.0], "clamped to the bounds");
    let (x, c) = o.best.expect("best");
    assert_eq!(c, 5.0);
    assert_eq!(x, first[3]);
}

#[test]
fn an_abandoned_generation_is_not_counted() {
    let s = settings(3, 10, 1);
    let o = minimise(
        &s,
        &[0.0],
        &[1.0],
        &[],
        |g, xs| (g < 2).then(|| xs.iter().map(|x| x[0]).collect()),
        |_| ControlFlow::Continue(()),
    )
    .expect("valid");
    assert_eq!(o.stop, StopReason::Aborted);
    assert_eq!(o.generations, 2);
    assert_eq!(o.trials, 6);
}

#[test]
fn bad_settings_are_refused() {
    let f = |_: &[f64]| 0.0;
    let mut s = settings(0, 1, 1);
    assert!(minimise_parallel(&s, &[0.0], &[1.0], f).is_err());
    s.particles = 2;
    assert!(
        minimise_parallel(&s, &[1.0], &[1.0], f).is_err(),
        "empty range"
    );
    assert!(minimise_parallel(&s, &[0.0], &[f64::INFINITY], f).is_err());
    s.vmax_fraction = 0.0;
    assert!(minimise_parallel(&s, &[0.0], &[1.0], f).is_err());
}
