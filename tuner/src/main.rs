//! `tuner`: particle swarm optimisation of a scenario's gains.

mod interrupt;

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use nbeam_supervisor::node_dispatch::{run_role, NodeRole};
use nbeam_tuner::output::{self, HistoryWriter, RunInfo};
use nbeam_tuner::tune::{Event, Options, TrialMode};
use nbeam_tuner::{LoadError, TuningFile};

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
    /// Trials at once: threads for inproc (default: every core), pipelines
    /// for pipeline (default: 1).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// Parent of the tuning directory.
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// Keep the run directory of every pipeline trial (failed ones are always kept).
    #[arg(long)]
    keep_trials: bool,
}

#[derive(Subcommand)]
enum Hidden {
    /// Run one pipeline process (pipeline trials start these).
    #[command(hide = true)]
    Node {
        #[arg(value_enum)]
        role: NodeRole,
        #[command(flatten)]
        args: nbeam_shared::node::NodeArgs,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Mode {
    Inproc,
    Pipeline,
}

const EXIT_CONFIG: u8 = 2;
const EXIT_INTERRUPTED: u8 = 130;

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

fn progress_bar(generations: u32) -> ProgressBar {
    let bar = ProgressBar::new(u64::from(generations));
    bar.set_style(
        ProgressStyle::with_template("{bar:30} generation {pos}/{len}  {msg}  [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

fn run(cli: Cli) -> anyhow::Result<u8> {
    let file = load(&cli)?;
    let plan = file.plan()?;
    let mode = match cli.mode {
        Mode::Inproc => TrialMode::Inproc,
        Mode::Pipeline => TrialMode::Pipeline {
            jobs: cli.jobs.map_or(1, usize::from),
        },
    };
    if let (Mode::Inproc, Some(j)) = (cli.mode, cli.jobs) {
        rayon::ThreadPoolBuilder::new()
            .num_threads(usize::from(j))
            .build_global()
            .context("setting up the trial threads (--jobs)")?;
    }
    if cli.mode == Mode::Pipeline {
        // The pipeline library's watcher takes SIGINT through iceoryx2, whose
        // handler is installed on first use and replaces any other; using it
        // now lets ours be installed after it, and chain to it.
        nbeam_shared::ipc::quiet_logging();
        let n = nbeam_shared::ipc::node("tuner").context("creating an iceoryx2 node")?;
        let _ = n.wait(Duration::ZERO);
    }
    interrupt::install().context("installing the SIGINT/SIGTERM handler")?;

    let dir = nbeam_supervisor::pipeline::run_dir::create(
        &cli.out,
        &format!("tune-{}", file.scenario.name),
    )
    .with_context(|| {
        format!(
            "creating the tuning directory under {} (--out)",
            cli.out.display()
        )
    })?;
    let history_path = dir.join("history.csv");
    let best_path = dir.join("best.toml");
    let mut history = HistoryWriter::create(&history_path, &plan.space)?;

    let show = !cli.json && std::io::stderr().is_terminal();
    let bar = show.then(|| progress_bar(plan.settings.generations));
    if let Some(bar) = &bar {
        bar.println(format!("{}: {plan}", file.origin));
    }
    let options = Options {
        mode: mode.clone(),
        dir: dir.clone(),
        keep_trials: cli.keep_trials,
        stop: Some(&interrupt::STOP),
    };
    let mut write_error: Option<anyhow::Error> = None;
    let mut stop_noted = false;
    let report = nbeam_tuner::tune(&file, &plan, &options, &mut |event| match event {
        Event::Baseline(row) => {
            if let Some(bar) = &bar {
                bar.println(format!(
                    "scenario's own gains: cost {:.4} ({})",
                    row.evaluation.cost,
                    row.evaluation.status.as_str()
                ));
            }
        }
        Event::Generation {
            index,
            rows,
            best,
            improved,
            trials,
            elapsed_s,
        } => {
            if write_error.is_none() {
                let written = history
                    .append(rows)
                    .map_err(anyhow::Error::from)
                    .and_then(|()| {
                        if improved {
                            let text = output::best_toml(&file, &plan, best)?;
                            output::write_atomic(&best_path, &text)?;
                        }
                        Ok(())
                    });
                if let Err(e) = written {
                    write_error = Some(e);
                    interrupt::STOP.store(true, std::sync::atomic::Ordering::SeqCst);
                }
            }
            if let Some(bar) = &bar {
                let mean =
                    rows.iter().map(|r| r.evaluation.cost).sum::<f64>() / rows.len().max(1) as f64;
                bar.set_position(u64::from(index) + 1);
                bar.set_message(format!(
                    "best {:.4}  mean {:.4}  {:.1} trials/s",
                    best.evaluation.cost,
                    mean,
                    trials as f64 / elapsed_s.max(1e-9)
                ));
                if interrupt::requested() && !stop_noted {
                    stop_noted = true;
                    bar.println("stopping after this generation (Ctrl-C again to abandon it)");
                }
            }
        }
    })?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    if let Some(e) = write_error {
        return Err(e);
    }
    if let Some(best) = &report.best {
        let text = output::best_toml(&file, &plan, best)?;
        output::write_atomic(&best_path, &text)?;
    }
    // Left only when no trial needed keeping.
    let _ = std::fs::remove_dir(dir.join("trials"));
    let threads = rayon::current_num_threads();
    let summary = output::summary(
        &file,
        &plan,
        &report,
        &RunInfo {
            mode: &mode,
            threads,
            out_dir: &dir,
        },
    );
    let text = serde_json::to_string_pretty(&summary).context("serialising the summary")?;
    let summary_path = dir.join("summary.json");
    std::fs::write(&summary_path, text)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    // The figure is a view of history.csv, so failing to draw it is a
    // warning: the tuning's results are already written.
    let cost_figure = dir.join("cost.png");
    let per_generation = output::cost_per_generation(&report);
    if !per_generation.is_empty() {
        if let Err(e) = nbeam_supervisor::report::plot_cost_history(&per_generation, &cost_figure) {
            eprintln!("tuner: warning: no cost figure: {e}");
        }
    }
    if cli.json {
        println!("{summary}");
    } else {
        print!("{}", output::summary_text(&summary));
        if report.best.is_none() {
            println!("  no generation completed, so there is no best.toml");
        }
    }
    Ok(if report.interrupted() || interrupt::requested() {
        EXIT_INTERRUPTED
    } else {
        0
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(Hidden::Node { role, args }) = &cli.hidden {
        // Pipeline trials start the roles as `<this executable> node <role>`,
        // so the roles are the same code as the tuner's own trials.
        return run_role(*role, args);
    }
    match run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(err) => {
            eprintln!("tuner: {err:#}");
            if err.downcast_ref::<LoadError>().is_some() {
                ExitCode::from(EXIT_CONFIG)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
