//! Every kind of bad configuration gives one clear message naming the file,
//! the key (or line) and the rule, exits with status 2, and never panics.
//! Each case starts from a paper scenario and breaks one thing.

mod common;

use std::process::Output;

use common::{supervisor, Scratch};

/// One way to break the paper file, from bad_configs.json.
#[derive(serde::Deserialize)]
struct Case {
    name: String,
    /// The first occurrence of `find` in the paper file is replaced by
    /// `replace`; an empty `find` replaces the whole file.
    find: String,
    replace: String,
    /// Every one of these must be in the message.
    expect: Vec<String>,
}

const BASE: &str = include_str!("../../configs/paper-7.2-tsmc-saturated.toml");

fn cases() -> Vec<Case> {
    serde_json::from_str(include_str!("bad_configs.json")).expect("bad_configs.json parses")
}

fn simulate(path: &std::path::Path) -> Output {
    supervisor(&["simulate", path.to_str().expect("utf-8 path")])
}

fn refused_cleanly(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    assert_eq!(out.status.code(), Some(2), "exit status for: {err}");
    err
}

#[test]
fn every_bad_config_is_refused_with_file_key_and_rule() {
    let scratch = Scratch::new("bad-configs");
    let dir = &scratch.0;
    let mut tried = 0;
    for (i, case) in cases().iter().enumerate() {
        let text = match case.find.as_str() {
            "" => case.replace.clone(),
            find => {
                assert!(
                    BASE.contains(find),
                    "{}: {find:?} not in the base",
                    case.name
                );
                BASE.replacen(find, &case.replace, 1)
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
        for want in &case.expect {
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
    let err = refused_cleanly(&simulate(dir));
    assert!(err.contains("cannot read scenario file"), "{err}");
    tried += 2;

    eprintln!("{tried} distinct bad configurations refused, none panicked");
    assert!(tried >= 20);
}
