//! The run report as a reader sees it: `supervisor simulate --report`'s
//! index.html opened in headless Chromium, driven over the DevTools protocol
//! by tests/browser/report_in_chromium.py. Every figure must decode, the
//! page must log no console message, exception or failed load, and a
//! full-page screenshot lands beside the report as screenshot.png.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{supervisor_ok, Scratch};

/// Scenarios whose reports are opened: the TSMC and SMC baselines, and the
/// adaptive one, whose EKF adds the estimates figure.
const SCENARIOS: [&str; 3] = ["paper-7.1-tsmc", "paper-7.4-smc", "paper-7.3-adaptive"];

/// Fewer bytes than this cannot be a screenshot of a page of figures: a
/// blank page of the same size compresses to a few kB.
const MIN_SCREENSHOT_BYTES: usize = 20_000;

/// `chromium` on PATH; the test fails rather than skips without it, so a
/// machine without a browser never reports the page as checked.
fn chromium() -> PathBuf {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .map(|dir| dir.join("chromium"))
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!("headless Chromium is needed: apt-get install chromium (no `chromium` on PATH)")
        })
}

/// The tests' Python with `websockets` (the checkout's `.venv`).
fn python() -> String {
    nbeam_testkit::python::interpreter(&common::workspace()).unwrap_or_else(|| {
        panic!("Python 3 is needed to drive Chromium: apt-get install python3-venv")
    })
}

/// `supervisor simulate configs/<scenario>.toml --report <root>/<scenario>`.
fn report(root: &Path, scenario: &str) -> PathBuf {
    let dir = root.join(scenario);
    let config = common::workspace().join(format!("configs/{scenario}.toml"));
    supervisor_ok(&[
        "simulate",
        config.to_str().expect("utf-8 path"),
        "--report",
        dir.to_str().expect("utf-8 temp path"),
    ]);
    dir
}

/// The driver's verdict on `reports`, in one Chromium.
fn open_in_chromium(chromium: &Path, reports: &[&Path]) -> Output {
    let driver = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/report_in_chromium.py");
    Command::new(python())
        .arg(driver)
        .arg("--chromium")
        .arg(chromium)
        .args(reports)
        .output()
        .expect("the Python driver starts")
}

fn text(out: &Output) -> String {
    format!(
        "exit {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// The driver's `ok <dir>: ...` or `FAIL <dir>: ...` lines about `dir`.
fn lines_about<'a>(stdout: &'a str, verdict: &str, dir: &Path) -> Vec<&'a str> {
    let prefix = format!("{verdict} {}: ", dir.display());
    stdout
        .lines()
        .filter_map(|l| l.strip_prefix(prefix.as_str()))
        .collect()
}

fn figure_files(dir: &Path) -> usize {
    std::fs::read_dir(dir.join(nbeam_report::FIGURES_DIR))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png"))
        })
        .count()
}

/// Width and height from a PNG's IHDR chunk; `None` when `bytes` is no PNG.
fn png_dimensions(bytes: &[u8]) -> Option<(u32, u32)> {
    let signature = b"\x89PNG\r\n\x1a\n";
    if bytes.len() < 24 || &bytes[..8] != signature || &bytes[12..16] != b"IHDR" {
        return None;
    }
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    Some((be(&bytes[16..20]), be(&bytes[20..24])))
}

/// The screenshot beside the report: a PNG at least as wide as a figure is
/// drawn (1200 px) and taller than one figure per figure file, so it is the
/// whole page and not the window.
fn assert_screenshot(dir: &Path, figures: usize) {
    let path = dir.join("screenshot.png");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (w, h) =
        png_dimensions(&bytes).unwrap_or_else(|| panic!("{} is not a PNG", path.display()));
    assert!(
        bytes.len() >= MIN_SCREENSHOT_BYTES,
        "{}: only {} bytes",
        path.display(),
        bytes.len()
    );
    let figure_px = u32::try_from(figures).expect("a few figures") * 800;
    assert!(
        w >= 1200 && h > figure_px,
        "{}: {w}x{h}, not a full page of {figures} figures of 1200x800",
        path.display()
    );
}

/// Protects: every figure of each scenario's report decodes in a real
/// browser, one image per figure file, with nothing on the console and no
/// failed load; and a full-page screenshot of it is kept.
#[test]
fn every_figure_of_each_report_shows_in_chromium_without_errors() {
    let chromium = chromium();
    let scratch = Scratch::new("browser-reports");
    let dirs: Vec<PathBuf> = SCENARIOS.iter().map(|s| report(&scratch.0, s)).collect();
    let out = open_in_chromium(
        &chromium,
        &dirs.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "a report failed in Chromium: {}",
        text(&out)
    );
    for dir in &dirs {
        let figures = figure_files(dir);
        assert!(
            figures >= 5,
            "{}: only {figures} figure files",
            dir.display()
        );
        let ok = lines_about(&stdout, "ok", dir);
        assert!(
            ok.len() == 1 && ok[0].starts_with(&format!("{figures} figures, ")),
            "{}: expected `ok` with {figures} figures: {}",
            dir.display(),
            text(&out)
        );
        assert_screenshot(dir, figures);
    }
}

/// Copies the page and its figures (what the browser loads) to `to`.
fn copy_page(from: &Path, to: &Path) {
    let figures = nbeam_report::FIGURES_DIR;
    std::fs::create_dir_all(to.join(figures)).expect("copy dir");
    std::fs::copy(from.join("index.html"), to.join("index.html")).expect("copy index.html");
    for entry in std::fs::read_dir(from.join(figures)).expect("figures dir") {
        let path = entry.expect("figure entry").path();
        let name = path.file_name().expect("a file name");
        std::fs::copy(&path, to.join(figures).join(name)).expect("copy figure");
    }
}

/// `dir/index.html` with `from` replaced by `to`, which must occur.
fn edit_page(dir: &Path, from: &str, to: &str) {
    let index = dir.join("index.html");
    let page = std::fs::read_to_string(&index).expect("index.html");
    assert!(page.contains(from), "{} has no {from:?}", index.display());
    std::fs::write(&index, page.replacen(from, to, 1)).expect("write index.html");
}

/// Protects the check itself: a removed figure file, a broken <img> src and
/// a script that logs an error and throws are each reported, by name, as a
/// failure (exit 1), while the intact report opened in the same browser
/// passes; so the positive test cannot pass vacuously.
#[test]
fn a_missing_figure_a_broken_image_and_a_console_error_each_fail() {
    let chromium = chromium();
    let scratch = Scratch::new("browser-broken");
    let intact = report(&scratch.0, SCENARIOS[0]);
    let [missing, broken, noisy] =
        ["missing-figure", "broken-src", "console-error"].map(|n| scratch.0.join(n));
    for copy in [&missing, &broken, &noisy] {
        copy_page(&intact, copy);
    }
    std::fs::remove_file(missing.join("figures/phase.png")).expect("remove a figure");
    edit_page(
        &broken,
        "<img src=\"figures/control.png\"",
        "<img src=\"figures/no-such-figure.png\"",
    );
    edit_page(
        &noisy,
        "</body>",
        "<script>console.error('injected error'); throw new Error('injected exception');</script></body>",
    );

    let out = open_in_chromium(&chromium, &[&intact, &missing, &broken, &noisy]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
    assert_eq!(
        lines_about(&stdout, "ok", &intact).len(),
        1,
        "{}",
        text(&out)
    );
    let expected: [(&Path, &[&str]); 3] = [
        (
            &missing,
            &[
                "figure figures/phase.png did not load",
                "4 files in figures/",
                "net::ERR_FILE_NOT_FOUND",
            ],
        ),
        (
            &broken,
            &[
                "figure figures/no-such-figure.png did not load",
                "figures/control.png is not on the page",
            ],
        ),
        (
            &noisy,
            &[
                "console.error: injected error",
                "exception: Error: injected exception",
            ],
        ),
    ];
    for (dir, problems) in expected {
        let failures = lines_about(&stdout, "FAIL", dir);
        for problem in problems {
            assert!(
                failures.iter().any(|l| l.contains(problem)),
                "{}: no failure {problem:?}: {}",
                dir.display(),
                text(&out)
            );
        }
    }
}
