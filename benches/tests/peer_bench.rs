//! `peer_bench` on the systems of this workspace (the pipeline, bare
//! iceoryx2, Unix sockets, the floor), one short row each: the command
//! runs end to end, every row obeys the loop's accounting, and nothing
//! of its shared memory is left.

use std::process::Command;

use nbeam_testkit::domain::Domain;
use serde_json::Value;

#[test]
fn one_short_row_per_system_accounts_for_every_period() {
    let dir = std::env::temp_dir().join(format!("nbeam-peer-bench-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("peer.json");
    let domain = Domain::shared();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_peer_bench"));
    let out = domain
        .isolate(&mut cmd)
        .args([
            "--systems",
            "nbeam,iceoryx2,uds,floor",
            "--rates",
            "1000",
            "--duration",
            "0.5",
        ])
        .arg("--json")
        .arg(&json)
        .env("IOX2_LOG_LEVEL", "Fatal")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "peer_bench failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let systems: Vec<&str> = rows.iter().map(|r| r["system"].as_str().unwrap()).collect();
    assert_eq!(systems, ["nbeam", "iceoryx2", "uds", "floor"]);
    for r in rows {
        let system = r["system"].as_str().unwrap();
        assert_eq!(r["periods"], 500, "{system}: 0.5 s at 1 kHz");
        assert_eq!(
            r["tick_lateness_us"]["count"], 500,
            "{system}: every tick timed"
        );
        assert!(r["cores"].as_f64().unwrap() > 0.0, "{system}: CPU measured");
        if system == "floor" {
            assert!(r["loop_latency_us"].is_null(), "the floor has no loop");
            continue;
        }
        // Each period either had its command by the next tick or is a miss.
        let on_time = r["loop_latency_us"]["count"].as_u64().unwrap();
        let misses = r["deadline_misses"].as_u64().unwrap();
        assert_eq!(
            on_time + misses,
            500,
            "{system}: {on_time} on time + {misses} misses"
        );
    }
    // The pipeline loses nothing; the socket loop may drop a datagram on a
    // full queue when the host stalls, and counts it.
    assert_eq!(
        rows[0]["rejected_or_lost"], 0,
        "the pipeline's samples lost"
    );
    // The pipeline's row explains its latency from the processes' stamps:
    // every logged period has the first two segments, and every period
    // whose command came in time the third (a late command finds the
    // period's truth already sent).
    let b = &rows[0]["breakdown"];
    let segments = b["segments"].as_array().unwrap();
    assert_eq!(segments.len(), 3);
    let counts: Vec<u64> = segments
        .iter()
        .map(|s| s["us"]["count"].as_u64().unwrap())
        .collect();
    let on_time = rows[0]["loop_latency_us"]["count"].as_u64().unwrap();
    assert_eq!(counts[0], counts[1], "{counts:?}");
    assert!(
        (on_time..=counts[0]).contains(&counts[2]),
        "{counts:?} segments, {on_time} on time"
    );
    assert!(b["handling_us"]["estimator"]["p50"].as_f64().unwrap() > 0.0);
    assert!(
        domain.run_entries().is_empty(),
        "left behind: {:?}",
        domain.run_entries()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
