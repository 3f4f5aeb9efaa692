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
    check_space(lower, upper, initial)?;
    let space = Bounds::new(lower, upper, settings.vmax_fraction);
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut swarm = Swarm::start(settings.particles, &space, initial, &mut rng);
    let mut trials = 0u64;
    let mut stalled = 0u32;
    let mut completed = 0u32;
    let mut stop = StopReason::Generations;

    for g in 0..settings.generations {
        if g > 0 {
            swarm.fly(&Pull::of(settings, g), &space, &mut rng);
        }
        let Some(costs) = evaluate(g, &swarm.x) else {
            stop = StopReason::Aborted;
            break;
        };
        let costs = checked_costs(costs, swarm.len())?;
        trials += swarm.len() as u64;
        completed = g + 1;
        let improved = swarm.update_bests(&costs);
        let flow = observe(&swarm.generation(g, &costs, improved));
        stalled = stall_count(stalled, g, improved);
        if let Some(reason) = stop_after(settings, g, stalled, flow) {
            stop = reason;
            break;
        }
    }
    Ok(Outcome {
        best: swarm.best,
        generations: completed,
        trials,
        stop,
    })
}

/// Generations in a row without a better global best; the initial swarm
/// does not count.
fn stall_count(stalled: u32, g: u32, improved: bool) -> u32 {
    match (g, improved) {
        (0, _) => stalled,
        (_, true) => 0,
        (_, false) => stalled + 1,
    }
}

/// Whether the search ends after generation `g`: the observer asked, or
/// the best has stalled before the last generation.
fn stop_after(
    settings: &Settings,
    g: u32,
    stalled: u32,
    flow: ControlFlow<()>,
) -> Option<StopReason> {
    if flow.is_break() {
        return Some(StopReason::Requested);
    }
    let stall_limit_reached = settings
        .stall_generations
        .is_some_and(|limit| stalled >= limit);
    (stall_limit_reached && g + 1 < settings.generations).then_some(StopReason::Stalled)
}

/// The bounds agree in length and each is a finite, non-empty interval;
/// every initial position has as many coordinates.
fn check_space(lower: &[f64], upper: &[f64], initial: &[Vec<f64>]) -> Result<(), PsoError> {
    let dim = lower.len();
    if upper.len() != dim {
        return Err(PsoError::Settings(format!(
            "{} lower bounds but {} upper bounds",
            dim,
            upper.len()
        )));
    }
    for (d, (&lo, &up)) in lower.iter().zip(upper).enumerate() {
        if !(lo.is_finite() && up.is_finite() && lo < up) {
            return Err(PsoError::Bounds {
                dimension: d,
                lower: lo,
                upper: up,
            });
        }
    }
    match initial.iter().position(|p| p.len() != dim) {
        Some(index) => Err(PsoError::InitialLength {
            index,
            got: initial[index].len(),
            expected: dim,
        }),
        None => Ok(()),
    }
}

/// The costs of a generation, one per particle, NaN read as +∞.
fn checked_costs(costs: Vec<f64>, particles: usize) -> Result<Vec<f64>, PsoError> {
    if costs.len() != particles {
        return Err(PsoError::CostCount {
            got: costs.len(),
            expected: particles,
        });
    }
    Ok(costs.into_iter().map(sane).collect())
}

/// The search box and the speed limit of each dimension.
struct Bounds<'a> {
    lower: &'a [f64],
    upper: &'a [f64],
    vmax: Vec<f64>,
}

impl<'a> Bounds<'a> {
    fn new(lower: &'a [f64], upper: &'a [f64], vmax_fraction: f64) -> Bounds<'a> {
        let vmax = lower
            .iter()
            .zip(upper)
            .map(|(lo, up)| vmax_fraction * (up - lo))
            .collect();
        Bounds { lower, upper, vmax }
    }

    fn dim(&self) -> usize {
        self.lower.len()
    }
}

/// The weights of one generation's velocity update (32).
struct Pull {
    w: f64,
    c1: f64,
    c2: f64,
}

impl Pull {
    /// The weights of the update that produces generation `g`.
    fn of(settings: &Settings, g: u32) -> Pull {
        Pull {
            w: settings.inertia.at(g, settings.generations),
            c1: settings.c1,
            c2: settings.c2,
        }
    }

    /// (32) for one coordinate at `x`, before the speed limit.
    fn velocity(&self, x: f64, v: f64, personal: f64, global: f64, (r1, r2): (f64, f64)) -> f64 {
        self.w * v + r1 * self.c1 * (personal - x) + r2 * self.c2 * (global - x)
    }
}

/// (33) for one coordinate: the velocity limited to `±vmax`, then the
/// position, stopped at an absorbing wall. Returns `(position, velocity)`.
fn advance(x: f64, velocity: f64, lower: f64, upper: f64, vmax: f64) -> (f64, f64) {
    let velocity = velocity.clamp(-vmax, vmax);
    let position = x + velocity;
    if position < lower {
        (lower, 0.0)
    } else if position > upper {
        (upper, 0.0)
    } else {
        (position, velocity)
    }
}

/// The particles' positions, velocities and bests.
struct Swarm {
    x: Vec<Vec<f64>>,
    v: Vec<Vec<f64>>,
    personal: Vec<Vec<f64>>,
    personal_cost: Vec<f64>,
    best: Option<(Vec<f64>, f64)>,
}

impl Swarm {
    /// Generation 0: uniform positions and velocities, drawn particle by
    /// particle, then the given starts put in place of the first ones.
    fn start(n: usize, space: &Bounds<'_>, initial: &[Vec<f64>], rng: &mut ChaCha8Rng) -> Swarm {
        let (lower, upper) = (space.lower, space.upper);
        let mut x: Vec<Vec<f64>> = Vec::with_capacity(n);
        let mut v: Vec<Vec<f64>> = Vec::with_capacity(n);
        for _ in 0..n {
            x.push(
                (0..space.dim())
                    .map(|d| lower[d] + rng.random::<f64>() * (upper[d] - lower[d]))
                    .collect(),
            );
            v.push(
                (0..space.dim())
                    .map(|d| (2.0 * rng.random::<f64>() - 1.0) * space.vmax[d])
                    .collect(),
            );
        }
        for (xi, start) in x.iter_mut().zip(initial) {
            for d in 0..space.dim() {
                xi[d] = start[d].clamp(lower[d], upper[d]);
            }
        }
        Swarm {
            personal: x.clone(),
            personal_cost: vec![f64::INFINITY; n],
            x,
            v,
            best: None,
        }
    }

    fn len(&self) -> usize {
        self.x.len()
    }

    /// Move every particle, drawing `R1`, `R2` per particle and dimension.
    fn fly(&mut self, pull: &Pull, space: &Bounds<'_>, rng: &mut ChaCha8Rng) {
        let Some((global, _)) = &self.best else {
            unreachable!("generation 0 sets the global best")
        };
        let particles = self.x.iter_mut().zip(&mut self.v).zip(&self.personal);
        for ((x, v), personal) in particles {
            for (d, &g) in global.iter().enumerate() {
                let r: (f64, f64) = (rng.random(), rng.random());
                let velocity = pull.velocity(x[d], v[d], personal[d], g, r);
                (x[d], v[d]) = advance(
                    x[d],
                    velocity,
                    space.lower[d],
                    space.upper[d],
                    space.vmax[d],
                );
            }
        }
    }

    /// Update the personal and global bests in particle order (a strictly
    /// lower cost wins); whether the global best improved.
    fn update_bests(&mut self, costs: &[f64]) -> bool {
        let mut improved = false;
        for (i, &cost) in costs.iter().enumerate() {
            if cost < self.personal_cost[i] {
                self.personal_cost[i] = cost;
                self.personal[i].clone_from(&self.x[i]);
            }
            if self.best.as_ref().is_none_or(|(_, best)| cost < *best) {
                self.best = Some((self.x[i].clone(), cost));
                improved = true;
            }
        }
        improved
    }

    fn generation<'a>(&'a self, index: u32, costs: &'a [f64], improved: bool) -> Generation<'a> {
        let Some((best_position, best_cost)) = &self.best else {
            unreachable!("a non-empty swarm always yields a best")
        };
        Generation {
            index,
            positions: &self.x,
            costs,
            best_position,
            best_cost: *best_cost,
            improved,
        }
    }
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
