//! Trials run side by side in lanes give each lane's scalar run bit for
//! bit, and the tabulated disturbance gives the directly evaluated one.

mod common;

use common::paper;
use nbeam_plant::lanes::LANES;
use nbeam_plant::{Disturbance, SimulatedPlant};
use nbeam_shared::Scenario;
use nbeam_supervisor::inproc::lanes::{self, LanesError};
use nbeam_supervisor::inproc::{self, RunOutcome};

const PAPER_NAMES: [&str; 4] = ["tsmc", "tsmc_saturated", "adaptive", "smc"];

/// Lane `i` of a campaign: another plant stiffness, noise (a seed, and a
/// measurement noise where the scenario has none) and gain.
fn variant(base: &Scenario, i: usize) -> Scenario {
    let mut s = base.clone();
    s.model.k1 = Some([94.8, 97.4, 100.0, 96.1][i % 4] + 0.01 * (i / 4) as f64);
    s.plant.noise.seed += i as u64;
    if s.plant.noise.measurement_std == 0.0 {
        s.plant.noise.measurement_std = 1e-6 * i as f64;
    }
    if let Some(o) = s.controller.observer.as_mut() {
        o.k *= 1.0 + 0.1 * i as f64;
    }
    if let Some(g) = s.controller.smc.as_mut() {
        g.upsilon *= 1.0 + 0.05 * i as f64;
    }
    s
}

/// Everything a run reports, with floats as their shortest round-trip text
/// (equal text is equal bits).
fn fingerprint(o: &RunOutcome) -> String {
    format!(
        "{} {:?} {:?} {:?} {:?} {:?}",
        o.digest.hex(),
        o.metrics,
        o.final_state,
        o.plant,
        o.controller,
        o.steps
    )
}

#[test]
fn each_lane_is_its_scalar_run_bit_for_bit() {
    for name in PAPER_NAMES {
        let base = paper(name);
        let scenarios: [Scenario; LANES] = std::array::from_fn(|i| variant(&base, i));
        let alone: Vec<String> = scenarios
            .iter()
            .map(|s| fingerprint(&inproc::run(s).expect("scalar run")))
            .collect();
        let together = lanes::run(&scenarios).expect("lanes");
        for (i, (lane, alone)) in together.iter().zip(&alone).enumerate() {
            assert_eq!(&fingerprint(lane), alone, "{name}, lane {i}");
        }
        assert_ne!(
            together[0].digest, together[1].digest,
            "{name}: the lanes ran different trials"
        );
    }
}

#[test]
fn lanes_refuse_scenarios_that_do_not_share_timing_and_disturbance() {
    let base = paper("tsmc");
    let mut scenarios: [Scenario; LANES] = std::array::from_fn(|_| base.clone());
    scenarios[2].timing.ts = 5e-4;
    match lanes::run(&scenarios) {
        Err(LanesError::Mismatch { lane: 2, what }) => assert_eq!(what, "timing.ts"),
        other => panic!(
            "expected a timing.ts mismatch in lane 2, got {:?}",
            other.err()
        ),
    }
    let mut scenarios: [Scenario; LANES] = std::array::from_fn(|_| base.clone());
    scenarios[1].plant.disturbance[0].amplitude = 0.5;
    assert!(matches!(
        lanes::run(&scenarios),
        Err(LanesError::Mismatch {
            lane: 1,
            what: "plant.disturbance"
        })
    ));
    assert!(!lanes::compatible(&scenarios));
    assert!(lanes::compatible(&[base.clone(), variant(&base, 1)]));
}

/// `d` where RK4 samples period `k`, written out as the integrator once
/// evaluated it inline.
fn rk4_points(s: &Scenario, k: u64) -> Vec<u64> {
    let d = Disturbance::new(&s.plant.disturbance);
    let (ts, n) = (s.timing.ts, s.plant.substeps);
    let (t, h) = (k as f64 * ts, ts / f64::from(n));
    let mut v = vec![d.at(t)];
    for i in 0..n {
        let start = t + f64::from(i) * h;
        v.push(d.at(start + 0.5 * h));
        v.push(d.at(t + f64::from(i + 1) * h));
    }
    v.into_iter().map(f64::to_bits).collect()
}

#[test]
fn the_plant_integrates_with_the_directly_evaluated_disturbance_bit_for_bit() {
    for name in PAPER_NAMES {
        let s = paper(name);
        let mut plant = SimulatedPlant::new(&s, s.model.coefficients());
        // Past the end of the table too, where the plant evaluates d(t).
        for k in 0..s.timing.steps() + 50 {
            let (m, truth) = plant.measure();
            let d: Vec<u64> = plant
                .period_disturbance()
                .iter()
                .map(|v| v.to_bits())
                .collect();
            let expected = rk4_points(&s, k);
            assert_eq!(d, expected, "{name}, period {k}");
            assert_eq!(truth.d.to_bits(), expected[0], "{name}, period {k}");
            plant.advance(-3.0 * m.y);
        }
    }
}
/// The four paper runs' digests, as `supervisor simulate` gave them before
/// the disturbance was tabulated and the lanes added (commit 74cc870). A
/// change here is a change of the modelling (it needs its own
/// justification) or of the platform's libm (`sin`, `pow`): these are
/// glibc's on x86-64.
#[test]
fn the_paper_digests_do_not_move() {
    for (name, digest) in [
        ("tsmc", "6e8ffa3eee7988d9"),
        ("tsmc_saturated", "1a19d8a0b5db9f14"),
        ("adaptive", "5e0aa3d767213cab"),
        ("smc", "90002a960075af38"),
    ] {
        let outcome = inproc::run(&paper(name)).expect("loop");
        assert_eq!(outcome.digest.hex(), digest, "{name}");
    }
}
