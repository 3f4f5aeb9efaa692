//! `supervisor top [PREFIX]`: every pipeline on this host, live. It finds
//! the pipelines by their health services (`<prefix>/health/<role>`, one
//! `nbeam::Health` a second from each process), reads each run's mode from
//! `<prefix>/run_info`, and shows each process's state, CPU share, rates and
//! handling times and the plant's loop figures. It only subscribes, to
//! services with safe overflow, so it never slows a pipeline.
//!
//! `discover` finds the services, `feed` reads them, `snapshot` and `table`
//! turn what was read into the JSON and the screen's text (pure), `tui`
//! draws the live screen.

mod discover;
mod feed;
mod snapshot;
mod table;
mod tui;

use std::time::{Duration, Instant};

use nbeam_shared::ipc;

use feed::Feeds;

/// How long `--once` waits for the reports of the processes it found.
const ONCE_WAIT: Duration = Duration::from_millis(2500);
const ONCE_POLL: Duration = Duration::from_millis(50);

/// `supervisor top`'s command line.
#[derive(Debug, Clone, clap::Args)]
pub struct TopArgs {
    /// Only the pipelines whose service prefix starts with this
    /// (`nbeam/<scenario>/...`); all of them without it.
    pub prefix: Option<String>,
    /// Print one snapshot and exit, instead of the live screen.
    #[arg(long)]
    pub once: bool,
    /// With --once: print the snapshot as one JSON object.
    #[arg(long, requires = "once")]
    pub json: bool,
}

/// Run `supervisor top`.
pub fn run(args: &TopArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let mut feeds = Feeds::new(args.prefix.clone())?;
    if args.once {
        return once(&mut feeds, args.json);
    }
    tui::run(&mut feeds)
}

/// One snapshot, once every process found has reported (or after
/// [`ONCE_WAIT`]).
fn once(feeds: &mut Feeds, json: bool) -> anyhow::Result<()> {
    feeds.discover()?;
    let deadline = Instant::now() + ONCE_WAIT;
    if !feeds.is_empty() {
        loop {
            feeds.poll();
            if feeds.settled() || Instant::now() >= deadline {
                break;
            }
            std::thread::sleep(ONCE_POLL);
        }
    }
    let now = nbeam_shared::clock::monotonic_ns();
    let shot = snapshot::snapshot(&feeds.observed(), now);
    if json {
        println!("{}", snapshot::to_json(&shot));
    } else {
        print!("{}", text(&table::rows(&shot)));
    }
    Ok(())
}

/// The table as plain text, for `--once` without `--json`.
fn text(pipelines: &[table::PipelineRows]) -> String {
    if pipelines.is_empty() {
        return "no pipeline found\n".to_string();
    }
    let mut out = String::new();
    for p in pipelines {
        out.push_str(&p.title);
        out.push('\n');
        let line = |cells: &[&str]| {
            format!(
                "  {:<11}{:<9}{:>6}{:>11}{:>14}{:>14}{:>9}\n",
                cells[0], cells[1], cells[2], cells[3], cells[4], cells[5], cells[6]
            )
        };
        out.push_str(&line(&table::HEADER));
        for r in &p.rows {
            let cells: Vec<&str> = r.iter().map(String::as_str).collect();
            out.push_str(&line(&cells));
        }
        out.push_str("  ");
        out.push_str(&p.plant);
        out.push('\n');
    }
    out
}
