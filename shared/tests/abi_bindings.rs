//! The generated bindings against the descriptions. The checked-in C header
//! and Python module are what the generators print now; a C and a C++
//! compiler accept the header under strict warnings and lay out every struct
//! as the descriptions say; Python's ctypes does too, and the module's own
//! import-time assertions hold.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nbeam_shared::abi::c::{self, CLayout, HARDWARE_LAYOUT, READING_LAYOUT};
use nbeam_shared::abi::{python, SampleDesc};
use nbeam_shared::samples::DESCRIPTIONS;

const HEADER: &str = "actuator/include/nbeam_actuator.h";
const MODULE: &str = "examples/python_actuator/nbeam_abi.py";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A fresh directory under the system's temp dir for one test's files,
/// removed when dropped (a failing test included).
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn scratch(tag: &str) -> Scratch {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or_default();
    let dir = std::env::temp_dir().join(format!("nbeam-abi-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    Scratch(dir)
}

fn checked_in(rel: &str) -> String {
    let path = root().join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn available(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn the_checked_in_header_is_the_generated_one() {
    assert!(
        checked_in(HEADER) == c::header(),
        "{HEADER} is stale: run `cargo run --release -- abi --c-header > {HEADER}`"
    );
}

#[test]
fn the_checked_in_python_module_is_the_generated_one() {
    assert!(
        checked_in(MODULE) == python::module(),
        "{MODULE} is stale: run `cargo run --release -- abi --python > {MODULE}`"
    );
}

/// A flag shared by several topics has one constant (`NBEAM_FLAG_END`);
/// any other carries its sample's name (`NBEAM_MEASUREMENT_READ_FAULT`).
fn is_common(flag: &str) -> bool {
    flag.starts_with("FLAG_")
}

/// What a probe prints when the bindings agree with the descriptions:
/// samples under `name`, the hardware structs under `hardware`.
fn expected(name: impl Fn(&SampleDesc) -> String, hardware: impl Fn(&CLayout) -> String) -> String {
    let mut lines = Vec::new();
    for d in &DESCRIPTIONS {
        let n = name(d);
        lines.push(format!(
            "{n} size {} align {} type {} topic {}",
            d.size, d.align, d.type_name, d.topic
        ));
        lines.extend(
            d.fields
                .iter()
                .map(|f| format!("{n}.{} at {} size {}", f.name, f.offset, f.kind.size())),
        );
        lines.extend(
            d.flags
                .iter()
                .map(|f| format!("{n}.{} {}", f.name, 1u32 << f.bit)),
        );
    }
    lines.extend(
        c::exit_statuses()
            .iter()
            .map(|(e, code)| format!("exit.{e} {code}")),
    );
    if cfg!(target_pointer_width = "64") {
        for l in [READING_LAYOUT, HARDWARE_LAYOUT] {
            let n = hardware(&l);
            lines.push(format!("{n} size {}", l.size));
            lines.extend(l.fields.iter().map(|(f, off)| format!("{n}.{f} {off}")));
        }
    }
    lines.join("\n") + "\n"
}

/// A C (and C++) program printing every size, alignment, offset, name and
/// constant of the header.
fn c_probe() -> String {
    let mut body = String::new();
    let mut print = |format: String, args: String| {
        body.push_str(&format!("    printf(\"{format}\\n\", {args});\n"));
    };
    for d in &DESCRIPTIONS {
        let c = d.c_name();
        let m = c.to_ascii_uppercase();
        let s = format!("struct {c}");
        print(
            format!("{c} size %zu align %zu type %s topic %s"),
            format!("sizeof({s}), (size_t)NBEAM_ALIGNOF({s}), {m}_TYPE_NAME, {m}_TOPIC"),
        );
        for f in d.fields {
            print(
                format!("{c}.{} at %zu size %zu", f.name),
                format!("offsetof({s}, {0}), sizeof((({s} *)0)->{0})", f.name),
            );
        }
        for f in d.flags {
            let constant = if is_common(f.name) {
                format!("NBEAM_{}", f.name)
            } else {
                format!("{m}_{}", f.name)
            };
            print(
                format!("{c}.{} %u", f.name),
                format!("(unsigned)({constant})"),
            );
        }
    }
    for (e, _) in c::exit_statuses() {
        print(format!("exit.{e} %d"), format!("NBEAM_EXIT_{e}"));
    }
    if cfg!(target_pointer_width = "64") {
        for l in [READING_LAYOUT, HARDWARE_LAYOUT] {
            let (c, s) = (l.c_name, format!("struct {}", l.c_name));
            print(format!("{c} size %zu"), format!("sizeof({s})"));
            for (f, _) in l.fields {
                print(format!("{c}.{f} %zu"), format!("offsetof({s}, {f})"));
            }
        }
    }
    format!("#include <stdio.h>\n#include \"nbeam_actuator.h\"\n\nint main(void) {{\n{body}    return 0;\n}}\n")
}

/// Compile the probe with `compiler` and `flags` against the checked-in
/// header, run it, and compare what it prints with the descriptions.
fn probe_with(compiler: &str, flags: &[&str], source: &str) {
    let dir = scratch(compiler.trim_start_matches('/'));
    let src = dir.0.join(source);
    let exe = dir.0.join("probe");
    std::fs::write(&src, c_probe()).expect("write the probe");
    run(Command::new(compiler)
        .args(flags)
        .arg("-I")
        .arg(root().join("actuator/include"))
        .arg(&src)
        .arg("-o")
        .arg(&exe));
    let out = run(&mut Command::new(&exe));
    let printed = String::from_utf8_lossy(&out.stdout);
    assert_agrees(
        compiler,
        &printed,
        &expected(|d| d.c_name(), |l| l.c_name.to_string()),
    );
}

/// Every line a probe printed equals the descriptions' line; the message
/// lists only the lines that differ.
fn assert_agrees(who: &str, printed: &str, expected: &str) {
    let (got, want): (Vec<&str>, Vec<&str>) =
        (printed.lines().collect(), expected.lines().collect());
    let differing: Vec<String> = got
        .iter()
        .zip(&want)
        .filter(|(g, w)| g != w)
        .map(|(g, w)| format!("  {who} says `{g}`, the descriptions `{w}`"))
        .collect();
    assert!(
        differing.is_empty() && got.len() == want.len(),
        "{who} disagrees with the descriptions ({} lines printed, {} expected):\n{}",
        got.len(),
        want.len(),
        differing.join("\n")
    );
}

const C_FLAGS: [&str; 5] = ["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic"];

#[test]
fn the_header_alone_passes_a_strict_c11_compiler() {
    run(Command::new("cc")
        .args(C_FLAGS)
        .arg("-fsyntax-only")
        .arg(root().join(HEADER)));
}

#[test]
fn a_c_program_sees_the_described_layout_and_constants() {
    probe_with("cc", &C_FLAGS, "probe.c");
}

#[test]
fn a_cpp_program_sees_the_described_layout_and_constants() {
    if !available("c++") {
        eprintln!("skipped: no c++ compiler on this machine");
        return;
    }
    probe_with(
        "c++",
        &["-std=c++17", "-Wall", "-Wextra", "-Werror"],
        "probe.cpp",
    );
}

/// `python3` with the module's directory on its path, writing no bytecode
/// into the repository; `None` (and the reason printed) without Python.
fn python(code: &str) -> Option<Output> {
    if !available("python3") {
        eprintln!("skipped: no python3 on this machine");
        return None;
    }
    let dir = root().join("examples/python_actuator");
    Some(
        Command::new("python3")
            .args(["-B", "-c", code])
            .env("PYTHONPATH", dir)
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .output()
            .expect("run python3"),
    )
}

/// A Python snippet printing what [`c_probe`] prints, through ctypes.
fn python_probe() -> String {
    let mut code = String::from("import ctypes\nimport nbeam_abi as a\n");
    for d in &DESCRIPTIONS {
        let n = d.rust_name;
        code.push_str(&format!(
            "print('{n} size', ctypes.sizeof(a.{n}), 'align', ctypes.alignment(a.{n}), 'type', a.{n}.TYPE_NAME, 'topic', a.{n}.TOPIC)\n"
        ));
        code.push_str(&format!("assert a.{n}.type_name() == a.{n}.TYPE_NAME\n"));
        for f in d.fields {
            code.push_str(&format!(
                "print('{n}.{0} at', a.{n}.{0}.offset, 'size', a.{n}.{0}.size)\n",
                f.name
            ));
        }
        for f in d.flags {
            code.push_str(&format!("print('{n}.{0}', a.{n}.{0})\n", f.name));
        }
    }
    for (e, _) in c::exit_statuses() {
        code.push_str(&format!("print('exit.{e}', a.EXIT_{e})\n"));
    }
    if cfg!(target_pointer_width = "64") {
        for (class, l) in [("Reading", READING_LAYOUT), ("Hardware", HARDWARE_LAYOUT)] {
            code.push_str(&format!(
                "print('{class} size', ctypes.sizeof(a.{class}))\n"
            ));
            for (f, _) in l.fields {
                code.push_str(&format!("print('{class}.{f}', a.{class}.{f}.offset)\n"));
            }
        }
    }
    code
}

#[test]
fn the_python_module_imports_and_ctypes_sees_the_described_layout() {
    let Some(import) = python("import nbeam_abi") else {
        return;
    };
    assert!(
        import.status.success(),
        "import nbeam_abi: {}",
        String::from_utf8_lossy(&import.stderr)
    );
    let probe = python(&python_probe()).expect("python3");
    assert!(
        probe.status.success(),
        "{}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let hardware = |l: &CLayout| match l.c_name {
        "nbeam_reading" => "Reading".to_string(),
        _ => "Hardware".to_string(),
    };
    assert_agrees(
        "ctypes",
        &String::from_utf8_lossy(&probe.stdout),
        &expected(|d| d.rust_name.to_string(), hardware),
    );
}

/// A Python driver started before the library is built is told where it
/// looked and how to build it.
#[test]
fn a_missing_library_is_named_with_the_command_that_builds_it() {
    let code = "import nbeam_abi\n\
        try:\n    nbeam_abi.load_library('/nonexistent/nbeam')\n\
        except FileNotFoundError as e:\n    print(e)\n";
    let Some(out) = python(code) else {
        return;
    };
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("/nonexistent/nbeam"), "{text}");
    assert!(
        text.contains("cargo build --release -p nbeam-actuator"),
        "{text}"
    );
}
