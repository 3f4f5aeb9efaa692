//! The snapshot as the terminal shows it: for each pipeline a title, one
//! row per process and a line of the plant's loop figures, as plain
//! strings (pure, so that tests read what the screen will say).

use nbeam_shared::Role;

use super::snapshot::{PipelineSnapshot, ProcessSnapshot, Snapshot};

/// The column headings of a process row.
pub const HEADER: [&str; 7] = [
    "process",
    "state",
    "CPU %",
    "handled/s",
    "handling p50",
    "handling p99",
    "restarts",
];

/// One pipeline as text.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineRows {
    pub title: String,
    pub rows: Vec<[String; 7]>,
    pub plant: String,
}

const NONE: &str = "-";

fn or_dash<T>(v: Option<T>, f: impl FnOnce(T) -> String) -> String {
    v.map(f).unwrap_or_else(|| NONE.to_string())
}

/// Microseconds with a precision that suits their size.
pub fn micros(us: f64) -> String {
    if us >= 1000.0 {
        format!("{:.1} ms", us / 1000.0)
    } else if us >= 100.0 {
        format!("{us:.0} µs")
    } else {
        format!("{us:.1} µs")
    }
}

/// A rate per second, shortened above ten thousand.
pub fn rate(per_s: f64) -> String {
    if per_s >= 10_000.0 {
        format!("{:.1}k", per_s / 1000.0)
    } else {
        format!("{per_s:.0}")
    }
}

/// One process's row.
pub fn process_row(role: Role, p: &ProcessSnapshot) -> [String; 7] {
    [
        role.to_string(),
        p.state.as_str().to_string(),
        or_dash(p.cpu_percent, |c| format!("{c:.1}")),
        or_dash(p.handled_per_s, rate),
        or_dash(p.handling_p50_us, micros),
        or_dash(p.handling_p99_us, micros),
        or_dash(p.restarts, |r| r.to_string()),
    ]
}

/// The pipeline's title: prefix, scenario and mode.
pub fn title(p: &PipelineSnapshot) -> String {
    format!(
        "{}  scenario {}  mode {}",
        p.prefix,
        p.scenario,
        p.mode.unwrap_or("unknown")
    )
}

/// The plant's loop figures on one line.
pub fn plant_line(p: &PipelineSnapshot) -> String {
    let Some(periods) = p.periods else {
        return "plant: no report yet".to_string();
    };
    let latency = or_dash(p.loop_latency_us, |l| {
        format!("p50 {} p99 {}", micros(l.p50), micros(l.p99))
    });
    format!(
        "periods {periods} ({}/s)  loop latency {latency}  lateness p99 {}  deadline misses {} ({} last window)",
        or_dash(p.periods_per_s, rate),
        or_dash(p.tick_lateness_p99_us, micros),
        or_dash(p.deadline_misses, |m| m.to_string()),
        or_dash(p.deadline_misses_last_window, |m| m.to_string()),
    )
}

/// One pipeline's title, rows and plant line.
pub fn pipeline_rows(p: &PipelineSnapshot) -> PipelineRows {
    PipelineRows {
        title: title(p),
        rows: Role::ALL
            .iter()
            .map(|&r| process_row(r, p.processes.get(r)))
            .collect(),
        plant: plant_line(p),
    }
}

/// Every pipeline's text.
pub fn rows(s: &Snapshot) -> Vec<PipelineRows> {
    s.pipelines.iter().map(pipeline_rows).collect()
}

#[cfg(test)]
mod tests {
    use super::super::snapshot::tests::{running_pipeline, PREFIX};
    use super::super::snapshot::{pipeline_snapshot, PipelineObs};
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn numbers_are_shown_at_a_readable_precision() {
        assert_eq!(micros(2.345), "2.3 µs");
        assert_eq!(micros(123.4), "123 µs");
        assert_eq!(micros(4567.0), "4.6 ms");
        assert_eq!(rate(999.6), "1000");
        assert_eq!(rate(20_000.0), "20.0k");
    }

    #[test]
    fn a_running_pipeline_shows_each_role_and_the_plant() {
        let t = 20 * S;
        let r = pipeline_rows(&pipeline_snapshot(&running_pipeline(t), t));
        assert_eq!(
            r.title,
            format!("{PREFIX}  scenario adaptive  mode realtime")
        );
        let names: Vec<&str> = r.rows.iter().map(|row| row[0].as_str()).collect();
        assert_eq!(names, ["plant", "estimator", "controller", "logger"]);
        assert_eq!(
            r.rows[1],
            [
                "estimator",
                "running",
                "25.0",
                "1000",
                "2.0 µs",
                "9.0 µs",
                "0"
            ]
        );
        assert_eq!(
            r.plant,
            "periods 2000 (1000/s)  loop latency p50 40.0 µs p99 80.0 µs  lateness p99 12.0 µs  deadline misses 3 (1 last window)"
        );
    }

    #[test]
    fn what_is_not_known_is_a_dash() {
        let t = 20 * S;
        let mut obs = PipelineObs::new(PREFIX);
        *obs.process_mut(Role::Logger) = Some(Default::default());
        let r = pipeline_rows(&pipeline_snapshot(&obs, t));
        assert!(r.title.ends_with("mode unknown"), "{}", r.title);
        assert_eq!(r.rows[0], ["plant", "absent", "-", "-", "-", "-", "-"]);
        assert_eq!(r.rows[3][1], "waiting");
        assert_eq!(r.plant, "plant: no report yet");
    }
}
