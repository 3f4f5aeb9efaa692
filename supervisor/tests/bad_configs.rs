//! Every kind of bad configuration gives one clear message naming the file,
//! the key (or line) and the rule, exits with status 2, and never panics.
//! Each case starts from a paper scenario and breaks one thing.

use std::path::{Path, PathBuf};
use std::process::Command;

struct Case {
    name: &'static str,
    /// (text to find in the paper file, replacement); empty = the whole file.
    edit: (&'static str, &'static str),
    /// Every one of these must be in the message.
    expect: &'static [&'static str],
}

const BASE: &str = include_str!("../../configs/paper-7.2-tsmc-saturated.toml");

const CASES: &[Case] = &[
    Case {
        name: "syntax: unclosed table",
        edit: ("[timing]", "[timing"),
        expect: &["line", "unclosed table"],
    },
    Case {
        name: "syntax: not TOML at all",
        edit: ("", "{ \"name\": \"json\" }"),
        expect: &["TOML parse error", "line 1"],
    },
    Case {
        name: "unknown top-level key",
        edit: ("[timing]", "colour = \"red\"\n[timing]"),
        expect: &["unknown field `colour`"],
    },
    Case {
        name: "unknown nested key (a typo)",
        edit: ("beta1 = 3.0", "betta1 = 3.0"),
        expect: &["unknown field `betta1`"],
    },
    Case {
        name: "wrong type: string for a gain",
        edit: ("k = 5.0", "k = \"five\""),
        expect: &["line", "\"five\""],
    },
    Case {
        name: "wrong type: table for a number",
        edit: ("ts = 1e-3", "ts = { value = 1e-3 }"),
        expect: &["line", "ts"],
    },
    Case {
        name: "unknown variant of a kind",
        edit: ("kind = \"measured\"", "kind = \"kalman\""),
        expect: &["line", "kalman"],
    },
    Case {
        name: "missing required key",
        edit: ("duration = 10.0", ""),
        expect: &["missing field `duration`"],
    },
    Case {
        name: "sample time zero",
        edit: ("ts = 1e-3", "ts = 0.0"),
        expect: &["timing.ts", "greater than 0"],
    },
    Case {
        name: "negative duration",
        edit: ("duration = 10.0", "duration = -1.0"),
        expect: &["timing.duration"],
    },
    Case {
        name: "absurd number of periods",
        edit: ("duration = 10.0", "duration = 1e300"),
        expect: &["timing.duration", "1e9 periods"],
    },
    Case {
        name: "NaN gain",
        edit: ("tau = 3.7", "tau = nan"),
        expect: &["controller.tau", "finite"],
    },
    Case {
        name: "infinite gain",
        edit: ("delta = 3.0", "delta = inf"),
        expect: &["controller.surface.delta", "finite"],
    },
    Case {
        name: "negative gain",
        edit: ("beta0 = 6.0", "beta0 = -6.0"),
        expect: &["controller.observer.beta0"],
    },
    Case {
        name: "even exponent",
        edit: ("p1 = 3", "p1 = 4"),
        expect: &["controller.surface.p1", "odd"],
    },
    Case {
        name: "p not below q",
        edit: ("p2 = 1", "p2 = 5"),
        expect: &["controller.surface.p2"],
    },
    Case {
        name: "Lemma 2 condition p1/q1 > 1/2 broken",
        edit: ("q1 = 5", "q1 = 7"),
        expect: &["controller.surface", "1/2"],
    },
    Case {
        name: "inverted saturation bounds",
        edit: ("u_min = -30.0", "u_min = 20.0"),
        expect: &["plant.saturation", "u_min must be less than u_max"],
    },
    Case {
        name: "safe command outside the saturation",
        edit: (
            "[estimator]",
            "[pipeline]\nsafe_command = 50.0\n\n[estimator]",
        ),
        expect: &["pipeline.safe_command", "plant.saturation"],
    },
    Case {
        name: "zero substeps",
        edit: ("substeps = 10", "substeps = 0"),
        expect: &["plant.substeps"],
    },
    Case {
        name: "contradictory: stated coefficients and beam parameters",
        edit: (
            "g = -1.09",
            "g = -1.09\n\n[model.beam]\nalpha = 1.0\nbeta = 1.0\nlambda = 1.0",
        ),
        expect: &["model"],
    },
    Case {
        name: "contradictory: section for another controller kind",
        edit: (
            "[controller.observer]",
            "[controller.smc]\nupsilon = 1.0\nk = 1.0\n\n[controller.observer]",
        ),
        expect: &["controller.smc"],
    },
    Case {
        name: "deadline fraction above one",
        edit: (
            "[estimator]",
            "[pipeline]\ndeadline_fraction = 2.0\n\n[estimator]",
        ),
        expect: &["pipeline.deadline_fraction"],
    },
    Case {
        name: "zero consecutive misses",
        edit: (
            "[estimator]",
            "[pipeline]\nmax_consecutive_misses = 0\n\n[estimator]",
        ),
        expect: &["pipeline.max_consecutive_misses"],
    },
    Case {
        name: "unknown wait strategy",
        edit: (
            "[estimator]",
            "[processes.estimator]\nwait = \"sleepy\"\n\n[estimator]",
        ),
        expect: &["line", "sleepy"],
    },
    Case {
        name: "SCHED_FIFO priority out of range",
        edit: (
            "[estimator]",
            "[processes.controller]\nfifo_priority = 120\n\n[estimator]",
        ),
        expect: &["processes.controller.fifo_priority"],
    },
    Case {
        name: "restart policy for the plant",
        edit: ("[estimator]", "[processes.plant]\nrestart = \"on-failure\"\n\n[estimator]"),
        expect: &["processes.plant.restart", "cannot be restarted"],
    },
    Case {
        name: "restart policy in lockstep",
        edit: (
            "[estimator]",
            "[pipeline]\nmode = \"lockstep\"\n\n[processes.controller]\nrestart = \"on-failure\"\n\n[estimator]",
        ),
        expect: &["processes.controller.restart", "realtime"],
    },
    Case {
        name: "negative per-process input timeout",
        edit: ("[estimator]", "[processes.estimator]\ninput_timeout = -1.0\n\n[estimator]"),
        expect: &["processes.estimator.input_timeout"],
    },
    Case {
        name: "a loop stage told to poll like the logger",
        edit: ("[estimator]", "[processes.controller]\nwait = \"poll\"\n\n[estimator]"),
        expect: &["processes.controller.wait", "logger"],
    },
    Case {
        name: "the logger told to wait by a schedule it does not have",
        edit: ("[estimator]", "[processes.logger]\nwait = \"hybrid\"\n\n[estimator]"),
        expect: &["processes.logger.wait", "\"poll\" or \"event\""],
    },
    Case {
        name: "a polling interval longer than a buffer lasts",
        edit: ("[estimator]", "[processes.logger]\npoll_us = 5e5\n\n[estimator]"),
        expect: &["processes.logger.poll_us", "at most 100 000"],
    },
    Case {
        name: "a negative wake-up latency request",
        edit: (
            "[estimator]",
            "[processes.plant]\ncpu_dma_latency_us = -5\n\n[estimator]",
        ),
        expect: &["cpu_dma_latency_us", "line"],
    },
];

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nbeam-bad-configs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn simulate(path: &Path) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_supervisor"));
    nbeam_testkit::Domain::shared().isolate(&mut cmd);
    cmd.arg("simulate")
        .arg(path)
        .output()
        .expect("supervisor runs")
}

fn refused_cleanly(out: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    assert_eq!(out.status.code(), Some(2), "exit status for: {err}");
    err
}

#[test]
fn every_bad_config_is_refused_with_file_key_and_rule() {
    let dir = scratch();
    let mut tried = 0;
    for (i, case) in CASES.iter().enumerate() {
        let text = match case.edit {
            ("", whole) => whole.to_string(),
            (find, replace) => {
                assert!(
                    BASE.contains(find),
                    "{}: {find:?} not in the base",
                    case.name
                );
                BASE.replacen(find, replace, 1)
            }
        };
        let path = dir.join(format!("case-{i:02}.toml"));
        std::fs::write(&path, &text).expect("write case");
        let err = refused_cleanly(&simulate(&path));
        assert!(
            err.contains(&path.display().to_string()),
            "{}: the message does not name the file: {err}",
            case.name
        );
        for want in case.expect {
            assert!(
                err.contains(want),
                "{}: {want:?} missing in: {err}",
                case.name
            );
        }
        tried += 1;
    }

    // A file that is not there, and a path that cannot be read as a file.
    let missing = dir.join("no-such-scenario.toml");
    let err = refused_cleanly(&simulate(&missing));
    assert!(err.contains("cannot read scenario file") && err.contains("no-such-scenario.toml"));
    assert_eq!(
        err.matches("No such file").count(),
        1,
        "the cause once: {err}"
    );
    let err = refused_cleanly(&simulate(&dir));
    assert!(err.contains("cannot read scenario file"), "{err}");
    tried += 2;

    eprintln!("{tried} distinct bad configurations refused, none panicked");
    assert!(tried >= 20);
    let _ = std::fs::remove_dir_all(&dir);
}
