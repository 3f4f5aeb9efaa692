//! `supervisor`: run the paper's scenarios in-process and print their metrics.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use nbeam_shared::config::{ClockMode, RtProfile, DEFAULT_LIVE_LISTEN};
use nbeam_shared::{ConfigError, Scenario};
use nbeam_supervisor::node_dispatch;
use nbeam_supervisor::scenarios;
use nbeam_supervisor::{inproc, pipeline, spillover, summary, table2};

mod top;

/// Prescribed-time vibration control of a nanobeam: run the multi-process
/// pipeline, simulate in-process, compare with the paper.
#[derive(Parser)]
#[command(name = "supervisor", version)]
struct Cli {
    /// Without a subcommand: `run` of the embedded default scenario (7.3) in real time for 10 s.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario as the pipeline of four processes over shared memory.
    Run {
        /// Scenario TOML file (default: the embedded 7.3 adaptive scenario).
        config: Option<PathBuf>,
        /// Clock mode, overriding pipeline.mode.
        #[arg(long, value_enum)]
        mode: Option<ClockMode>,
        /// Simulated seconds, overriding timing.duration.
        #[arg(long)]
        duration: Option<f64>,
        /// Parent directory of the run directory.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
        /// Do not write the figures and index.html into the run directory.
        #[arg(long)]
        no_report: bool,
        /// Stream the run to Foxglove or PlotJuggler over a Foxglove
        /// WebSocket on ADDR (default 127.0.0.1:8765; docs/live.md says what
        /// an address beyond loopback exposes).
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_LIVE_LISTEN)]
        live: Option<String>,
        /// Apply the real-time profile to the loop processes (SCHED_FIFO
        /// 50/49/48, a 0 µs wake-up latency request, locked memory), where
        /// pipeline.rt_profile would not; a refused option is reported.
        #[arg(long, conflicts_with = "no_rt")]
        rt: bool,
        /// Leave the real-time profile off (its default, "auto", is on as root).
        #[arg(long)]
        no_rt: bool,
    },
    /// Check a scenario without running the loop: validate it, start only its
    /// plant (or actuator) and compare the sample types it offers with the ABI.
    Check {
        /// Scenario TOML file (default: the embedded 7.3 adaptive scenario).
        config: Option<PathBuf>,
        /// Parent directory of the check's run directory (the plant's log).
        #[arg(long, default_value = "runs")]
        out: PathBuf,
    },
    /// Regenerate a run directory's figures (RUN_DIR/figures/) and RUN_DIR/index.html.
    Report {
        /// A run directory, as `supervisor run` prints it.
        run_dir: PathBuf,
    },
    /// Export a run's run.mcap to other formats.
    Export {
        /// A run directory, as `supervisor run` prints it.
        run_dir: PathBuf,
        /// Write the per-topic CSVs and trajectory.csv, as the logger does.
        #[arg(long, required = true)]
        csv: bool,
        /// Output directory (default RUN_DIR/export).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// Print what is generated from the sample descriptions: the C header of
    /// the actuator library, the Python `ctypes` module, or the ABI tables.
    Abi {
        #[command(flatten)]
        what: AbiOutput,
    },
    /// Watch the pipelines running on this host: each process's state, CPU,
    /// rates and handling times, and the plant's loop, from their health
    /// reports.
    Top(top::TopArgs),
    /// Serve as a rig's agent: listen where FILE says, and run the plant of
    /// the runs that leaders send, one at a time (docs/hosts.md).
    Agent {
        /// The agent's own file (host, listen, roles, credentials).
        #[arg(long)]
        config: PathBuf,
    },
    /// Run one pipeline process (the supervisor starts these itself).
    #[command(hide = true)]
    Node(node_dispatch::NodeCommand),
    /// Run one scenario in-process (default: the embedded 7.3 adaptive scenario).
    Simulate {
        /// Scenario TOML file.
        config: Option<PathBuf>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        /// Also write the trajectory, one row per control period, to this CSV file.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// Also write trajectory.csv, scenario.toml, summary.json, the figures and index.html into DIR.
        #[arg(long, value_name = "DIR")]
        report: Option<PathBuf>,
    },
    /// Run the paper's four scenarios and print Table 2 beside the paper's numbers.
    Table2 {
        /// Print `{"rows": [...]}` instead of text.
        #[arg(long)]
        json: bool,
        /// Noise seeds of the noisy rows' Monte Carlo (mean, sd, 5 % and 95 %
        /// quantiles of every metric); default the scenario's
        /// `metrics.monte_carlo`, else 20.
        #[arg(long = "mc", visible_alias = "seeds", value_name = "N", value_parser = clap::value_parser!(u64).range(1..=10_000))]
        mc: Option<u64>,
    },
    /// The spillover study: the paper's one-mode designs of 7.1 and 7.2
    /// (the paper's and the tuned gains) acting on beams of several modes.
    Spillover {
        /// Numbers of modes to simulate, comma-separated, each 1 to 8.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3,5")]
        modes: Vec<usize>,
        /// Where the force acts, a fraction of the span (default 0.5, the paper's).
        #[arg(long, value_name = "X")]
        actuator_at: Option<f64>,
        /// Where the deflection is measured (default 0.5).
        #[arg(long, value_name = "X")]
        sensor_at: Option<f64>,
        /// What the plant reports as y (default the deflection at the sensor).
        #[arg(long, value_enum)]
        output: Option<OutputArg>,
        /// Print `{"rows": [...]}` instead of the markdown table.
        #[arg(long)]
        json: bool,
        /// Write, per case, the deflection over x and t and the modal
        /// energies of its run with the most modes into DIR.
        #[arg(long, value_name = "DIR")]
        figures: Option<PathBuf>,
    },
}

/// `plant.beam.output` on the command line.
#[derive(Clone, Copy, clap::ValueEnum)]
enum OutputArg {
    Deflection,
    Mode1,
}

/// Exactly one of the generated texts.
#[derive(clap::Args)]
#[group(required = true, multiple = false)]
struct AbiOutput {
    /// `nbeam_actuator.h` (checked in as actuator/include/nbeam_actuator.h).
    #[arg(long)]
    c_header: bool,
    /// `nbeam_abi.py` (checked in as examples/python_actuator/nbeam_abi.py).
    #[arg(long)]
    python: bool,
    /// The ABI tables of docs/pipeline.md.
    #[arg(long)]
    markdown: bool,
}

fn abi(what: &AbiOutput) {
    use nbeam_shared::abi;
    use nbeam_shared::samples::DESCRIPTIONS;
    let text = if what.c_header {
        abi::c::header()
    } else if what.python {
        abi::python::module()
    } else {
        abi::markdown::tables(&DESCRIPTIONS)
    };
    print!("{text}");
}

fn load(config: Option<&PathBuf>) -> Result<Scenario, ConfigError> {
    match config {
        Some(path) => Scenario::load(path),
        None => scenarios::DEFAULT.load(),
    }
}

fn simulate(
    config: Option<PathBuf>,
    json_out: bool,
    csv: Option<PathBuf>,
    report_dir: Option<PathBuf>,
) -> anyhow::Result<()> {
    use nbeam_logger::csv::RecordWriter;
    let scenario = load(config.as_ref())?;
    let mut paths = Vec::new();
    paths.extend(csv);
    if let Some(dir) = &report_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        paths.push(dir.join("trajectory.csv"));
    }
    let mut writers = Vec::new();
    for path in &paths {
        writers.push(
            RecordWriter::create(path)
                .with_context(|| format!("creating trajectory file {}", path.display()))?,
        );
    }
    let mut io_error = None;
    let outcome = inproc::run_with(&scenario, |r| {
        for (i, w) in writers.iter_mut().enumerate() {
            if io_error.is_none() {
                io_error = w.write(r).err().map(|e| (i, e));
            }
        }
    })
    .context("building the closed loop")?;
    if let Some((i, e)) = io_error {
        return Err(e).with_context(|| format!("writing trajectory file {}", paths[i].display()));
    }
    for (w, path) in writers.into_iter().zip(&paths) {
        w.finish()
            .with_context(|| format!("writing trajectory file {}", path.display()))?;
    }
    let json = summary::run_json(&scenario, "inproc", &outcome);
    if json_out {
        println!("{json}");
    } else {
        print!("{}", summary::run_text(&scenario, "inproc", &outcome));
    }
    if let Some(dir) = report_dir {
        let write = |name: &str, text: String| {
            let path = dir.join(name);
            std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
        };
        write("scenario.toml", scenario.to_toml_string())?;
        write("summary.json", serde_json::to_string_pretty(&json)?)?;
        let r = nbeam_report::generate(&dir)?;
        if !json_out {
            println!("  report {}", r.index.display());
        }
    }
    Ok(())
}

fn report(run_dir: &std::path::Path) -> anyhow::Result<()> {
    let r = nbeam_report::generate(run_dir)?;
    for n in &r.notes {
        eprintln!("supervisor: note: {n}");
    }
    for f in &r.figures {
        println!(
            "{}",
            run_dir
                .join(nbeam_report::FIGURES_DIR)
                .join(&f.file)
                .display()
        );
    }
    println!("{}", r.index.display());
    Ok(())
}

fn export(run_dir: &std::path::Path, out: Option<&std::path::Path>) -> anyhow::Result<()> {
    let e = nbeam_report::export::export_csv(run_dir, out)?;
    if let Some(why) = &e.truncated {
        eprintln!(
            "supervisor: note: {}: {why}",
            run_dir.join("run.mcap").display()
        );
    }
    for (path, rows) in &e.files {
        println!("{} ({rows} rows)", path.display());
    }
    Ok(())
}

fn table2(json_out: bool, seeds: Option<u64>) -> anyhow::Result<()> {
    let rows = table2::compute(seeds)?;
    if json_out {
        println!("{}", table2::json(&rows));
    } else {
        print!("{}", table2::text(&rows));
    }
    Ok(())
}

fn spillover_study(
    modes: &[usize],
    placement: spillover::Placement,
    json_out: bool,
    figures: Option<PathBuf>,
) -> anyhow::Result<()> {
    let results = spillover::study(modes, placement, 10)?;
    if let Some(dir) = &figures {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let most = modes.iter().copied().max().unwrap_or(1);
        for (row, series) in results.iter().filter(|(r, _)| r.modes == most) {
            let slug: String = row
                .case
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '.' {
                        c
                    } else {
                        '-'
                    }
                })
                .collect();
            let deflection = dir.join(format!("{slug}-deflection-{most}-modes.png"));
            let energy = dir.join(format!("{slug}-energy-{most}-modes.png"));
            nbeam_report::figures::plot_modal_deflection(
                &series.t,
                &series.q,
                most,
                &row.case,
                &deflection,
            )?;
            nbeam_report::figures::plot_modal_energy(
                &series.t,
                &series.energy,
                most,
                &row.case,
                &energy,
            )?;
            eprintln!("wrote {} and {}", deflection.display(), energy.display());
        }
    }
    let rows: Vec<spillover::Row> = results.into_iter().map(|(r, _)| r).collect();
    if json_out {
        println!("{}", serde_json::json!({ "rows": rows }));
    } else {
        print!("{}", spillover::markdown(&rows));
    }
    Ok(())
}

/// What `supervisor run` was told besides the scenario.
struct RunFlags {
    mode: Option<ClockMode>,
    duration: Option<f64>,
    out: PathBuf,
    json: bool,
    report: bool,
    live: Option<String>,
    rt_profile: Option<RtProfile>,
}

fn run(config: Option<PathBuf>, flags: RunFlags) -> anyhow::Result<nbeam_shared::exit::Exit> {
    use std::io::IsTerminal;
    let RunFlags {
        mode,
        duration,
        out,
        json: json_out,
        report,
        live,
        rt_profile,
    } = flags;
    let mut scenario = load(config.as_ref())?;
    if let Some(p) = rt_profile {
        scenario.pipeline.rt_profile = p;
    }
    let options = pipeline::RunOptions {
        mode,
        duration,
        out,
        progress: !json_out && std::io::stderr().is_terminal(),
        live,
    };
    let outcome = pipeline::run(&scenario, &options)?;
    if json_out {
        println!("{}", outcome.summary.to_json()?);
    } else {
        print!("{}", nbeam_report::summary::text(&outcome.summary));
    }
    if let (true, Some(dir)) = (report, outcome.summary.run_dir.as_deref()) {
        // The run is recorded whether or not its figures can be drawn, so a
        // failed report is a warning, not the run's exit status.
        match nbeam_report::generate(std::path::Path::new(dir)) {
            Ok(r) if !json_out => println!("  report {}", r.index.display()),
            Ok(_) => {}
            Err(e) => eprintln!(
                "supervisor: warning: no report: {e}; retry with `supervisor report {dir}`"
            ),
        }
    }
    Ok(outcome.exit_code())
}

fn check(config: Option<PathBuf>, out: PathBuf) -> anyhow::Result<()> {
    let scenario = load(config.as_ref())?;
    let options = pipeline::RunOptions {
        mode: None,
        duration: None,
        live: None,
        out,
        progress: false,
    };
    for line in pipeline::check(&scenario, &options)? {
        println!("ok  {line}");
    }
    Ok(())
}

fn main() -> ExitCode {
    // A pipeline process, or a remote role's place (`remote <role>`).
    if let Some(code) = node_dispatch::dispatch_from_env() {
        return code;
    }
    let cli = Cli::parse();
    let command = cli.command.unwrap_or(Command::Run {
        config: None,
        mode: None,
        duration: None,
        out: PathBuf::from("runs"),
        json: false,
        no_report: false,
        live: None,
        rt: false,
        no_rt: false,
    });
    let result = match command {
        Command::Node(node) => return node.run(),
        Command::Run {
            config,
            mode,
            duration,
            out,
            json,
            no_report,
            live,
            rt,
            no_rt,
        } => match run(
            config,
            RunFlags {
                mode,
                duration,
                out,
                json,
                report: !no_report,
                live,
                rt_profile: match (rt, no_rt) {
                    (true, _) => Some(RtProfile::On),
                    (_, true) => Some(RtProfile::Off),
                    _ => None,
                },
            },
        ) {
            Ok(code) => return code.into(),
            Err(e) => Err(e),
        },
        Command::Simulate {
            config,
            json,
            csv,
            report,
        } => simulate(config, json, csv, report),
        Command::Check { config, out } => check(config, out),
        Command::Report { run_dir } => report(&run_dir),
        Command::Export { run_dir, out, .. } => export(&run_dir, out.as_deref()),
        Command::Table2 { json, mc } => table2(json, mc),
        Command::Spillover {
            modes,
            actuator_at,
            sensor_at,
            output,
            json,
            figures,
        } => {
            let output = output.map(|o| match o {
                OutputArg::Deflection => nbeam_shared::config::BeamOutput::Deflection,
                OutputArg::Mode1 => nbeam_shared::config::BeamOutput::Mode1,
            });
            let placement = spillover::Placement {
                actuator_at,
                sensor_at,
                output,
            };
            spillover_study(&modes, placement, json, figures)
        }
        Command::Top(args) => top::run(&args),
        Command::Agent { config } => {
            nbeam_supervisor::remote::agent_config::AgentConfig::load(&config)
                .map_err(anyhow::Error::from)
                .and_then(|c| nbeam_supervisor::remote::agent::serve(&c))
        }
        Command::Abi { what } => {
            abi(&what);
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("supervisor: {err:#}");
            pipeline::exit_status(&err).into()
        }
    }
}
