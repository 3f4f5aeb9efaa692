//! The external load disturbance `d(t)` as a sum of the paper's terms, and
//! its values on the integrator's grid, tabulated once per scenario.
//!
//! `d(t)` does not depend on the state, the gains or the noise, so every
//! trial of a tuning campaign and every period of a run samples the same
//! values; its `sin` and `sqrt` were most of a period's cost. A table holds
//! exactly the `f64`s the direct evaluation gives (both go through
//! [`Disturbance::fill_period`]), so a tabulated run is bit-identical to a
//! direct one.

use std::sync::{Arc, Mutex};

use nbeam_shared::config::{DisturbanceShape, DisturbanceTerm, Scenario};

/// Tables larger than this many values (8 MiB: 49.9 s at 1 kHz with 10
/// substeps) are not built, so that a long run's plant process stays small;
/// such runs evaluate `d(t)` directly, with the same bits.
pub const MAX_TABLE_VALUES: usize = 1 << 20;

/// How many tables the process keeps for reuse.
const CACHED_TABLES: usize = 4;

/// Where the integrator samples `d(t)`: `periods` periods of `ts`, each cut
/// into `substeps` RK4 steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    pub ts: f64,
    pub substeps: u32,
    pub periods: u64,
}

impl Grid {
    /// Where the plant of `scenario` samples `d` over the scenario's run.
    pub fn of_run(scenario: &Scenario) -> Grid {
        Grid {
            ts: scenario.timing.ts,
            substeps: scenario.plant.substeps,
            periods: scenario.timing.steps(),
        }
    }

    /// Values per period: `d(t_k)`, then each substep's midpoint and end.
    pub fn per_period(&self) -> usize {
        1 + 2 * self.substeps as usize
    }

    fn values(&self) -> Option<usize> {
        usize::try_from(self.periods)
            .ok()?
            .checked_mul(self.per_period())
    }
}

/// `d` on a [`Grid`], period after period.
#[derive(Debug, PartialEq)]
pub struct DisturbanceTable {
    terms: Vec<DisturbanceTerm>,
    grid: Grid,
    values: Box<[f64]>,
}

impl DisturbanceTable {
    fn build(d: &Disturbance, grid: Grid) -> DisturbanceTable {
        let n = grid.per_period();
        let mut values = vec![0.0; n * grid.periods as usize].into_boxed_slice();
        for (k, period) in values.chunks_exact_mut(n).enumerate() {
            d.fill_period(k as f64 * grid.ts, grid.ts, grid.substeps, period);
        }
        DisturbanceTable {
            terms: d.terms.clone(),
            grid,
            values,
        }
    }

    fn is_for(&self, terms: &[DisturbanceTerm], grid: Grid) -> bool {
        self.grid.ts.to_bits() == grid.ts.to_bits()
            && (self.grid.substeps, self.grid.periods) == (grid.substeps, grid.periods)
            && same_terms(&self.terms, terms)
    }

    /// The values of period `k`, if the table reaches it.
    #[inline]
    fn period(&self, k: u64) -> Option<&[f64]> {
        let n = self.grid.per_period();
        let start = usize::try_from(k).ok()?.checked_mul(n)?;
        self.values.get(start..start.checked_add(n)?)
    }
}

/// Whether two lists of terms give the same `d(t)` bit for bit: the same
/// shapes and the same bits of every amplitude and frequency (`==` on
/// `f64` would take `-0.0` for `0.0`).
pub fn same_terms(a: &[DisturbanceTerm], b: &[DisturbanceTerm]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(a, b)| {
            a.shape == b.shape
                && a.amplitude.to_bits() == b.amplitude.to_bits()
                && a.omega.to_bits() == b.omega.to_bits()
        })
}

/// The tables built so far, newest last.
type Cache = Mutex<Vec<Arc<DisturbanceTable>>>;

/// This process's tables.
static TABLES: Cache = Mutex::new(Vec::new());

/// The table of `d` on `grid` in `cache`, built on first use and shared
/// after; `None` when it would be larger than [`MAX_TABLE_VALUES`].
fn shared_table(cache: &Cache, d: &Disturbance, grid: Grid) -> Option<Arc<DisturbanceTable>> {
    if grid.values()? > MAX_TABLE_VALUES || d.terms.is_empty() {
        return None;
    }
    // A poisoned lock only means another thread panicked while it held it;
    // the tables are immutable once pushed, so the list is still sound.
    let mut tables = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(t) = tables.iter().find(|t| t.is_for(&d.terms, grid)) {
        return Some(Arc::clone(t));
    }
    let table = Arc::new(DisturbanceTable::build(d, grid));
    if tables.len() == CACHED_TABLES {
        tables.remove(0);
    }
    tables.push(Arc::clone(&table));
    Some(table)
}

#[derive(Clone, Debug, Default)]
pub struct Disturbance {
    terms: Vec<DisturbanceTerm>,
    table: Option<Arc<DisturbanceTable>>,
}

impl PartialEq for Disturbance {
    fn eq(&self, other: &Self) -> bool {
        same_terms(&self.terms, &other.terms)
    }
}

impl Disturbance {
    /// `d(t)` evaluated directly at every call.
    pub fn new(terms: &[DisturbanceTerm]) -> Disturbance {
        Disturbance {
            terms: terms.to_vec(),
            table: None,
        }
    }

    /// `d(t)` read from the process's shared table for `grid` (built on
    /// first use); directly evaluated past the table or when it would be
    /// too large. The values are the same either way.
    pub fn tabulated(terms: &[DisturbanceTerm], grid: Grid) -> Disturbance {
        let mut d = Disturbance::new(terms);
        d.table = shared_table(&TABLES, &d, grid);
        d
    }

    /// No terms: `d(t)` is the empty sum everywhere (which is `-0.0`).
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }

    pub fn is_tabulated(&self) -> bool {
        self.table.is_some()
    }

    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        self.terms
            .iter()
            .map(|term| match term.shape {
                DisturbanceShape::Sin => term.amplitude * (term.omega * t).sin(),
                DisturbanceShape::SinSqrt => term.amplitude * (term.omega * (t + 1.0).sqrt()).sin(),
            })
            .sum()
    }

    /// `d` where RK4 samples the period `[t, t + period)` cut into
    /// `substeps` steps: `out[0] = d(t)`, then per substep its midpoint and
    /// its end. A substep's end is the next one's start, so it is evaluated
    /// once.
    #[inline]
    pub fn fill_period(&self, t: f64, period: f64, substeps: u32, out: &mut [f64]) {
        let h = period / f64::from(substeps);
        out[0] = self.at(t);
        for (i, pair) in (0..substeps).zip(out[1..].chunks_exact_mut(2)) {
            let start = t + f64::from(i) * h;
            pair[0] = self.at(start + 0.5 * h);
            pair[1] = self.at(t + f64::from(i + 1) * h);
        }
    }

    /// The tabulated values of period `k`, if there is a table that reaches it.
    #[inline]
    pub fn table_period(&self, k: u64) -> Option<&[f64]> {
        self.table.as_deref()?.period(k)
    }

    /// `sup |d|`, bounded by the sum of amplitudes (Assumption 4).
    pub fn bound(&self) -> f64 {
        self.terms.iter().map(|t| t.amplitude.abs()).sum()
    }
}

/// Section 7.1's `d(t) = 2 sin(0.1π t) + 3 sin(0.2 sqrt(t + 1))`, for tests.
#[cfg(test)]
pub(crate) fn paper_7_1() -> Disturbance {
    Disturbance::new(&[
        DisturbanceTerm {
            shape: DisturbanceShape::Sin,
            amplitude: 2.0,
            omega: 0.1 * std::f64::consts::PI,
        },
        DisturbanceTerm {
            shape: DisturbanceShape::SinSqrt,
            amplitude: 3.0,
            omega: 0.2,
        },
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_7_1_disturbance() {
        let d = paper_7_1();
        let t = 3.0_f64;
        let expected =
            2.0 * (0.1 * std::f64::consts::PI * t).sin() + 3.0 * (0.2 * (t + 1.0).sqrt()).sin();
        assert!((d.at(t) - expected).abs() < 1e-15);
        assert_eq!(d.bound(), 5.0);
        assert_eq!(Disturbance::default().at(1.0), 0.0);
    }

    /// `d` where RK4 samples a period, written out as the integrator once
    /// evaluated it inline: the start, then each substep's midpoint and end.
    fn rk4_points(d: &Disturbance, t: f64, ts: f64, substeps: u32) -> Vec<f64> {
        let h = ts / f64::from(substeps);
        let mut v = vec![d.at(t)];
        for i in 0..substeps {
            let start = t + f64::from(i) * h;
            v.push(d.at(start + 0.5 * h));
            v.push(d.at(t + f64::from(i + 1) * h));
        }
        v
    }

    #[test]
    fn fill_period_samples_the_rk4_points() {
        let d = Disturbance::new(&paper_terms(2.0, 0.3));
        for (t, substeps) in [(0.0, 1), (0.731, 10), (12.5, 7)] {
            let mut got = vec![0.0; 1 + 2 * substeps as usize];
            d.fill_period(t, 1e-3, substeps, &mut got);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&rk4_points(&d, t, 1e-3, substeps)));
        }
    }

    fn paper_terms(amplitude: f64, omega: f64) -> [DisturbanceTerm; 2] {
        [
            DisturbanceTerm {
                shape: DisturbanceShape::Sin,
                amplitude,
                omega,
            },
            DisturbanceTerm {
                shape: DisturbanceShape::SinSqrt,
                amplitude: 3.0,
                omega: 0.2,
            },
        ]
    }

    proptest::proptest! {
        #[test]
        fn the_table_holds_the_directly_evaluated_values(
            amplitude in -5.0f64..5.0,
            omega in 0.01f64..10.0,
            ts in 1e-4f64..1e-2,
            substeps in 1u32..16,
            periods in 1u64..300,
        ) {
            let terms = paper_terms(amplitude, omega);
            let grid = Grid { ts, substeps, periods };
            let table = Disturbance::tabulated(&terms, grid);
            proptest::prop_assert!(table.is_tabulated());
            let direct = Disturbance::new(&terms);
            for k in 0..periods {
                let expected = rk4_points(&direct, k as f64 * ts, ts, substeps);
                let got = table.table_period(k).expect("inside the table");
                proptest::prop_assert_eq!(
                    got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    expected.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
                );
            }
            proptest::prop_assert!(table.table_period(periods).is_none());
        }
    }

    #[test]
    fn one_table_per_grid_is_shared_and_huge_or_empty_ones_are_not_built() {
        let terms = paper_terms(2.0, 0.3);
        let grid = Grid {
            ts: 1e-3,
            substeps: 10,
            periods: 1000,
        };
        // A cache of its own: the process's is shared with concurrent tests.
        let cache = Cache::default();
        let d = Disturbance::new(&terms);
        let ta = shared_table(&cache, &d, grid).expect("table");
        let tb = shared_table(&cache, &d, grid).expect("table");
        assert!(Arc::ptr_eq(&ta, &tb));
        let five = Grid {
            substeps: 5,
            ..grid
        };
        let other = shared_table(&cache, &d, five).expect("table");
        assert!(!Arc::ptr_eq(&ta, &other));
        // -0.0 and 0.0 are equal as numbers, not as bits.
        let negated = shared_table(&cache, &Disturbance::new(&paper_terms(-0.0, 0.3)), grid);
        let zero = shared_table(&cache, &Disturbance::new(&paper_terms(0.0, 0.3)), grid);
        assert!(!Arc::ptr_eq(
            &negated.expect("table"),
            &zero.expect("table")
        ));
        let huge = Grid {
            periods: (MAX_TABLE_VALUES / 21 + 1) as u64,
            ..grid
        };
        assert!(!Disturbance::tabulated(&terms, huge).is_tabulated());
        assert!(!Disturbance::tabulated(&[], grid).is_tabulated());
    }
}
