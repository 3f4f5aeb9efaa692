//! `tuner`: particle swarm optimisation of a scenario's gains.

mod interrupt;
mod progress;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::{CommandFactory, Parser, Subcommand};

use nbeam_shared::config::ClockMode;
use nbeam_shared::exit::Exit;
use nbeam_tuner::output::{self, HistoryWriter, OutputError, RunInfo};
use nbeam_tuner::resume::Resumed;
use nbeam_tuner::tune::{Event, Launcher, Options, Report, TrialMode, TrialRow};
use nbeam_tuner::{LoadError, Plan, TuningFile};

use progress::Progress;

/// Tune a scenario's observer and controller gains by particle swarm
/// optimisation, with the stabilisation time as the cost.
#[derive(Parser)]
#[command(name = "tuner", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    hidden: Option<Hidden>,
    /// Scenario file with a [tuning] section (default: the embedded
    /// configs/tune-7.1-tsmc.toml).
    config: Option<PathBuf>,
    /// Swarm size, overriding tuning.particles.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    particles: Option<u32>,
    /// Generations (the initial swarm included), overriding tuning.generations.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    generations: Option<u32>,
    /// Seed of the swarm, overriding tuning.seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Where trials run: in this process, or each as a whole lockstep pipeline.
    #[arg(long, value_enum, default_value_t = Mode::Inproc)]
    mode: Mode,
    /// The pipeline trials' clock: lockstep (bit-identical to in-process
    /// trials) or real time (each trial its full duration, with its loop
    /// latency, lateness and misses in history.csv).
    #[arg(long, value_enum, default_value_t = Clock::Lockstep)]
    clock: Clock,
    /// Who starts pipeline trials: this process, or Slurm, each trial a job
    /// step (`srun --exclusive -N1 -n1`) of the allocation the tuner runs in.
    #[arg(long, value_enum, default_value_t = LauncherArg::Local)]
    launcher: LauncherArg,
    /// Slurm: how many times a failed step is run again before its trial is
    /// costed as failed.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(0..=100))]
    retries: u32,
    /// Slurm: CPUs per trial step (a pipeline is four processes; give
    /// real-time trials all the CPUs of a machine).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4096))]
    cpus_per_trial: u32,
    /// Trials at once: threads for inproc (default: every core), pipelines
    /// for pipeline (default: 1; real-time trials at once share the cores
    /// and disturb each other's timing).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// Parent of the tuning directory.
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// Continue the interrupted campaign in RUN_DIR (its tuning directory),
    /// taking every trial its history.csv finished from there: run it with
    /// the tuning file and options that started it.
    #[arg(long, value_name = "RUN_DIR")]
    resume: Option<PathBuf>,
    /// Keep the run directory of every pipeline trial (failed ones are always kept).
    #[arg(long)]
    keep_trials: bool,
}

#[derive(Subcommand)]
enum Hidden {
    /// Run one pipeline process (pipeline trials start these).
    #[command(hide = true)]
    Node(nbeam_supervisor::node_dispatch::NodeCommand),
    /// Run one trial of DIR/scenario.toml (a Slurm step of `--launcher slurm`).
    #[command(hide = true)]
    Trial {
        dir: PathBuf,
        #[arg(long, value_enum)]
        clock: Clock,
        /// The result file's name in DIR.
        #[arg(long)]
        result: String,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Mode {
    Inproc,
    Pipeline,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LauncherArg {
    Local,
    Slurm,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Clock {
    Lockstep,
    Realtime,
}

impl From<Clock> for ClockMode {
    fn from(c: Clock) -> ClockMode {
        match c {
            Clock::Lockstep => ClockMode::Lockstep,
            Clock::Realtime => ClockMode::Realtime,
        }
    }
}

fn load(cli: &Cli) -> Result<TuningFile, LoadError> {
    let mut file = match &cli.config {
        Some(path) => TuningFile::load(path)?,
        None => TuningFile::from_toml_str(
            nbeam_tuner::EXAMPLE,
            &format!("embedded {}", nbeam_tuner::EXAMPLE_FILE),
        )?,
    };
    if let Some(n) = cli.particles {
        file.tuning.particles = n;
    }
    if let Some(n) = cli.generations {
        file.tuning.generations = n;
    }
    if let Some(n) = cli.seed {
        file.tuning.seed = n;
    }
    Ok(file)
}

fn run(cli: Cli) -> anyhow::Result<Exit> {
    let file = load(&cli)?;
    let plan = file.plan()?;
    let mode = trial_mode(&cli);
    prepare_trials(&cli)?;
    interrupt::install().context("installing the SIGINT/SIGTERM handler")?;
    let (dir, resumed) = match &cli.resume {
        None => (tuning_dir(&cli, &file)?, None),
        Some(dir) => (dir.clone(), Some(resume_from(dir, &plan, mode.timed())?)),
    };
    let mut written = Written::create(&dir, &plan, output::Extra::of(&mode))?;
    let show = !cli.json && std::io::stderr().is_terminal();
    let mut progress = Progress::new(show, plan.settings.generations);
    progress.note(&format!("{}: {plan}", file.origin));
    let options = Options {
        mode: mode.clone(),
        dir: dir.clone(),
        keep_trials: cli.keep_trials,
        stop: Some(&interrupt::STOP),
        resume: resumed.as_ref(),
    };
    let report = nbeam_tuner::tune(&file, &plan, &options, &mut |event| match event {
        Event::Baseline(row) => progress.baseline(row),
        Event::Generation {
            index,
            rows,
            best,
            improved,
            trials,
            elapsed_s,
        } => {
            written.generation(&file, &plan, rows, improved.then_some(best));
            let on_bounds = output::on_bounds_of(&plan, best);
            let done = progress::Generation {
                index,
                rows,
                best,
                on_bounds: &on_bounds,
                trials,
                cases: plan.cases.len(),
                elapsed_s,
            };
            progress.generation(&done, interrupt::requested());
        }
    })?;
    progress.finish();
    written.check()?;
    if let Some(best) = &report.best {
        written.best(&file, &plan, best)?;
    }
    let summary = write_results(&file, &plan, &report, &mode, &dir)?;
    print_summary(&cli, &summary, &report);
    Ok(if report.interrupted() || interrupt::requested() {
        Exit::Interrupted
    } else {
        Exit::Success
    })
}

fn trial_mode(cli: &Cli) -> TrialMode {
    let clock = ClockMode::from(cli.clock);
    match cli.mode {
        Mode::Inproc => TrialMode::Inproc,
        Mode::Pipeline => TrialMode::Pipeline {
            jobs: cli.jobs.map_or(1, usize::from),
            clock,
            launcher: match cli.launcher {
                LauncherArg::Local => Launcher::Local,
                LauncherArg::Slurm => Launcher::Slurm {
                    exe: std::env::current_exe().unwrap_or_else(|_| PathBuf::from("tuner")),
                    retries: cli.retries,
                    cpus: cli.cpus_per_trial,
                },
            },
        },
    }
}

/// The thread pool of in-process trials, or iceoryx2 for pipeline trials.
fn prepare_trials(cli: &Cli) -> anyhow::Result<()> {
    if cli.launcher == LauncherArg::Slurm && std::env::var_os("SLURM_JOB_ID").is_none() {
        eprintln!(
            "tuner: warning: not inside a Slurm allocation, so every trial becomes a job of its own \
             and waits for the scheduler; start the tuner under salloc or sbatch"
        );
    }
    match (cli.mode, cli.jobs) {
        (Mode::Inproc, Some(j)) => rayon::ThreadPoolBuilder::new()
            .num_threads(usize::from(j))
            .build_global()
            .context("setting up the trial threads (--jobs)")?,
        (Mode::Inproc, None) => {}
        (Mode::Pipeline, _) => {
            // The pipeline library's watcher takes SIGINT through iceoryx2, whose
            // handler is installed on first use and replaces any other; using it
            // now lets ours be installed after it, and chain to it.
            nbeam_shared::ipc::quiet_logging();
            let n = nbeam_shared::ipc::node("tuner").context("creating an iceoryx2 node")?;
            let _ = n.wait(Duration::ZERO);
        }
    }
    Ok(())
}

/// The finished trials of the campaign in `dir`: those of its
/// `history.csv` and of any `history.before-resume.csv` an earlier resume
/// left, all of them saved first to `history.before-resume.csv`; the
/// campaign then writes a whole new `history.csv`, the resumed rows in
/// their places.
fn resume_from(dir: &Path, plan: &Plan, timed: bool) -> anyhow::Result<Resumed> {
    let aside = dir.join("history.before-resume.csv");
    let resumed = Resumed::load(&[aside.clone(), dir.join("history.csv")], plan, timed)?;
    resumed
        .save(&aside)
        .with_context(|| format!("writing {}", aside.display()))?;
    Ok(resumed)
}

fn tuning_dir(cli: &Cli, file: &TuningFile) -> anyhow::Result<PathBuf> {
    nbeam_supervisor::pipeline::run_dir::create(&cli.out, &format!("tune-{}", file.scenario.name))
        .with_context(|| {
            format!(
                "creating the tuning directory under {} (--out)",
                cli.out.display()
            )
        })
}

/// `history.csv` and `best.toml`, written as each generation ends.
struct Written {
    history: HistoryWriter,
    best_path: PathBuf,
    /// The first failure to write; the tuning stops after it.
    error: Option<anyhow::Error>,
}

impl Written {
    fn create(dir: &Path, plan: &Plan, extra: output::Extra) -> Result<Written, OutputError> {
        Ok(Written {
            history: HistoryWriter::create(&dir.join("history.csv"), plan, extra)?,
            best_path: dir.join("best.toml"),
            error: None,
        })
    }

    /// Append a generation's rows, and its best if it improved.
    fn generation(
        &mut self,
        file: &TuningFile,
        plan: &Plan,
        rows: &[TrialRow],
        improved: Option<&TrialRow>,
    ) {
        if self.error.is_some() {
            return;
        }
        let written = self.history.append(rows).and_then(|()| match improved {
            Some(best) => self.best(file, plan, best),
            None => Ok(()),
        });
        if let Err(e) = written {
            self.error = Some(e.into());
            interrupt::STOP.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    }

    fn best(&self, file: &TuningFile, plan: &Plan, best: &TrialRow) -> Result<(), OutputError> {
        let text = output::best_toml(file, plan, best)?;
        output::write_atomic(&self.best_path, &text)
    }

    /// The failure that stopped the tuning, if one did.
    fn check(&mut self) -> anyhow::Result<()> {
        self.error.take().map_or(Ok(()), Err)
    }
}

/// `summary.json` and the cost figure; the summary.
fn write_results(
    file: &TuningFile,
    plan: &Plan,
    report: &Report,
    mode: &TrialMode,
    dir: &Path,
) -> anyhow::Result<serde_json::Value> {
    // Left only when no trial needed keeping.
    let _ = std::fs::remove_dir(dir.join("trials"));
    let info = RunInfo {
        mode,
        threads: rayon::current_num_threads(),
        out_dir: dir,
    };
    let summary = output::summary(file, plan, report, &info);
    let text = serde_json::to_string_pretty(&summary).context("serialising the summary")?;
    let summary_path = dir.join("summary.json");
    std::fs::write(&summary_path, text)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    draw_cost_figure(report, &dir.join("cost.png"));
    Ok(summary)
}

/// The figure is a view of history.csv, so failing to draw it is a
/// warning: the tuning's results are already written.
fn draw_cost_figure(report: &Report, path: &Path) {
    let per_generation = output::cost_per_generation(report);
    if per_generation.is_empty() {
        return;
    }
    if let Err(e) = nbeam_report::plot_cost_history(&per_generation, path) {
        eprintln!("tuner: warning: no cost figure: {e}");
    }
}

fn print_summary(cli: &Cli, summary: &serde_json::Value, report: &Report) {
    if cli.json {
        println!("{summary}");
    } else {
        print!("{}", output::summary_text(summary));
        if report.best.is_none() {
            println!("  no generation completed, so there is no best.toml");
        }
    }
}

fn main() -> ExitCode {
    // A pipeline process, or a remote role's place (`remote <role>`).
    if let Some(code) = nbeam_supervisor::node_dispatch::dispatch_from_env() {
        return code;
    }
    let cli = Cli::parse();
    if cli.clock == Clock::Realtime && cli.mode == Mode::Inproc {
        Cli::command()
            .error(
                clap::error::ErrorKind::ArgumentConflict,
                "--clock realtime runs each trial as a real-time pipeline: add --mode pipeline",
            )
            .exit();
    }
    match &cli.hidden {
        // Pipeline trials start the roles as `<this executable> node <role>`,
        // so the roles are the same code as the tuner's own trials.
        Some(Hidden::Node(node)) => return node.run(),
        Some(Hidden::Trial { dir, clock, result }) => {
            return match nbeam_tuner::slurm::run_step(dir, ClockMode::from(*clock), result) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("tuner trial {}: {e:#}", dir.display());
                    Exit::Failure.into()
                }
            };
        }
        None => {}
    }
    if cli.launcher == LauncherArg::Slurm && cli.mode == Mode::Inproc {
        Cli::command()
            .error(
                clap::error::ErrorKind::ArgumentConflict,
                "--launcher slurm starts pipeline trials as job steps: add --mode pipeline",
            )
            .exit();
    }
    match run(cli) {
        Ok(exit) => exit.into(),
        Err(err) => {
            eprintln!("tuner: {err:#}");
            Exit::for_failure::<LoadError>(&err).into()
        }
    }
}
