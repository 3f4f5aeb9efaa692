//! Pipeline trials as Slurm job steps: the tuner runs inside an allocation
//! (`salloc`/`sbatch`) and starts each trial as `srun --exclusive -N1 -n1
//! <exe> trial DIR`. The trial's scenario goes in as `DIR/scenario.toml` and
//! its outcome comes back as `DIR/result-<attempt>.toml`, through the run directory,
//! which a cluster shares between its nodes. TOML, because it holds NaN and
//! infinities and its floats parse back to the same bits, so a lockstep
//! trial costs through Slurm exactly what it costs here.

use std::fs::File;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

use nbeam_shared::config::ClockMode;
use nbeam_shared::Scenario;

use crate::cost::Trial;
use crate::trial;

/// The trial's scenario, written by the tuner.
pub const SCENARIO_FILE: &str = "scenario.toml";
/// srun's and the step's output, kept with a failed trial.
pub const LOG_FILE: &str = "step.log";

#[derive(Serialize, Deserialize)]
struct StepResult {
    trial: Trial,
}

/// How a trial's steps are started.
#[derive(Clone, Copy, Debug)]
pub struct StepSpec<'a> {
    /// The tuner executable, whose `trial` subcommand the step runs.
    pub exe: &'a Path,
    /// Steps run again after a failed one.
    pub retries: u32,
    /// CPUs per step (`srun -c`).
    pub cpus: u32,
    /// The tuner's own stop request: a step interrupted then is not retried.
    pub stop: Option<&'a AtomicBool>,
}

/// Run `scenario` as a Slurm step in `dir`, again after a step that fails
/// (srun or the step exits with an error, leaves no result, or was
/// interrupted without the tuner asking), up to `retries` more times; the
/// trial and how many steps it took. Each attempt has its own result
/// file, so a step orphaned by a failed srun cannot answer for a later one.
pub fn step_trial(
    spec: StepSpec<'_>,
    scenario: &Scenario,
    dir: &Path,
    clock: ClockMode,
    keep: bool,
) -> (Trial, u32) {
    if let Err(e) = std::fs::create_dir_all(dir)
        .and_then(|()| std::fs::write(dir.join(SCENARIO_FILE), scenario.to_toml_string()))
    {
        return (
            Trial::Failed(format!(
                "writing the trial's input in {}: {e}",
                dir.display()
            )),
            0,
        );
    }
    let stopping = || spec.stop.is_some_and(|s| s.load(Ordering::SeqCst));
    let mut why = String::new();
    for attempt in 1..=spec.retries + 1 {
        let result = format!("result-{attempt}.toml");
        match step(spec, dir, clock, &result).and_then(|()| read_result(dir, &result)) {
            Ok(Trial::Interrupted) if !stopping() => {
                why =
                    "the step was interrupted (scancel, preemption or a drained node)".to_string();
            }
            Ok(trial) => {
                if matches!(trial, Trial::Ran(_)) && !keep {
                    let _ = std::fs::remove_dir_all(dir);
                }
                return (trial, attempt);
            }
            Err(_) if stopping() => return (Trial::Interrupted, attempt),
            Err(e) => why = e,
        }
    }
    let trial = Trial::Failed(format!(
        "its Slurm step failed {} times; the last: {why}; see {}",
        spec.retries + 1,
        dir.join(LOG_FILE).display()
    ));
    (trial, spec.retries + 1)
}

/// One `srun` of the trial, its output appended to the trial's log.
fn step(spec: StepSpec<'_>, dir: &Path, clock: ClockMode, result: &str) -> Result<(), String> {
    let log = File::options()
        .create(true)
        .append(true)
        .open(dir.join(LOG_FILE))
        .map_err(|e| format!("opening {}: {e}", dir.join(LOG_FILE).display()))?;
    let err = log.try_clone().map_err(|e| e.to_string())?;
    let status = Command::new("srun")
        .args(["--exclusive", "-N1", "-n1", "--kill-on-bad-exit=1"])
        .arg(format!("--cpus-per-task={}", spec.cpus))
        .args(["--job-name", "nbeam-trial"])
        .arg(spec.exe)
        .arg("trial")
        .arg(dir)
        .args(["--clock", clock.as_str(), "--result", result])
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .status()
        .map_err(|e| format!("starting srun: {e} (is Slurm installed, and SLURM_CONF set?)"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("srun ended with {status}"))
    }
}

fn read_result(dir: &Path, name: &str) -> Result<Trial, String> {
    let path = dir.join(name);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| format!("the step left no {}: {e}", path.display()))?;
    toml::from_str::<StepResult>(&text)
        .map(|r| r.trial)
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// The step itself (`tuner trial DIR --result NAME`): the trial of
/// `DIR/scenario.toml` as a pipeline under `DIR`, its outcome written to
/// `DIR/NAME`.
pub fn run_step(dir: &Path, clock: ClockMode, result: &str) -> anyhow::Result<()> {
    use anyhow::Context;
    let scenario = Scenario::load(&dir.join(SCENARIO_FILE))?;
    let (trial, _) = trial::pipeline_trial(&scenario, dir, clock);
    let text = toml::to_string(&StepResult { trial }).context("serialising the trial's result")?;
    let tmp = dir.join(format!("{result}.part"));
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, dir.join(result))
        .with_context(|| format!("writing {}", dir.join(result).display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::{RunRecord, TrialTiming};

    #[test]
    fn a_result_reads_back_to_the_same_bits() {
        let record = RunRecord {
            settling_time: Some(0.1 + 0.2),
            x1_final: f64::NAN,
            x2_final: f64::NEG_INFINITY,
            u_l2: 1.0 / 3.0,
            uc_l2: 5e-324,
            uc_inf: 1e300,
            ey_l2: -0.0,
            ey_inf: std::f64::consts::PI,
            non_finite_replaced: 3,
            digest: "00ff00ff00ff00ff".into(),
            timing: Some(TrialTiming {
                loop_latency_p50_us: 22.5,
                loop_latency_p99_us: 75.25,
                tick_lateness_p99_us: 12.0,
                deadline_misses: 4,
                safe_command_periods: 0,
                cpu_s: 0.34,
            }),
        };
        for trial in [
            Trial::Ran(record.clone()),
            Trial::Failed("a \"quoted\" reason".into()),
            Trial::Interrupted,
        ] {
            let text = toml::to_string(&StepResult {
                trial: trial.clone(),
            })
            .expect("serialises");
            let back = toml::from_str::<StepResult>(&text).expect("parses").trial;
            match (&trial, &back) {
                (Trial::Ran(a), Trial::Ran(b)) => {
                    let bits = |r: &RunRecord| {
                        [
                            r.x1_final, r.x2_final, r.u_l2, r.uc_l2, r.uc_inf, r.ey_l2, r.ey_inf,
                        ]
                        .map(f64::to_bits)
                    };
                    assert_eq!(bits(a), bits(b), "{text}");
                    assert_eq!(
                        a.settling_time.map(f64::to_bits),
                        b.settling_time.map(f64::to_bits)
                    );
                    assert_eq!((&a.digest, a.timing), (&b.digest, b.timing));
                }
                _ => assert_eq!(trial, back, "{text}"),
            }
        }
    }
}
