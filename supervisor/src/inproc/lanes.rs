//! Several trials of one scenario stepped together, one per lane.
//!
//! Each lane's estimator, controller, plant bookkeeping and metrics run as
//! in [`ClosedLoop::step`]; only the plants' RK4 runs across the lanes at
//! once ([`integrate_period_of`] over [`Lanes`]), which hides the latency
//! of its dependent chain behind the other lanes' work; the digests' byte
//! chains are interleaved for the same reason. Every lane performs
//! the scalar operations in the scalar order, so each lane's run is the
//! scalar run bit for bit (tested). The lanes share `d(t)`, so their
//! scenarios must agree on the timing and the disturbance; tuning
//! candidates differ only in gains, plant stiffness and noise seed.

use nbeam_plant::disturbance::same_terms;
use nbeam_plant::dynamics::{integrate_period_of, Beam};
pub use nbeam_plant::lanes::LANES;
use nbeam_plant::modal::ModalState;

use nbeam_plant::lanes::Lanes;
use nbeam_shared::record::StepRecord;
use nbeam_shared::{Scenario, TrajectoryDigest};

use super::{BuildError, ClosedLoop, RunOutcome};

/// Why a set of scenarios cannot run in lanes.
#[derive(Debug, thiserror::Error)]
pub enum LanesError {
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error(
        "lane {lane}'s scenario differs from lane 0's in {what}; only trials of the paper's one-mode beam with \
         the same timing and disturbance share lanes (run them one by one)"
    )]
    Mismatch { lane: usize, what: &'static str },
}

/// What the lanes must share, or the first thing in which `b` differs from `a`.
fn mismatch(a: &Scenario, b: &Scenario) -> Option<&'static str> {
    if !a.plant.beam.is_paper() || !b.plant.beam.is_paper() {
        // The lanes integrate (47); a multi-mode beam runs one by one.
        Some("plant.beam")
    } else if a.timing.ts.to_bits() != b.timing.ts.to_bits() {
        Some("timing.ts")
    } else if a.timing.steps() != b.timing.steps() {
        Some("timing.duration")
    } else if a.plant.substeps != b.plant.substeps {
        Some("plant.substeps")
    } else if !same_terms(&a.plant.disturbance, &b.plant.disturbance) {
        Some("plant.disturbance")
    } else {
        None
    }
}

/// Whether `scenarios` can share lanes (same timing and disturbance).
pub fn compatible(scenarios: &[Scenario]) -> bool {
    scenarios.split_first().is_some_and(|(a, rest)| {
        std::iter::once(a)
            .chain(rest)
            .all(|b| mismatch(a, b).is_none())
    })
}

/// [`LANES`] closed loops stepped together.
#[derive(Clone, Debug)]
pub struct LaneLoops {
    loops: [ClosedLoop; LANES],
    beam: Beam<Lanes>,
    steps: u64,
}

fn lanes_of(f: impl FnMut(usize) -> f64) -> Lanes {
    Lanes::from_array(std::array::from_fn(f))
}

impl LaneLoops {
    pub fn new(scenarios: &[Scenario; LANES]) -> Result<LaneLoops, LanesError> {
        for (lane, s) in scenarios.iter().enumerate() {
            if let Some(what) = mismatch(&scenarios[0], s) {
                return Err(LanesError::Mismatch { lane, what });
            }
        }
        let mut built = Vec::with_capacity(LANES);
        for s in scenarios {
            built.push(ClosedLoop::new(s)?);
        }
        let loops: [ClosedLoop; LANES] = match built.try_into() {
            Ok(loops) => loops,
            Err(_) => unreachable!("one loop was built per lane"),
        };
        let c = loops.each_ref().map(|l| *l.plant.coefficients());
        let beam = Beam {
            k1: lanes_of(|i| c[i].k1),
            k2: lanes_of(|i| c[i].k2),
            g: lanes_of(|i| c[i].g),
        };
        Ok(LaneLoops {
            loops,
            beam,
            steps: scenarios[0].timing.steps(),
        })
    }

    /// One control period of every lane.
    #[inline]
    pub fn step(&mut self) {
        let periods = std::array::from_fn::<_, LANES, _>(|i| self.loops[i].decide());
        let x: [[f64; 2]; LANES] = self.loops.each_ref().map(|l| l.plant.state());
        let x = [lanes_of(|i| x[i][0]), lanes_of(|i| x[i][1])];
        let u = lanes_of(|i| periods[i].applied.u);
        let plant = &mut self.loops[0].plant;
        let (ts, n) = (plant.ts(), plant.substeps());
        let next = integrate_period_of(&self.beam, x, ts, n, u, plant.period_disturbance());
        let mut records = [StepRecord::default(); LANES];
        let next = next.map(Lanes::to_array);
        for (i, (l, p)) in self.loops.iter_mut().zip(periods).enumerate() {
            records[i] = l.conclude_undigested(p, ModalState::mode1([next[0][i], next[1][i]]));
        }
        let mut digests = self.loops.each_ref().map(|l| l.metrics.digest());
        TrajectoryDigest::push_side_by_side(&mut digests, &records);
        for (l, d) in self.loops.iter_mut().zip(digests) {
            *l.metrics.digest_mut() = d;
        }
    }

    pub fn finish(&self) -> [RunOutcome; LANES] {
        self.loops.each_ref().map(ClosedLoop::finish)
    }

    /// Run every lane for the scenarios' whole duration.
    pub fn run(mut self) -> [RunOutcome; LANES] {
        for _ in 0..self.steps {
            self.step();
        }
        self.finish()
    }
}

/// Run [`LANES`] scenarios that share their timing and disturbance, side by side.
pub fn run(scenarios: &[Scenario; LANES]) -> Result<[RunOutcome; LANES], LanesError> {
    Ok(LaneLoops::new(scenarios)?.run())
}
