//! The rules of a scenario, checked all at once so that one pass names every
//! broken key.

use super::*;
use crate::model::Coefficients;
use crate::role::Role;

impl Scenario {
    /// Every rule this scenario breaks, one entry per problem.
    pub fn validate(&self) -> Vec<Problem> {
        let mut v = Validator::default();
        if self.name.trim().is_empty() {
            v.problem("name", "must not be empty");
        } else if !self
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
        {
            v.problem(
                "name",
                "may hold only ASCII letters, digits, '_', '-' and '.'",
            );
        }
        self.validate_timing(&mut v);
        self.validate_model(&mut v);
        self.validate_plant(&mut v);
        self.validate_estimator(&mut v);
        self.validate_controller(&mut v);
        v.positive("metrics.settling_band", self.metrics.settling_band);
        v.positive("metrics.sliding_band", self.metrics.sliding_band);
        if let Some(n) = self.metrics.monte_carlo {
            if !(1..=10_000).contains(&n) {
                v.problem(
                    "metrics.monte_carlo",
                    "must be a number of seeds in 1..=10000",
                );
            }
        }
        self.validate_pipeline(&mut v);
        self.validate_hosts(&mut v);
        v.problems
    }

    fn validate_pipeline(&self, v: &mut Validator) {
        let p = &self.pipeline;
        if v.positive("pipeline.deadline_fraction", p.deadline_fraction)
            && p.deadline_fraction > 1.0
        {
            v.problem(
                "pipeline.deadline_fraction",
                "must not exceed 1 (command k is due before tick k + 1)",
            );
        }
        if p.max_consecutive_misses == 0 {
            v.problem("pipeline.max_consecutive_misses", "must be at least 1");
        }
        v.finite("pipeline.safe_command", p.safe_command);
        if let Some(s) = &self.plant.saturation {
            if p.safe_command.is_finite() && !(s.u_min..=s.u_max).contains(&p.safe_command) {
                v.problem(
                    "pipeline.safe_command",
                    "must lie within plant.saturation [u_min, u_max]",
                );
            }
        }
        v.positive("pipeline.startup_timeout", p.startup_timeout);
        v.positive("pipeline.input_timeout", p.input_timeout);
        v.positive("pipeline.flush_interval", p.flush_interval);
        if let Some(live) = &p.live {
            if live.listen.parse::<std::net::SocketAddr>().is_err() {
                v.problem(
                    "pipeline.live.listen",
                    "must be an IP address and port, e.g. \"127.0.0.1:8765\"",
                );
            }
            if live.backlog == 0 {
                v.problem("pipeline.live.backlog", "must be at least 1");
            }
        }
        for role in Role::ALL {
            if let Some(p) = self.processes.get(role) {
                self.validate_process(v, role, p);
            }
        }
    }

    fn validate_process(&self, v: &mut Validator, role: Role, p: &ProcessConfig) {
        let key = |k: &str| format!("processes.{role}.{k}");
        if let Some(cmd) = &p.command {
            if cmd.first().is_none_or(|c| c.trim().is_empty()) {
                v.problem(&key("command"), "must name a program as its first element");
            }
        }
        if let Some(t) = p.input_timeout {
            v.positive(&key("input_timeout"), t);
        }
        if p.restart == RestartPolicy::OnFailure {
            self.validate_restart(v, role, p);
        }
        validate_wait(v, role, p, self.timing.ts);
        if let Some(prio) = p.fifo_priority {
            if !(1..=99).contains(&prio) {
                v.problem(
                    &key("fifo_priority"),
                    &format!("must be between 1 and 99 (got {prio})"),
                );
            }
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        for &cpu in &p.cpus {
            if cpu >= cores {
                v.problem(
                    &key("cpus"),
                    &format!("CPU {cpu} does not exist (this machine has {cores})"),
                );
            }
        }
    }

    fn validate_restart(&self, v: &mut Validator, role: Role, p: &ProcessConfig) {
        let key = |k: &str| format!("processes.{role}.{k}");
        if !role.is_loop_stage() {
            v.problem(
                &key("restart"),
                &format!("\"on-failure\" is for the estimator and the controller; the {role} cannot be restarted within a run (the plant is the clock, the logger the record)"),
            );
        } else if self.pipeline.mode != ClockMode::Realtime {
            v.problem(
                &key("restart"),
                "\"on-failure\" needs pipeline.mode = \"realtime\": in lockstep the period in flight is lost with the process and the plant waits for it forever",
            );
        }
        if p.max_restarts == 0 {
            v.problem(
                &key("max_restarts"),
                "must be at least 1 with restart = \"on-failure\"",
            );
        }
        let b = p.restart_backoff;
        if !(b.is_finite() && (0.0..=60.0).contains(&b)) {
            v.problem(
                &key("restart_backoff"),
                &format!("must be between 0 and 60 s (got {b})"),
            );
        }
    }

    fn validate_timing(&self, v: &mut Validator) {
        let t = &self.timing;
        let ts_ok = v.positive("timing.ts", t.ts);
        let dur_ok = v.positive("timing.duration", t.duration);
        if ts_ok && dur_ok {
            if t.duration < t.ts {
                v.problem("timing.duration", "must be at least one period timing.ts");
            } else if t.duration / t.ts > 1e9 {
                v.problem(
                    "timing.duration",
                    "timing.duration / timing.ts must not exceed 1e9 periods",
                );
            }
        }
    }

    fn validate_model(&self, v: &mut Validator) {
        let m = &self.model;
        match &m.beam {
            Some(b) => {
                for (key, given) in [("k1", m.k1), ("k2", m.k2), ("g", m.g)] {
                    if given.is_some() {
                        v.problem(
                            &format!("model.{key}"),
                            "give either the coefficients k1, k2, g or [model.beam], not both",
                        );
                    }
                }
                v.non_negative("model.beam.alpha", b.alpha);
                v.non_negative("model.beam.beta", b.beta);
                v.nonzero("model.beam.lambda", b.lambda);
            }
            None => {
                let c = m.stated_coefficients().unwrap_or(Coefficients::PAPER);
                v.finite("model.k1", c.k1);
                v.finite("model.k2", c.k2);
                v.nonzero("model.g", c.g);
            }
        }
    }

    fn validate_plant(&self, v: &mut Validator) {
        let p = &self.plant;
        v.finite("plant.x0[0]", p.x0[0]);
        v.finite("plant.x0[1]", p.x0[1]);
        if p.substeps == 0 || p.substeps > 10_000 {
            v.problem("plant.substeps", "must be between 1 and 10000");
        }
        for (i, term) in p.disturbance.iter().enumerate() {
            v.finite(&format!("plant.disturbance[{i}].amplitude"), term.amplitude);
            v.finite(&format!("plant.disturbance[{i}].omega"), term.omega);
        }
        if let Some(s) = &p.saturation {
            let a = v.finite("plant.saturation.u_min", s.u_min);
            let b = v.finite("plant.saturation.u_max", s.u_max);
            if a && b && s.u_min >= s.u_max {
                v.problem(
                    "plant.saturation",
                    "u_min must be less than u_max (rule (18))",
                );
            }
        }
        v.non_negative("plant.noise.measurement_std", p.noise.measurement_std);
        v.non_negative("plant.noise.process_std[0]", p.noise.process_std[0]);
        v.non_negative("plant.noise.process_std[1]", p.noise.process_std[1]);
        self.validate_beam_modes(v);
    }

    fn validate_beam_modes(&self, v: &mut Validator) {
        let b = &self.plant.beam;
        if !(1..=MAX_MODES).contains(&b.modes) {
            v.problem(
                "plant.beam.modes",
                &format!("must be between 1 and {MAX_MODES} (got {})", b.modes),
            );
        }
        for (key, at) in [
            ("plant.beam.actuator_at", b.actuator_at),
            ("plant.beam.sensor_at", b.sensor_at),
        ] {
            v.finite_and(key, at, at > 0.0 && at < 1.0, || {
                format!("must lie strictly between 0 and 1, a fraction of the span (got {at})")
            });
        }
        self.validate_top_mode_step(v);
    }

    /// RK4 is stable for `ω h` up to 2.83 and accurate well below it; the
    /// top mode's frequency grows like `n²` (like `n³` with strain gradient).
    fn validate_top_mode_step(&self, v: &mut Validator) {
        const MAX_OMEGA_H: f64 = 1.0;
        let b = &self.plant.beam;
        let (ts, substeps) = (self.timing.ts, self.plant.substeps);
        if b.is_paper()
            || !(1..=MAX_MODES).contains(&b.modes)
            || substeps == 0
            || !ts.is_finite()
            || ts <= 0.0
        {
            return;
        }
        let omega = self.model.modal(b).k1[b.modes - 1].abs().sqrt();
        let h = ts / f64::from(substeps);
        if omega.is_finite() && omega * h > MAX_OMEGA_H {
            let needed = (omega * ts / MAX_OMEGA_H).ceil();
            v.problem(
                "plant.beam.modes",
                &format!(
                    "mode {}'s frequency {omega:.1} needs RK4 steps of at most {MAX_OMEGA_H}/ω = {:.2e}; \
                     raise plant.substeps to at least {needed} or simulate fewer modes",
                    b.modes,
                    MAX_OMEGA_H / omega
                ),
            );
        }
    }

    fn validate_estimator(&self, v: &mut Validator) {
        let e = &self.estimator;
        match e.kind {
            EstimatorKind::Measured => {
                if e.ekf.is_some() {
                    v.problem(
                        "estimator.ekf",
                        "is used only with estimator.kind = \"ekf\"; remove it or change the kind",
                    );
                }
                if let Some(k1) = e.k1 {
                    v.finite("estimator.k1", k1);
                }
            }
            EstimatorKind::Ekf => {
                if e.k1.is_some() {
                    v.problem(
                        "estimator.k1",
                        "is used only with estimator.kind = \"measured\"; the EKF starts from estimator.ekf.x0",
                    );
                }
                match &e.ekf {
                    None => v.problem(
                        "estimator.ekf",
                        "is required when estimator.kind = \"ekf\" (x0, p0, q, r)",
                    ),
                    Some(k) => {
                        for i in 0..3 {
                            v.finite(&format!("estimator.ekf.x0[{i}]"), k.x0[i]);
                            v.positive(&format!("estimator.ekf.p0[{i}]"), k.p0[i]);
                            v.non_negative(&format!("estimator.ekf.q[{i}]"), k.q[i]);
                        }
                        v.positive("estimator.ekf.r", k.r);
                    }
                }
            }
        }
    }

    fn validate_controller(&self, v: &mut Validator) {
        let c = &self.controller;
        let kind = c.kind.as_str();
        let needs_tsmc = matches!(c.kind, ControllerKind::Tsmc | ControllerKind::TsmcSaturated);
        let require = |v: &mut Validator, present: bool, needed: bool, key: &str| {
            if needed && !present {
                v.problem(
                    key,
                    &format!("is required when controller.kind = \"{kind}\""),
                );
            } else if !needed && present {
                v.problem(
                    key,
                    &format!("is not used when controller.kind = \"{kind}\"; remove it"),
                );
            }
        };
        require(v, c.observer.is_some(), needs_tsmc, "controller.observer");
        require(v, c.surface.is_some(), needs_tsmc, "controller.surface");
        require(
            v,
            c.tau.is_some(),
            c.kind == ControllerKind::TsmcSaturated,
            "controller.tau",
        );
        require(
            v,
            c.smc.is_some(),
            c.kind == ControllerKind::Smc,
            "controller.smc",
        );
        v.non_negative("controller.singularity_floor", c.singularity_floor);

        if let Some(o) = &c.observer {
            v.positive("controller.observer.k", o.k);
            v.positive("controller.observer.beta0", o.beta0);
            v.positive("controller.observer.epsilon", o.epsilon);
            v.odd_fraction("controller.observer", "p0", "q0", o.p0, o.q0);
            v.finite("controller.observer.z0", o.z0);
        }
        if let Some(s) = &c.surface {
            v.positive("controller.surface.alpha1", s.alpha1);
            v.positive("controller.surface.beta1", s.beta1);
            v.positive("controller.surface.delta", s.delta);
            v.positive("controller.surface.mu", s.mu);
            if v.odd_fraction("controller.surface", "p1", "q1", s.p1, s.q1) && 2 * s.p1 <= s.q1 {
                v.problem(
                    "controller.surface.p1",
                    &format!(
                        "p1/q1 = {}/{} must exceed 1/2 (Lemma 2, condition (50)) or the law is singular at x1 = 0",
                        s.p1, s.q1
                    ),
                );
            }
            v.odd_fraction("controller.surface", "p2", "q2", s.p2, s.q2);
        }
        if let Some(tau) = c.tau {
            v.positive("controller.tau", tau);
        }
        if let Some(s) = &c.smc {
            v.positive("controller.smc.upsilon", s.upsilon);
            v.positive("controller.smc.k", s.k);
            v.finite("controller.smc.k1_min", s.k1_min);
        }
    }
}

/// Collects broken rules; each check returns whether the value passed, so a
/// dependent check runs only on a value that makes sense.
#[derive(Debug, Default)]
pub struct Validator {
    pub problems: Vec<Problem>,
}

impl Validator {
    pub fn problem(&mut self, key: &str, rule: &str) {
        self.problems.push(Problem {
            key: key.to_string(),
            rule: rule.to_string(),
        });
    }

    pub fn finite(&mut self, key: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.problem(key, &format!("must be a finite number (got {x})"));
            false
        }
    }

    pub fn positive(&mut self, key: &str, x: f64) -> bool {
        self.finite_and(key, x, x > 0.0, || {
            format!("must be greater than 0 (got {x})")
        })
    }

    pub fn non_negative(&mut self, key: &str, x: f64) -> bool {
        self.finite_and(key, x, x >= 0.0, || {
            format!("must not be negative (got {x})")
        })
    }

    pub fn nonzero(&mut self, key: &str, x: f64) -> bool {
        self.finite_and(key, x, x != 0.0, || "must not be 0".to_string())
    }

    /// A finite `x` for which `holds`; otherwise one problem, the first rule
    /// it breaks.
    pub fn finite_and(
        &mut self,
        key: &str,
        x: f64,
        holds: bool,
        rule: impl FnOnce() -> String,
    ) -> bool {
        if !self.finite(key, x) {
            return false;
        }
        if !holds {
            self.problem(key, &rule());
        }
        holds
    }

    /// Odd positive integers `p < q` (section 3).
    pub fn odd_fraction(&mut self, section: &str, pk: &str, qk: &str, p: u32, q: u32) -> bool {
        let mut ok = true;
        for (k, x) in [(pk, p), (qk, q)] {
            if x == 0 || x % 2 == 0 {
                self.problem(
                    &format!("{section}.{k}"),
                    &format!("must be an odd positive integer (got {x})"),
                );
                ok = false;
            }
        }
        if ok && p >= q {
            self.problem(
                &format!("{section}.{pk}"),
                &format!("{pk} must be less than {qk} (got {p}/{q})"),
            );
            ok = false;
        }
        ok
    }
}

/// The wait keys of one process: the strategy fits the role, the margins fit
/// a period.
fn validate_wait(v: &mut Validator, role: Role, p: &ProcessConfig, ts: f64) {
    let key = |k: &str| format!("processes.{role}.{k}");
    match (role, p.wait) {
        (Role::Logger, Some(WaitStrategy::Hybrid | WaitStrategy::Spin)) => v.problem(
            &key("wait"),
            "the logger waits by \"poll\" or \"event\" (it has no schedule to wake for)",
        ),
        (r, Some(WaitStrategy::Poll)) if r != Role::Logger => v.problem(
            &key("wait"),
            "\"poll\" is the logger's: a loop stage waits by \"event\", \"hybrid\" or \"spin\"",
        ),
        _ => {}
    }
    if let Some(x) = p.poll_us {
        if v.positive(&key("poll_us"), x) && x > 100_000.0 {
            v.problem(
                &key("poll_us"),
                "must be at most 100 000 µs (a subscriber's buffer holds 4096 samples)",
            );
        }
    }
    for (k, value) in [("prewake_us", p.prewake_us), ("spin_us", p.spin_us)] {
        if let Some(x) = value {
            if v.non_negative(&key(k), x) && x * 1e-6 > ts {
                v.problem(&key(k), "must not exceed one period timing.ts");
            }
        }
    }
}
