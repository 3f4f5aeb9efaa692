//! One plant period, one EKF step, one controller step per law, one
//! in-process closed-loop step, a whole 10 s run of each paper scenario,
//! and the same runs eight at a time side by side in lanes (per group).

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use nbeam_controller::Controller;
use nbeam_estimator::Estimator;
use nbeam_plant::SimulatedPlant;
use nbeam_shared::record::EstimateOut;
use nbeam_supervisor::inproc::lanes::{self, LANES};
use nbeam_supervisor::inproc::{self, ClosedLoop};
use nbeam_supervisor::scenarios::{DEFAULT, PAPER};

fn steps(c: &mut Criterion) {
    let adaptive = DEFAULT.load().expect("embedded scenario");
    let coeffs = adaptive.model.coefficients();

    // A fresh plant every 10 000 periods, so that `d` comes from the table
    // as in a run (past the run's end it is evaluated directly).
    let fresh = SimulatedPlant::new(&adaptive, coeffs);
    let mut plant = fresh.clone();
    c.bench_function("plant period (10 RK4 substeps)", |b| {
        b.iter(|| {
            if plant.seq() == adaptive.timing.steps() {
                plant = fresh.clone();
            }
            let (m, _) = plant.measure();
            black_box(plant.advance(black_box(m.y * -3.0)))
        })
    });

    let mut ekf = Estimator::from_scenario(&adaptive, coeffs).expect("ekf");
    let mut plant = SimulatedPlant::new(&adaptive, coeffs);
    let (m, _) = plant.measure();
    c.bench_function("EKF step", |b| {
        b.iter(|| black_box(ekf.step(black_box(&m))))
    });

    for e in &PAPER {
        let s = e.load().expect("embedded scenario");
        let mut ctrl = Controller::from_scenario(&s, coeffs).expect("controller");
        let est = EstimateOut {
            seq: 0,
            x_hat: [0.3, -1.0],
            k1_hat: 97.4,
            p_diag: [0.0; 3],
        };
        c.bench_function(&format!("controller step ({})", s.name), |b| {
            b.iter(|| black_box(ctrl.step(black_box(&est))))
        });
    }

    let fresh = ClosedLoop::new(&adaptive).expect("loop");
    let mut lp = fresh.clone();
    let mut k = 0;
    c.bench_function("closed-loop step (adaptive)", |b| {
        b.iter(|| {
            if k == adaptive.timing.steps() {
                (lp, k) = (fresh.clone(), 0);
            }
            k += 1;
            black_box(lp.step())
        })
    });

    let mut group = c.benchmark_group("whole run");
    group.sample_size(20);
    for e in &PAPER {
        let s = e.load().expect("embedded scenario");
        group.bench_function(format!("{} 10 s at Ts = 1 ms", s.name), |b| {
            b.iter(|| black_box(inproc::run(&s).expect("run")))
        });
    }
    group.finish();

    let mut group = c.benchmark_group("eight runs in lanes");
    group.sample_size(10);
    for e in &PAPER {
        let s = e.load().expect("embedded scenario");
        let eight: [_; LANES] = std::array::from_fn(|_| s.clone());
        group.bench_function(format!("{} 10 s at Ts = 1 ms", s.name), |b| {
            b.iter(|| black_box(lanes::run(&eight).expect("lanes")))
        });
    }
    group.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
