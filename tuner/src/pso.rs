//! Particle swarm optimisation: the paper's (31)-(33) and Table 1, with the
//! velocity limit `V_max` of its section 5.
//!
//! Per generation `k` and particle, per dimension `d`:
//!
//! ```text
//! V ← W_k V + R1 C1 (P − X) + R2 C2 (G − X)      (32), R1, R2 ~ U[0, 1) per dimension
//! V ← clamp(V, −V_max[d], V_max[d])               V_max[d] = vmax_fraction · (upper[d] − lower[d])
//! X ← X + V                                       (33)
//! X outside [lower[d], upper[d]]: X is set to the bound and V[d] to 0
//! ```
//!
//! Zeroing the velocity at a wall ("absorbing wall") keeps a particle from
//! pressing against the bound generation after generation; the attraction of
//! `P` and `G` pulls it back inside if the optimum is not on the wall.
//!
//! The update is synchronous, as in Table 1: every particle of a generation
//! is evaluated, then the personal and global bests are updated in particle
//! order (a strictly lower cost wins, so ties keep the earlier best), then
//! every particle moves. Generation 0 is the initial swarm: positions
//! uniform in the bounds, velocities uniform in `[−V_max, V_max]`.
//!
//! Determinism: every random number is drawn here, on the caller's thread,
//! in a fixed order (initial positions, then initial velocities, particle by
//! particle; then `R1`, `R2` per particle and dimension for each generation),
//! from ChaCha8 seeded with `seed`. Evaluation may run on any number of
//! threads because the caller returns the costs in particle order, and the
//! reduction above is sequential, so a seed gives the same swarm, bit for
//! bit, whatever the thread count.
//!
//! Why not argmin's `ParticleSwarm`: it has no velocity limit (the paper
//! bounds `|V|` by `V_max` at every step), only a constant inertia, no stall
//! stop and no hook between generations, which the tuner needs for its
//! per-trial record, progress and orderly interruption. The algorithm is a
//! few dozen lines; owning it keeps the random stream under our control too.

use std::ops::ControlFlow;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The inertia weight `W` of (32).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Inertia {
    Constant(f64),
    /// Linear from `start` (the update producing generation 1) to `end`
    /// (the update producing the last generation).
    Linear {
        start: f64,
        end: f64,
    },
}

impl Inertia {
    /// The weight of the update that produces generation `g`
    /// (`1 ≤ g < generations`).
    pub fn at(&self, g: u32, generations: u32) -> f64 {
        match *self {
            Inertia::Constant(w) => w,
            Inertia::Linear { start, end } => {
                let span = generations.saturating_sub(2).max(1) as f64;
                let k = (g.saturating_sub(1) as f64 / span).min(1.0);
                start + (end - start) * k
            }
        }
    }
}

/// The swarm's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Swarm size.
    pub particles: usize,
    /// Generations, counting the initial swarm: at most
    /// `particles · generations` evaluations.
    pub generations: u32,
    pub inertia: Inertia,
    /// Personal learning coefficient `C1`.
    pub c1: f64,
    /// Global learning coefficient `C2`.
    pub c2: f64,
    /// `V_max` per dimension as a fraction of the dimension's range.
    pub vmax_fraction: f64,
    /// Stop when the global best has not improved for this many generations.
    pub stall_generations: Option<u32>,
    pub seed: u64,
}

/// Why settings or bounds cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PsoError {
    #[error("invalid swarm settings: {0}")]
    Settings(String),
    #[error("dimension {dimension}: lower bound {lower} must be finite and below the finite upper bound {upper}")]
    Bounds {
        dimension: usize,
        lower: f64,
        upper: f64,
    },
    #[error("initial position {index} has {got} coordinates, the search space {expected}")]
    InitialLength {
        index: usize,
        got: usize,
        expected: usize,
    },
    #[error("the evaluation returned {got} costs for {expected} particles")]
    CostCount { got: usize, expected: usize },
}

impl Settings {
    fn check(&self) -> Result<(), PsoError> {
        let bad = |m: String| Err(PsoError::Settings(m));
        if self.particles == 0 {
            return bad("particles must be at least 1".into());
        }
        if self.generations == 0 {
            return bad("generations must be at least 1".into());
        }
        for (name, v) in [("c1", self.c1), ("c2", self.c2)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} must be finite and not negative (got {v})"));
            }
        }
        let ws = match self.inertia {
            Inertia::Constant(w) => vec![w],
            Inertia::Linear { start, end } => vec![start, end],
        };
        if ws.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
            return bad(format!(
                "inertia must be finite and not negative (got {:?})",
                self.inertia
            ));
        }
        if !(self.vmax_fraction.is_finite() && self.vmax_fraction > 0.0) {
            return bad(format!(
                "vmax_fraction must be finite and greater than 0 (got {})",
                self.vmax_fraction
            ));
        }
        if self.stall_generations == Some(0) {
            return bad("stall_generations must be at least 1".into());
        }
        Ok(())
    }
}

/// One evaluated generation, handed to the observer.
#[derive(Debug)]
pub struct Generation<'a> {
    pub index: u32,
    pub positions: &'a [Vec<f64>],
    pub costs: &'a [f64],
    pub best_position: &'a [f64],
    pub best_cost: f64,
    /// The global best improved in this generation.
    pub improved: bool,
}

/// Why the search ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Every generation ran.
    Generations,
    /// The global best did not improve for `stall_generations` generations.
    Stalled,
    /// The observer asked to stop after a generation.
    Requested,
    /// The evaluation gave up on a generation, which was discarded.
    Aborted,
}

/// The result of a search.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// The best position and its cost; `None` if no generation completed.
    pub best: Option<(Vec<f64>, f64)>,
    /// Generations evaluated and taken into account.
    pub generations: u32,
    /// Evaluations taken into account.
    pub trials: u64,
    pub stop: StopReason,
}

/// A NaN cost is treated as +∞: it can never be a best.
fn sane(c: f64) -> f64 {
    if c.is_nan() {
        f64::INFINITY
    } else {
        c
    }
}

/// Minimise over the box `lower..=upper`.
///
/// `initial` positions (clamped to the bounds) replace the random starts of
/// the first particles; their random starts are still drawn so that the
/// stream of the other particles does not depend on them.
///
/// `evaluate(generation, positions)` returns the cost of every position in
/// order, or `None` to abandon the generation and stop. `observe` sees each
/// completed generation and may ask to stop.
pub fn minimise<E, O>(
    settings: &Settings,
    lower: &[f64],
    upper: &[f64],
    initial: &[Vec<f64>],
    mut evaluate: E,
    mut observe: O,
) -> Result<Outcome, PsoError>
where
    E: FnMut(u32, &[Vec<f64>]) -> Option<Vec<f64>>,
    O: FnMut(&Generation<'_>) -> ControlFlow<()>,
{
    settings.check()?;
    let dim = lower.len();
    if upper.len() != dim {
        return Err(PsoError::Settings(format!(
            "{} lower bounds but {} upper bounds",
            dim,
            upper.len()
        )));
    }
    for d in 0..dim {
        if !(lower[d].is_finite() && upper[d].is_finite() && lower[d] < upper[d]) {
            return Err(PsoError::Bounds {
                dimension: d,
                lower: lower[d],
                upper: upper[d],
            });
        }
    }
    for (index, p) in initial.iter().enumerate() {
        if p.len() != dim {
            return Err(PsoError::InitialLength {
                index,
                got: p.len(),
                expected: dim,
            });
        }
    }
    let n = settings.particles;
    let vmax: Vec<f64> = (0..dim)
        .map(|d| settings.vmax_fraction * (upper[d] - lower[d]))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);

    let mut x: Vec<Vec<f64>> = Vec::with_capacity(n);
    let mut v: Vec<Vec<f64>> = Vec::with_capacity(n);
    for _ in 0..n {
        x.push(
            (0..dim)
                .map(|d| lower[d] + rng.random::<f64>() * (upper[d] - lower[d]))
                .collect(),
        );
        v.push(
            (0..dim)
                .map(|d| (2.0 * rng.random::<f64>() - 1.0) * vmax[d])
                .collect(),
        );
    }
    for (xi, start) in x.iter_mut().zip(initial) {
        for d in 0..dim {
            xi[d] = start[d].clamp(lower[d], upper[d]);
        }
    }

    let mut personal = x.clone();
    let mut personal_cost = vec![f64::INFINITY; n];
    let mut best: Option<(Vec<f64>, f64)> = None;
    let mut trials = 0u64;
    let mut stalled = 0u32;
    let mut completed = 0u32;
    let mut stop = StopReason::Generations;

    for g in 0..settings.generations {
        if g > 0 {
            let w = settings.inertia.at(g, settings.generations);
            let Some((gbest, _)) = &best else {
                unreachable!("generation 0 sets the global best")
            };
            for i in 0..n {
                for d in 0..dim {
                    let r1: f64 = rng.random();
                    let r2: f64 = rng.random();
                    let mut vel = w * v[i][d]
                        + r1 * settings.c1 * (personal[i][d] - x[i][d])
                        + r2 * settings.c2 * (gbest[d] - x[i][d]);
                    vel = vel.clamp(-vmax[d], vmax[d]);
                    let mut pos = x[i][d] + vel;
                    if pos < lower[d] {
                        pos = lower[d];
                        vel = 0.0;
                    } else if pos > upper[d] {
                        pos = upper[d];
                        vel = 0.0;
                    }
                    x[i][d] = pos;
                    v[i][d] = vel;
                }
            }
        }
        let Some(costs) = evaluate(g, &x) else {
            stop = StopReason::Aborted;
            break;
        };
        if costs.len() != n {
            return Err(PsoError::CostCount {
                got: costs.len(),
                expected: n,
            });
        }
        let costs: Vec<f64> = costs.into_iter().map(sane).collect();
        trials += n as u64;
        completed = g + 1;
        let mut improved = false;
        for i in 0..n {
            if costs[i] < personal_cost[i] {
                personal_cost[i] = costs[i];
                personal[i].clone_from(&x[i]);
            }
            let better = match &best {
                None => true,
                Some((_, c)) => costs[i] < *c,
            };
            if better {
                best = Some((x[i].clone(), costs[i]));
                improved = true;
            }
        }
        let Some((best_position, best_cost)) = &best else {
            unreachable!("a non-empty swarm always yields a best")
        };
        let flow = observe(&Generation {
            index: g,
            positions: &x,
            costs: &costs,
            best_position,
            best_cost: *best_cost,
            improved,
        });
        if g > 0 {
            stalled = if improved { 0 } else { stalled + 1 };
        }
        if flow.is_break() {
            stop = StopReason::Requested;
            break;
        }
        if settings
            .stall_generations
            .is_some_and(|limit| stalled >= limit)
            && g + 1 < settings.generations
        {
            stop = StopReason::Stalled;
            break;
        }
    }
    Ok(Outcome {
        best,
        generations: completed,
        trials,
        stop,
    })
}

/// Minimise a pure function, evaluating each generation in parallel on the
/// current rayon pool.
pub fn minimise_parallel<F>(
    settings: &Settings,
    lower: &[f64],
    upper: &[f64],
    f: F,
) -> Result<Outcome, PsoError>
where
    F: Fn(&[f64]) -> f64 + Sync,
{
    use rayon::prelude::*;
    minimise(
        settings,
        lower,
        upper,
        &[],
        |_, xs| Some(xs.par_iter().map(|x| f(x)).collect()),
        |_| ControlFlow::Continue(()),
    )
}
