//! No heap allocation per loop step after start-up: every stage's step, the
//! in-process closed loop (one trial and eight in lanes), the transport
//! calls a process makes per period, and the health meter every process
//! records into on its loop.
//! A counting global allocator sees every allocation of this test binary.

use nbeam_testkit::alloc_count::{allocations, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

mod common;

use std::hint::black_box;

use nbeam_controller::Controller;
use nbeam_estimator::Estimator;
use nbeam_plant::SimulatedPlant;
use nbeam_shared::health::HealthMeter;
use nbeam_shared::Role;
use nbeam_supervisor::inproc::lanes::{LaneLoops, LANES};
use nbeam_supervisor::inproc::ClosedLoop;

#[test]
fn stage_steps_and_the_closed_loop_do_not_allocate() {
    for name in ["tsmc", "tsmc_saturated", "adaptive", "smc"] {
        let s = common::paper(name);
        let c = nbeam_supervisor::coefficients(&s);
        let mut plant = SimulatedPlant::new(&s, c);
        let mut est = Estimator::from_scenario(&s, c).expect("estimator");
        let mut ctrl = Controller::from_scenario(&s, c).expect("controller");
        let n = allocations(|| {
            for _ in 0..2000 {
                let (m, _) = plant.measure();
                let e = est.step(&m);
                let u = ctrl.step(&e);
                plant.advance(u.u);
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 2000 stage steps");

        let mut lp = ClosedLoop::new(&s).expect("loop");
        lp.step();
        let n = allocations(|| {
            for _ in 0..2000 {
                lp.step();
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 2000 closed-loop steps");

        let eight: [_; LANES] = std::array::from_fn(|_| s.clone());
        let mut lanes = LaneLoops::new(&eight).expect("lanes");
        lanes.step();
        let n = allocations(|| {
            for _ in 0..2000 {
                lanes.step();
            }
        });
        assert_eq!(n, 0, "{name}: {n} allocations in 2000 steps of eight lanes");
    }
}

#[test]
fn a_multi_mode_beam_steps_without_allocating() {
    let mut s = common::paper("tsmc");
    s.plant.beam.modes = 8;
    s.plant.beam.actuator_at = 0.4;
    let mut lp = ClosedLoop::new(&s).expect("loop");
    lp.step();
    let n = allocations(|| {
        for _ in 0..2000 {
            black_box(lp.step());
        }
    });
    assert_eq!(
        n, 0,
        "{n} allocations in 2000 closed-loop steps of eight modes"
    );
    assert_eq!(lp.plant().modes(), 8);
}

#[test]
fn the_health_meter_records_and_reports_without_allocating() {
    for role in Role::ALL {
        let mut meter = HealthMeter::starting_at(role, 0, 0);
        let n = allocations(|| {
            // Five seconds of a 1 kHz loop: five reports and their resets.
            for k in 0..5000u64 {
                let now = k * 1_000_000;
                meter.record_handling(1_000 + k, 1);
                meter.record_period(k % 100 == 0);
                meter.record_loop_latency(30_000 + k);
                meter.record_tick_lateness(k);
                if meter.due(now) {
                    black_box(meter.report(now));
                }
            }
            black_box(meter.final_report(5_000_000_000));
        });
        assert_eq!(
            n, 0,
            "{role}: {n} allocations in 5000 recordings and 6 reports"
        );
    }
}
