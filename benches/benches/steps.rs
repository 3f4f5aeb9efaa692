//! One plant period, one EKF step, one controller step per law, one
//! in-process closed-loop step, and a whole 10 s adaptive run.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

use nbeam_controller::Controller;
use nbeam_estimator::Estimator;
use nbeam_plant::SimulatedPlant;
use nbeam_shared::record::EstimateOut;
use nbeam_supervisor::inproc::{self, ClosedLoop};
use nbeam_supervisor::scenarios::{DEFAULT, PAPER};

fn steps(c: &mut Criterion) {
    let adaptive = DEFAULT.load().expect("embedded scenario");
    let coeffs = adaptive.model.coefficients();

    let mut plant = SimulatedPlant::new(&adaptive, coeffs);
    c.bench_function("plant period (10 RK4 substeps)", |b| {
        b.iter(|| {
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

    let mut lp = ClosedLoop::new(&adaptive).expect("loop");
    c.bench_function("closed-loop step (adaptive)", |b| {
        b.iter(|| black_box(lp.step()))
    });

    let mut group = c.benchmark_group("whole run");
    group.sample_size(20);
    group.bench_function("adaptive 10 s at Ts = 1 ms", |b| {
        b.iter(|| black_box(inproc::run(&adaptive).expect("run")))
    });
    group.finish();
}

criterion_group!(benches, steps);
criterion_main!(benches);
