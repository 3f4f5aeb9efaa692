//! The spillover study: the paper's one-mode observer, controller and EKF
//! acting on a beam of several modes (`[plant.beam] modes`), run in-process.
//! Per case and number of modes: when mode 1 and the mid-span deflection
//! settle, how far the higher modes move and how much energy they take,
//! and what the control costs.

use nbeam_shared::config::MAX_MODES;
use nbeam_shared::galerkin::ModalCoefficients;
use nbeam_shared::Scenario;
use serde::Serialize;

use crate::inproc::{BuildError, ClosedLoop};

/// The cases of the README's table: 7.1 and 7.2 with the paper's gains and
/// with the tuned gains of `configs/tuned-*.toml`.
pub const CASES: [(&str, &str); 4] = [
    (
        "7.1 paper gains",
        include_str!("../../configs/paper-7.1-tsmc.toml"),
    ),
    (
        "7.1 tuned gains",
        include_str!("../../configs/tuned-7.1-tsmc.toml"),
    ),
    (
        "7.2 paper gains",
        include_str!("../../configs/paper-7.2-tsmc-saturated.toml"),
    ),
    (
        "7.2 tuned gains",
        include_str!("../../configs/tuned-7.2-tsmc-saturated.toml"),
    ),
];

/// The numbers of modes of the README's table.
pub const MODES: [usize; 4] = [1, 2, 3, 5];

/// One case on a beam of `modes` modes.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub case: String,
    pub modes: usize,
    /// `t_s` of `|Q_1|` for the scenario's settling band, if it stayed in
    /// the band for at least [`MIN_DWELL`] before the end.
    pub ts_mode1: Option<f64>,
    /// `t_s` of the mid-span deflection `|w(1/2, t)|`, same band.
    pub ts_midspan: Option<f64>,
    /// `‖e_y‖∞` with `e_y = w(1/2, t)` (`y_d = 0`).
    pub ey_inf: f64,
    /// `max_t max_{n ≥ 2} |Q_n|`.
    pub higher_peak: f64,
    /// `max_t Σ_{n ≥ 2} E_n`, `E_n = (Q̇_n² + K1_n Q_n²) / 2`.
    pub higher_energy_peak: f64,
    /// `Σ_{n ≥ 2} E_n` at the end of the run.
    pub higher_energy_end: f64,
    /// The same for mode 1 at `t = 0`, for scale.
    pub mode1_energy_start: f64,
    /// `max |Q_1|` over the run's last time unit: what is left of mode 1.
    pub mode1_tail: f64,
    /// `‖u‖∞` and RMS of the applied command.
    pub u_inf: f64,
    pub u_rms: f64,
    pub settling_band: f64,
}

/// What a run leaves for the figures, every `every`-th period.
#[derive(Clone, Debug, Default)]
pub struct Series {
    pub t: Vec<f64>,
    /// `q[k][n]`: `Q_{n+1}` at `t[k]`.
    pub q: Vec<[f64; MAX_MODES]>,
    /// `energy[k][n]`: `E_{n+1}` at `t[k]`.
    pub energy: Vec<[f64; MAX_MODES]>,
    pub modes: usize,
}

/// How long before the end a signal must have stayed in its band to count
/// as settled: a last sample in the band is a zero crossing, not rest.
pub const MIN_DWELL: f64 = 0.5;

/// The first time after which `|v|` stays within `band`.
#[derive(Clone, Copy, Debug)]
struct Settling {
    band: f64,
    from: Option<f64>,
}

impl Settling {
    fn push(&mut self, t: f64, v: f64, next_t: f64) {
        if v.is_nan() || v.abs() > self.band {
            self.from = Some(next_t);
        } else if self.from.is_none() {
            self.from = Some(t);
        }
    }
}

/// `scenario` with its plant's beam given `modes` modes.
pub fn with_modes(scenario: &Scenario, modes: usize) -> Scenario {
    let mut s = scenario.clone();
    s.plant.beam.modes = modes;
    s
}

/// Run `scenario` on its beam, keeping every `every`-th period for figures.
pub fn run(case: &str, scenario: &Scenario, every: usize) -> Result<(Row, Series), BuildError> {
    let c: ModalCoefficients = scenario.model.modal(&scenario.plant.beam);
    let n = c.modes;
    let mut l = ClosedLoop::new(scenario)?;
    let band = scenario.metrics.settling_band;
    let (mut mode1, mut mid) = (Settling { band, from: None }, Settling { band, from: None });
    let ts = scenario.timing.ts;
    let mut row = Row {
        case: case.to_string(),
        modes: n,
        ts_mode1: None,
        ts_midspan: None,
        ey_inf: 0.0,
        higher_peak: 0.0,
        higher_energy_peak: 0.0,
        higher_energy_end: 0.0,
        mode1_energy_start: 0.0,
        mode1_tail: 0.0,
        u_inf: 0.0,
        u_rms: 0.0,
        settling_band: band,
    };
    let mut series = Series {
        modes: n,
        ..Series::default()
    };
    let mut u_sq = 0.0;
    let steps = scenario.timing.steps();
    let mut energies = [0.0; MAX_MODES];
    for k in 0..steps {
        let s = l.plant().modal_state();
        let t = k as f64 * ts;
        let w = c.deflection_at(0.5, &s.q);
        mode1.push(t, s.q[0], t + ts);
        mid.push(t, w, t + ts);
        row.ey_inf = row.ey_inf.max(w.abs());
        if t >= steps as f64 * ts - 1.0 {
            row.mode1_tail = row.mode1_tail.max(s.q[0].abs());
        }
        for (m, e) in energies.iter_mut().enumerate().take(n) {
            *e = c.mode_energy(m, s.q[m], s.v[m]);
        }
        let higher: f64 = energies[1..n].iter().sum();
        row.higher_energy_peak = row.higher_energy_peak.max(higher);
        row.higher_peak = s.q[1..n]
            .iter()
            .fold(row.higher_peak, |p, q| p.max(q.abs()));
        if k == 0 {
            row.mode1_energy_start = energies[0];
        }
        if k as usize % every == 0 {
            series.t.push(t);
            series.q.push(s.q);
            series.energy.push(energies);
        }
        let r = l.step();
        row.u_inf = row.u_inf.max(r.u.abs());
        u_sq += r.u * r.u;
    }
    let end = l.plant().modal_state();
    row.higher_energy_end = (1..n).fold(0.0, |e, m| e + c.mode_energy(m, end.q[m], end.v[m]));
    row.u_rms = (u_sq / steps.max(1) as f64).sqrt();
    let settled = |from: Option<f64>| from.filter(|t| *t <= steps as f64 * ts - MIN_DWELL);
    row.ts_mode1 = settled(mode1.from);
    row.ts_midspan = settled(mid.from);
    Ok((row, series))
}

fn time(t: Option<f64>) -> String {
    t.map_or("–".to_string(), |t| format!("{t:.3}"))
}

/// The study as the README's markdown table.
pub fn markdown(rows: &[Row]) -> String {
    let mut out = String::from(
        "| case | modes | t_s mode 1 | t_s mid-span | max \\|Q_1\\| in the last 1 | ‖w(½)‖∞ | max \\|Q_n≥2\\| | peak E_n≥2 | E_n≥2 at the end | ‖u‖∞ | u RMS |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let higher = |v: f64| {
            if r.modes == 1 {
                "–".to_string()
            } else {
                format!("{v:.2e}")
            }
        };
        out.push_str(&format!(
            "| {} | {} | {} | {} | {:.2e} | {:.4} | {} | {} | {} | {:.2} | {:.2} |\n",
            r.case,
            r.modes,
            time(r.ts_mode1),
            time(r.ts_midspan),
            r.mode1_tail,
            r.ey_inf,
            higher(r.higher_peak),
            higher(r.higher_energy_peak),
            higher(r.higher_energy_end),
            r.u_inf,
            r.u_rms,
        ));
    }
    out
}

/// A case or option the study cannot run.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("spillover case {case}: {source}")]
    Case {
        case: String,
        #[source]
        source: nbeam_shared::ConfigError,
    },
    #[error("spillover case {case} with {modes} modes: {problems}")]
    Invalid {
        case: String,
        modes: usize,
        problems: String,
    },
    #[error("spillover case {case}: {source}")]
    Build {
        case: String,
        #[source]
        source: BuildError,
    },
}

/// Where the force and the sensor sit and what is measured, as
/// `[plant.beam]` gives them (the number of modes comes from the study).
#[derive(Clone, Copy, Debug, Default)]
pub struct Placement {
    pub actuator_at: Option<f64>,
    pub sensor_at: Option<f64>,
    pub output: Option<nbeam_shared::config::BeamOutput>,
}

/// Every case of [`CASES`] on a beam of each of `modes`, in parallel, in
/// the order case by case, then modes; each with its series every `every`
/// periods.
pub fn study(
    modes: &[usize],
    placement: Placement,
    every: usize,
) -> Result<Vec<(Row, Series)>, StudyError> {
    use rayon::prelude::*;
    let mut jobs = Vec::new();
    for (case, text) in CASES {
        let base =
            Scenario::from_toml_str(text, &format!("embedded case {case}")).map_err(|source| {
                StudyError::Case {
                    case: case.to_string(),
                    source,
                }
            })?;
        for &n in modes {
            let mut s = with_modes(&base, n);
            let b = &mut s.plant.beam;
            b.actuator_at = placement.actuator_at.unwrap_or(b.actuator_at);
            b.sensor_at = placement.sensor_at.unwrap_or(b.sensor_at);
            b.output = placement.output.unwrap_or(b.output);
            let problems = s.validate();
            if !problems.is_empty() {
                let problems: Vec<String> = problems
                    .iter()
                    .map(|p| format!("{}: {}", p.key, p.rule))
                    .collect();
                return Err(StudyError::Invalid {
                    case: case.to_string(),
                    modes: n,
                    problems: problems.join("; "),
                });
            }
            jobs.push((case, s));
        }
    }
    jobs.par_iter()
        .map(|(case, s)| {
            run(case, s, every).map_err(|source| StudyError::Build {
                case: case.to_string(),
                source,
            })
        })
        .collect()
}
