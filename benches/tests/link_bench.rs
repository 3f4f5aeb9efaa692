//! `link_bench` end to end, briefly: one host, two hosts with no added
//! delay and with a delay, and plain Zenoh on the same link; every row has
//! what the delay study reads, the delay shows in the link's share, and
//! nothing is left of the two hosts.

use std::process::Command;

use serde_json::Value;

#[test]
fn link_bench_measures_every_configuration_and_leaves_nothing() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: network namespaces need root");
        return;
    }
    let json = std::env::temp_dir().join(format!("nbeam-link-bench-{}.json", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_link_bench"))
        .args([
            "--duration",
            "1",
            "--delays",
            "0,0.5",
            "--jitter",
            "",
            "--loss",
            "0",
        ])
        .args(["--pings", "200", "--json"])
        .arg(&json)
        .output()
        .expect("link_bench runs");
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("the JSON")).expect("JSON");
    let rows = v["rows"].as_array().expect("rows");
    let by = |c: &str| {
        rows.iter()
            .find(|r| r["config"] == c)
            .unwrap_or_else(|| panic!("no row {c}: {rows:#?}"))
    };
    for c in [
        "one host",
        "two hosts, delay 0 ms",
        "two hosts, delay 0.5 ms",
    ] {
        let r = by(c);
        for key in [
            "delay_ms",
            "jitter_ms",
            "loss_pct",
            "samples_lost",
            "ending",
            "deadline_misses",
            "safe_command_periods",
            "settling_time",
            "ey_inf",
        ] {
            assert!(r.get(key).is_some(), "{c}: no {key}");
        }
        assert_eq!(r["ending"], "completed", "{c}: {r:#}");
        assert_eq!(r["samples_lost"], 0, "{c}: {r:#}");
        assert!(
            r["loop_latency_us"]["p50"]
                .as_f64()
                .is_some_and(|x| x > 0.0),
            "{c}"
        );
    }
    // The delay line adds its delay on both crossings: at least 1 ms more
    // in the link's share than with none.
    let link = |c: &str| by(c)["link_us"]["p50"].as_f64().expect("link p50");
    assert!(link("two hosts, delay 0.5 ms") >= link("two hosts, delay 0 ms") + 1000.0);
    let zenoh = &by("zenoh ping-pong")["ping"];
    assert_eq!(zenoh["back"], 200, "{zenoh:#}");
    assert_eq!(v["teardown"]["namespaces_left"], false);
    let _ = std::fs::remove_file(&json);
}
