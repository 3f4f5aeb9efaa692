//! The delay study's figure: the beam's |x1| against time, one line per
//! one-way delay, on a log scale down past the settling band.

use std::path::Path;

use anyhow::{anyhow, Context};
use plotters::prelude::*;

/// One line: its label and the (t, |x1|) of every logged period.
pub struct Trace {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// The trace of a run directory's log.
pub fn trace(label: String, run_dir: &Path) -> anyhow::Result<Trace> {
    let log = nbeam_report::export::read_mcap(&run_dir.join(nbeam_logger::mcap_log::FILE_NAME))
        .map_err(|e| anyhow!("{}: {e}", run_dir.display()))?;
    let points = log
        .truths
        .iter()
        .map(|t| (t.t, t.x[0].abs().max(1e-9)))
        .collect();
    Ok(Trace { label, points })
}

pub fn draw(path: &Path, traces: &[Trace], band: f64) -> anyhow::Result<()> {
    let t_end = traces
        .iter()
        .flat_map(|t| t.points.last().map(|p| p.0))
        .fold(1.0, f64::max);
    let root = BitMapBackend::new(path, (1100, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "|x1| against time, loop across two hosts, one-way delay on each crossing",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, (1e-7..10.0).log_scale())
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("|x1|")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(LineSeries::new(
            [(0.0, band), (t_end, band)],
            BLACK.mix(0.5),
        ))
        .map_err(|e| anyhow!("{e}"))?
        .label(format!("settling band {band}"))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.5)));
    for (i, t) in traces.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(
                t.points.iter().copied(),
                color.stroke_width(1),
            ))
            .map_err(|e| anyhow!("{e}"))?
            .label(t.label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
