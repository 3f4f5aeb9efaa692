//! Properties of the closed loop that the paper's theorems promise, checked
//! on the in-process simulator with the paper's scenarios.

mod common;

use common::{paper, reaching_law_solution};
use nbeam_controller::{DisturbanceObserver, Surface, Tsmc};
use nbeam_plant::SimulatedPlant;
use nbeam_shared::record::EstimateOut;
use nbeam_shared::Scenario;
use nbeam_supervisor::inproc;

/// Max over the run of `|s2 - s2_exact| / |s2(0)|`, where `s2_exact` solves
/// (16) from the same start.
fn s2_deviation(scenario: &Scenario) -> f64 {
    let (_, records) = inproc::run_recorded(scenario).expect("loop");
    let g = scenario.controller.surface.expect("surface");
    let r = f64::from(g.p2) / f64::from(g.q2);
    let s0 = records[0].s2;
    records
        .iter()
        .map(|rec| (rec.s2 - reaching_law_solution(s0, g.delta, g.mu, r, rec.t)).abs() / s0.abs())
        .fold(0.0, f64::max)
}

fn with_period(mut s: Scenario, ts: f64) -> Scenario {
    s.plant.substeps = ((1e-3 / ts).round() as u32 * 10).max(1);
    s.timing.ts = ts;
    s
}

#[test]
fn s2_follows_the_reaching_law_to_first_order_in_ts() {
    // Theorem 2 (16): s2' = -δ s2 - μ sig(s2)^(p2/q2) along the loop, for
    // both the plain and the saturated law (Theorem 3, (25)), whatever d.
    for name in ["tsmc", "tsmc_saturated"] {
        let coarse = s2_deviation(&with_period(paper(name), 1e-3));
        let fine = s2_deviation(&with_period(paper(name), 2.5e-4));
        assert!(
            coarse < 20.0 * 1e-3,
            "{name}: deviation {coarse} at Ts = 1 ms"
        );
        // First order: a period four times shorter cuts the deviation by
        // about four (2 to 8 allows for the switching terms' chatter).
        let ratio = coarse / fine;
        eprintln!(
            "{name}: max relative s2 deviation {coarse:.3e} at Ts = 1 ms, {fine:.3e} at 0.25 ms"
        );
        assert!(
            (2.0..8.0).contains(&ratio),
            "{name}: deviation {coarse} at 1 ms, {fine} at 0.25 ms (ratio {ratio})"
        );
    }
}

#[test]
fn observer_s_reaches_zero_before_the_lemma_1_bound_without_saturation() {
    // Theorem 1 with V0 = s²/2 (10): start the observer away from s = 0.
    let mut s = paper("tsmc");
    let obs = s.controller.observer.as_mut().expect("observer");
    obs.z0 = 0.0; // s(0) = z(0) - x2(0) = -5
    s.metrics.sliding_band = 0.1;
    let outcome = inproc::run(&s).expect("loop");
    let check = outcome.metrics.lemma1.observer_s.expect("observer check");
    assert_eq!(check.initial, -5.0);
    let reached = check.reached_at.expect("s settles");
    assert!(
        reached <= check.bound,
        "s within ±0.1 from {reached} s, Lemma 1 bound {} s",
        check.bound
    );
    assert!(check.respected);
}

#[test]
fn s2_reaches_zero_before_its_lemma_1_bound() {
    for name in ["tsmc", "tsmc_saturated"] {
        let outcome = inproc::run(&paper(name)).expect("loop");
        let check = outcome.metrics.lemma1.s2.expect("s2 check");
        assert!(check.respected, "{name}: {check:?}");
    }
}

#[test]
fn ekf_k1_estimate_enters_5_percent_of_97_4_within_0_1_s() {
    let outcome = inproc::run(&paper("adaptive")).expect("loop");
    let at = outcome
        .metrics
        .k1_within_5pct_at
        .expect("K̂1 never within 5 %");
    assert!(at <= 0.1, "K̂1 within 5 % of 97.4 only from {at} s");
    // It starts from 20, far outside the band.
    assert!(at > 0.0);
}

#[test]
fn ekf_k1_converges_for_every_noise_seed_without_process_noise() {
    // With measurement noise only, K1 is identified early whatever the draw.
    for seed in 1..=8 {
        let mut s = paper("adaptive");
        s.plant.noise.process_std = [0.0; 2];
        s.plant.noise.seed = seed;
        let m = inproc::run(&s).expect("loop").metrics;
        let at = m.k1_within_5pct_at.expect("K̂1 never within 5 %");
        assert!(at <= 0.1, "seed {seed}: within 5 % only from {at} s");
        let early = &m.k1_error_windows[1];
        assert!(
            early.mean_abs_error < 0.05 * 97.4,
            "seed {seed}: mean |K̂1 - K1| over [0.1, 1) s = {}",
            early.mean_abs_error
        );
    }
}

#[test]
fn every_paper_scenario_stabilises_the_beam() {
    for name in ["tsmc", "tsmc_saturated", "smc"] {
        let outcome = inproc::run(&paper(name)).expect("loop");
        let f = outcome.final_state;
        assert!(
            f.x1.abs() < 1e-3 && f.x2.abs() < 2e-2,
            "{name}: final {f:?}"
        );
        assert_eq!(outcome.controller.non_finite_replaced, 0, "{name}");
    }
    // The adaptive scenario's process noise (std 0.01 on x1 and x2 every
    // period) keeps kicking the beam: judge the noise-free loop by its end
    // state and the noisy one by its RMS over the second half.
    let mut quiet = paper("adaptive");
    quiet.plant.noise.process_std = [0.0; 2];
    quiet.plant.noise.measurement_std = 0.0;
    let f = inproc::run(&quiet).expect("loop").final_state;
    assert!(
        f.x1.abs() < 0.05 && f.x2.abs() < 0.1,
        "noise-free adaptive: final {f:?}"
    );
    let (_, records) = inproc::run_recorded(&paper("adaptive")).expect("loop");
    let tail: Vec<f64> = records
        .iter()
        .filter(|r| r.t >= 5.0)
        .map(|r| r.x[0])
        .collect();
    let rms = (tail.iter().map(|x| x * x).sum::<f64>() / tail.len() as f64).sqrt();
    assert!(rms < 0.2, "adaptive: RMS of x1 over [5, 10) s = {rms}");
}

#[test]
fn saturated_scenarios_apply_only_commands_within_the_bounds() {
    for name in ["tsmc_saturated", "adaptive"] {
        let (outcome, records) = inproc::run_recorded(&paper(name)).expect("loop");
        assert!(records.iter().all(|r| (-30.0..=10.0).contains(&r.u)));
        assert!(
            outcome.plant.saturated > 0,
            "{name}: saturation never acted"
        );
        assert!(outcome.metrics.uc_inf > outcome.metrics.u_inf);
    }
}

#[test]
fn a_run_is_a_pure_function_of_its_scenario() {
    let s = paper("adaptive");
    let a = inproc::run(&s).expect("loop");
    let b = inproc::run(&s).expect("loop");
    assert_eq!(a.digest, b.digest);
    assert_eq!(a.metrics, b.metrics);
    let mut other_seed = s.clone();
    other_seed.plant.noise.seed += 1;
    assert_ne!(inproc::run(&other_seed).expect("loop").digest, a.digest);
}

#[test]
fn printed_eq_49_diverges_and_the_derived_law_does_not() {
    // ERRATA 1: relative to Theorem 2, (49) flips the signs of α1 x2,
    // β1 d/dt sig(x1), d̂, δ s2 and μ sig(s2). Drive the plant with the
    // printed law built from the same terms and watch it blow up.
    let s = paper("tsmc");
    let coeffs = nbeam_supervisor::coefficients(&s);
    let model = coeffs.nominal();
    let tsmc = Tsmc::new(
        model,
        DisturbanceObserver::new(s.controller.observer.expect("observer")),
        Surface::new(s.controller.surface.expect("surface"), 1e-5),
        None,
        s.timing.ts,
    );
    let printed_peak = {
        let mut plant = SimulatedPlant::new(&s, coeffs);
        let mut state = tsmc.initial_state();
        let mut peak = 0.0f64;
        for _ in 0..100 {
            let (m, _) = plant.measure();
            let est = EstimateOut {
                seq: m.seq,
                x_hat: m.x_measured,
                k1_hat: coeffs.k1,
                p_diag: [0.0; 3],
            };
            let t = tsmc.terms(&state, &est);
            let [x1, _] = est.x_hat;
            let g = model.g; // the printed g = -1.09
            let u = -(coeffs.k1 * x1
                + model.k2 * x1.powi(3)
                + t.alpha_x2
                + t.beta_d_sig
                + t.observer.d_hat
                + t.reaching)
                / g;
            state.z =
                tsmc.observer
                    .advance(state.z, &t.observer, model.input_gain() * u, s.timing.ts);
            plant.advance(u);
            let x1_next = plant.state()[0];
            peak = peak.max(if x1_next.is_finite() {
                x1_next.abs()
            } else {
                f64::INFINITY
            });
        }
        peak
    };
    assert!(
        printed_peak > 1e3,
        "printed (49) stayed bounded: peak |x1| = {printed_peak}"
    );

    let (_, records) = inproc::run_recorded(&s).expect("loop");
    let derived_peak = records.iter().map(|r| r.x[0].abs()).fold(0.0, f64::max);
    assert!(derived_peak < 1.1, "derived law peak |x1| = {derived_peak}");
}
