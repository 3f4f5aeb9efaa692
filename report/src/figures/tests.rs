//! Every figure draws a PNG of the right size, from ordinary and from
//! degenerate data.

use super::*;
use crate::data::{Timing, Trajectory};

fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("nbeam-fig-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("figure written");
    assert!(
        bytes.len() > 10_000,
        "{} is only {} bytes",
        path.display(),
        bytes.len()
    );
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    (be(16), be(20))
}

/// A decaying oscillation like a stabilised beam, with noise-free truth.
fn synthetic() -> Trajectory {
    let mut tr = Trajectory::default();
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let x1 = (-3.0 * t).exp() * (5.0 * t).cos();
        tr.t.push(t);
        tr.x1.push(x1);
        tr.x2
            .push(-3.0 * x1 - 5.0 * (-3.0 * t).exp() * (5.0 * t).sin());
        tr.d.push(0.1 * t.sin());
        tr.y.push(x1 + 0.01 * ((k * 7919) % 13) as f64 / 13.0);
        tr.x1_hat.push(x1 * 1.01);
        tr.x2_hat.push(tr.x2[k] * 0.99);
        tr.k1_hat.push(97.4 - 77.4 * (-50.0 * t).exp());
        tr.u_c.push(40.0 * (-2.0 * t).exp() * (7.0 * t).sin());
        tr.u.push(tr.u_c[k].clamp(-30.0, 10.0));
        tr.d_hat.push(0.0);
        tr.s.push(0.0);
        tr.s2.push(12.0 * (-4.0 * t).exp() - 1e-3);
    }
    tr
}

fn info() -> FigureInfo {
    FigureInfo {
        label: "synthetic".to_string(),
        settling_band: 1e-2,
        settling_time: Some(1.5),
        sliding_band: 1e-2,
        prescribed_time_bound: Some(2.0),
        sliding_time: Some(1.2),
        saturation: Some((-30.0, 10.0)),
        k1_true: Some(97.4),
    }
}

#[test]
fn every_figure_writes_a_png_of_the_right_size() {
    let dir = scratch("all");
    let tr = synthetic();
    let info = info();
    type Draw = fn(&Trajectory, &FigureInfo, &Path) -> Result<(), ReportError>;
    let figures: [(&str, Draw); 6] = [
        ("states", plot_states),
        ("phase", plot_phase),
        ("control", plot_control),
        ("deflection", plot_deflection),
        ("sliding", plot_sliding),
        ("estimates", plot_estimates),
    ];
    for (name, draw) in figures {
        let path = dir.join(format!("{name}.png"));
        draw(&tr, &info, &path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(png_size(&path), SIZE, "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn timing_histograms_write_a_png_of_the_right_size() {
    let dir = scratch("timing");
    let timing = Timing {
        loop_latency_us: (0..2000).map(|k| 80.0 + (k % 97) as f64 * 3.0).collect(),
        tick_lateness_us: (0..2000).map(|k| (k % 50) as f64 * 20.0).collect(),
    };
    let path = dir.join("timing.png");
    plot_timing(&timing, &info(), ["plant: p50 90 µs", ""], &path).expect("draws");
    assert_eq!(png_size(&path), SIZE);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cost_history_writes_a_png_of_the_right_size() {
    let dir = scratch("cost");
    let generations: Vec<(u32, f64, f64)> = (0..40)
        .map(|g| {
            (
                g,
                1000.0 / (1.0 + f64::from(g)),
                5000.0 / (1.0 + 0.5 * f64::from(g)),
            )
        })
        .collect();
    for (name, data) in [("log", generations.clone()), ("flat", vec![(0, 1.0, 1.0)])] {
        let path = dir.join(format!("{name}.png"));
        plot_cost_history(&data, &path).expect("draws");
        assert_eq!(png_size(&path), SIZE, "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn figures_survive_empty_and_non_finite_data() {
    let dir = scratch("degenerate");
    let mut tr = Trajectory::default();
    let info = FigureInfo {
        settling_band: 1e-3,
        sliding_band: 1e-3,
        ..FigureInfo::default()
    };
    plot_states(&tr, &info, &dir.join("empty.png")).expect("empty");
    tr.t = vec![0.0, 1e-3];
    for v in [
        &mut tr.x1,
        &mut tr.x2,
        &mut tr.y,
        &mut tr.x1_hat,
        &mut tr.x2_hat,
        &mut tr.k1_hat,
        &mut tr.u_c,
        &mut tr.u,
        &mut tr.s2,
    ] {
        *v = vec![f64::NAN, 0.0];
    }
    plot_states(&tr, &info, &dir.join("nan.png")).expect("nan");
    plot_deflection(&tr, &info, &dir.join("nan-w.png")).expect("nan");
    plot_sliding(&tr, &info, &dir.join("nan-s.png")).expect("nan");
    let _ = std::fs::remove_dir_all(&dir);
}
