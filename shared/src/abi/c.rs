//! The C header `nbeam_actuator.h`, generated from the descriptions
//! (`supervisor abi --c-header` prints it; a test checks the copy in
//! actuator/include is current and that C and C++ compilers agree with the
//! descriptions on every size and offset).

use std::fmt::Write;

use super::{FieldDesc, FlagDesc, SampleDesc, Scalar, ABI_VERSION, SERVICE_CONSTANTS};
use crate::exit::Exit;
use crate::samples::DESCRIPTIONS;

/// The layout of one of the actuator library's own structs on a 64-bit
/// target (pointers of 8 bytes), as the agreed C ABI gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CLayout {
    pub c_name: &'static str,
    pub size: usize,
    /// Every member's name and offset, in order.
    pub fields: &'static [(&'static str, usize)],
}

/// `struct nbeam_reading`.
pub const READING_LAYOUT: CLayout = CLayout {
    c_name: "nbeam_reading",
    size: 24,
    fields: &[("y", 0), ("x_measured", 8)],
};

/// `struct nbeam_hardware`.
pub const HARDWARE_LAYOUT: CLayout = CLayout {
    c_name: "nbeam_hardware",
    size: 56,
    fields: &[
        ("abi_version", 0),
        ("_reserved", 4),
        ("name", 8),
        ("start", 16),
        ("read", 24),
        ("write", 32),
        ("safe", 40),
        ("stop", 48),
    ],
};

/// Every exit status, with the name its constant carries
/// (`NBEAM_EXIT_<NAME>` in C, `EXIT_<NAME>` in Python).
pub fn exit_statuses() -> Vec<(String, u8)> {
    let all = [
        Exit::Success,
        Exit::Failure,
        Exit::Config,
        Exit::ProcessFailed,
        Exit::SamplesLost,
        Exit::Interrupted,
    ];
    for e in all {
        // A new status must join the list above: this match stops compiling.
        match e {
            Exit::Success
            | Exit::Failure
            | Exit::Config
            | Exit::ProcessFailed
            | Exit::SamplesLost
            | Exit::Interrupted => {}
        }
    }
    all.iter()
        .map(|e| (screaming_snake(&format!("{e:?}")), e.code()))
        .collect()
}

/// `PlantTruth` → `PLANT_TRUTH`.
pub(crate) fn screaming_snake(camel: &str) -> String {
    let mut out = String::new();
    for (i, ch) in camel.chars().enumerate() {
        if ch.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(ch.to_ascii_uppercase());
    }
    out
}

/// A flag shared by several topics (`FLAG_END`, `FLAG_INPUT_REJECTED`) has
/// one constant; any other is named after its sample.
pub(crate) fn is_common_flag(flag: &FlagDesc) -> bool {
    flag.name.starts_with("FLAG_")
}

/// The common flags, once each, in the order the samples first carry them.
pub(crate) fn common_flags() -> Vec<FlagDesc> {
    let mut out: Vec<FlagDesc> = Vec::new();
    for f in DESCRIPTIONS.iter().flat_map(|d| d.flags) {
        if is_common_flag(f) && !out.iter().any(|o| o.name == f.name) {
            out.push(*f);
        }
    }
    out.sort_by_key(|f| f.bit);
    out
}

/// `text` in lines of at most `width` characters (a longer word stands alone).
pub(crate) fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// A field's comment: its meaning, then its unit.
pub(crate) fn field_note(f: &FieldDesc) -> String {
    match (f.unit, f.meaning()) {
        ("", meaning) => meaning,
        (unit, meaning) if unit.ends_with('.') => format!("{meaning} Unit: {unit}"),
        (unit, meaning) => format!("{meaning} Unit: {unit}."),
    }
}

/// A sample's comment: what it is, and what its end-of-run sample carries.
pub(crate) fn sample_note(d: &SampleDesc) -> String {
    let mut note = format!(
        "{} ({} bytes, alignment {}), topic \"{}\": {}",
        d.type_name,
        d.size,
        d.align,
        d.topic,
        d.meaning()
    );
    if !d.end_sample.is_empty() {
        let _ = write!(note, " End-of-run sample: {}.", d.end_sample);
    }
    note
}

const WIDTH: usize = 96;

/// A C comment of `text` at `indent`, on one line if it fits.
fn comment(out: &mut String, indent: &str, text: &str) {
    // A description must not close the comment early.
    let text = text.replace("*/", "* /");
    let lines = wrap(&text, WIDTH - indent.len() - 6);
    if let [one] = lines.as_slice() {
        let _ = writeln!(out, "{indent}/* {one} */");
        return;
    }
    let _ = writeln!(out, "{indent}/*");
    for l in &lines {
        let _ = writeln!(out, "{indent} * {l}");
    }
    let _ = writeln!(out, "{indent} */");
}

const PREAMBLE: &str = "\
/*
 * nbeam_actuator.h: the nanobeam pipeline's sample types and the actuator library's C ABI.
 *
 * Generated by `supervisor abi --c-header` from shared/src/samples.rs: do not edit by hand.
 */
#ifndef NBEAM_ACTUATOR_H
#define NBEAM_ACTUATOR_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
#define NBEAM_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
#define NBEAM_ALIGNOF(type) alignof(type)
extern \"C\" {
#else
#define NBEAM_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#define NBEAM_ALIGNOF(type) _Alignof(type)
#endif
";

const POSTAMBLE: &str = "\
#ifdef __cplusplus
}
#endif

#endif /* NBEAM_ACTUATOR_H */
";

/// The whole header.
pub fn header() -> String {
    let mut out = String::from(PREAMBLE);
    out.push('\n');
    let _ = writeln!(
        out,
        "#define NBEAM_ABI_VERSION {ABI_VERSION}u          /* shared::abi::ABI_VERSION */"
    );
    out.push_str("\n/* Flag bits that several topics share. */\n");
    for f in common_flags() {
        flag_macro(&mut out, "NBEAM", &f);
    }
    out.push_str("\n/* What every peer's services agree on. */\n");
    for c in SERVICE_CONSTANTS {
        comment(&mut out, "", c.meaning);
        let _ = writeln!(out, "#define NBEAM_{} {}u", c.name, c.value);
    }
    for d in &DESCRIPTIONS {
        out.push('\n');
        sample_struct(&mut out, d);
    }
    out.push_str(
        "\n/* The exit statuses of nbeam_actuator_run and of every process of the pipeline. */\n",
    );
    for (name, code) in exit_statuses() {
        let _ = writeln!(out, "#define NBEAM_EXIT_{name} {code}");
    }
    out.push('\n');
    out.push_str(HARDWARE);
    out.push('\n');
    hardware_asserts(&mut out);
    out.push('\n');
    out.push_str(POSTAMBLE);
    out
}

fn flag_macro(out: &mut String, prefix: &str, f: &FlagDesc) {
    comment(out, "", f.meaning);
    let _ = writeln!(out, "#define {prefix}_{} (1u << {})", f.name, f.bit);
}

fn c_type(s: Scalar) -> &'static str {
    match s {
        Scalar::U32 => "uint32_t",
        Scalar::U64 => "uint64_t",
        Scalar::F64 => "double",
    }
}

/// One sample's macros, struct and assertions.
fn sample_struct(out: &mut String, d: &SampleDesc) {
    let c_name = d.c_name();
    let macro_prefix = c_name.to_ascii_uppercase();
    comment(out, "", &sample_note(d));
    let _ = writeln!(out, "#define {macro_prefix}_TYPE_NAME {:?}", d.type_name);
    let _ = writeln!(out, "#define {macro_prefix}_TOPIC {:?}", d.topic);
    for f in d.flags.iter().filter(|f| !is_common_flag(f)) {
        flag_macro(out, &macro_prefix, f);
    }
    let _ = writeln!(out, "struct {c_name} {{");
    for f in d.fields {
        comment(out, "    ", &field_note(f));
        let _ = match f.kind.len {
            0 => writeln!(out, "    {} {};", c_type(f.kind.scalar), f.name),
            n => writeln!(out, "    {} {}[{n}];", c_type(f.kind.scalar), f.name),
        };
    }
    out.push_str("};\n");
    let s = format!("struct {c_name}");
    assert_line(
        out,
        &format!("sizeof({s}) == {}", d.size),
        &format!("{c_name} is {} bytes", d.size),
    );
    assert_line(
        out,
        &format!("NBEAM_ALIGNOF({s}) == {}", d.align),
        &format!("{c_name} is aligned to {}", d.align),
    );
    for f in d.fields {
        offset_assert(out, &c_name, f.name, f.offset);
    }
}

fn assert_line(out: &mut String, cond: &str, msg: &str) {
    let _ = writeln!(out, "NBEAM_STATIC_ASSERT({cond}, {msg:?});");
}

fn offset_assert(out: &mut String, c_name: &str, field: &str, offset: usize) {
    assert_line(
        out,
        &format!("offsetof(struct {c_name}, {field}) == {offset}"),
        &format!("{c_name}.{field} at offset {offset}"),
    );
}

/// The layout of the hardware interface, checked where pointers are 8 bytes.
fn hardware_asserts(out: &mut String) {
    out.push_str("#if UINTPTR_MAX == 0xffffffffffffffffu\n");
    for l in [READING_LAYOUT, HARDWARE_LAYOUT] {
        let c_name = l.c_name;
        assert_line(
            out,
            &format!("sizeof(struct {c_name}) == {}", l.size),
            &format!("{c_name} is {} bytes", l.size),
        );
        for (field, offset) in l.fields {
            offset_assert(out, c_name, field, *offset);
        }
    }
    out.push_str("#endif\n");
}

/// The hardware interface: the contract actuator/src/ffi.rs implements.
const HARDWARE: &str = "\
/* What the hardware read at tick k. */
struct nbeam_reading {
    double y;                /* output y */
    double x_measured[2];    /* measured [x1, x2] where the rig measures them (NaN if not) */
};

/* The hardware: the library calls these from the thread that called nbeam_actuator_run.
 * Every int-returning callback returns 0 on success; any other value is a fault that the
 * library counts, answers with the safe command, and fails the run on if it persists. */
struct nbeam_hardware {
    uint32_t abi_version;    /* NBEAM_ABI_VERSION: the library refuses any other */
    uint32_t _reserved;      /* 0 */
    const char *name;        /* named in messages and the report; may be NULL */
    /* optional (NULL): before tick 0, with what the run is */
    int (*start)(void *ctx, const struct nbeam_run_info *info);
    /* required: the measurement at tick k (t = k Ts) */
    int (*read)(void *ctx, uint64_t k, double t, struct nbeam_reading *out);
    /* required: apply u over the coming period; *applied = what was applied after the
     * hardware's own limits */
    int (*write)(void *ctx, double u, double *applied);
    /* optional (NULL: write is called with the safe command): apply the safe command */
    int (*safe)(void *ctx, double u_safe, double *applied);
    /* optional (NULL): after the last period, on stop and on SIGTERM/SIGINT */
    void (*stop)(void *ctx);
};

/* Run the actuator side of the loop. argc/argv are the process's own (the supervisor appends
 * --scenario FILE --prefix PREFIX --run-dir DIR); returns the process exit status
 * (0 completed, 1 failed, 2 bad configuration or arguments, 130 interrupted ...). */
int nbeam_actuator_run(int argc, char **argv, const struct nbeam_hardware *hw, void *ctx);
";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camel_case_names_become_screaming_snake_case() {
        assert_eq!(screaming_snake("ProcessFailed"), "PROCESS_FAILED");
        assert_eq!(screaming_snake("Success"), "SUCCESS");
    }

    #[test]
    fn exit_constants_carry_the_enum_values() {
        let statuses = exit_statuses();
        assert!(statuses.contains(&("SUCCESS".to_string(), Exit::Success.code())));
        assert!(statuses.contains(&("INTERRUPTED".to_string(), Exit::Interrupted.code())));
        let h = header();
        for (name, code) in statuses {
            assert!(
                h.contains(&format!("#define NBEAM_EXIT_{name} {code}\n")),
                "{name}"
            );
        }
    }

    #[test]
    fn shared_flags_get_one_constant_and_the_rest_their_sample_s_name() {
        let h = header();
        assert_eq!(h.matches("#define NBEAM_FLAG_END (1u << 31)").count(), 1);
        assert!(h.contains("#define NBEAM_MEASUREMENT_READ_FAULT (1u << 0)"));
        assert!(h.contains("#define NBEAM_PLANT_TRUTH_DEADLINE_MISSED (1u << 0)"));
        assert!(h.contains("#define NBEAM_MEASUREMENT_TYPE_NAME \"nbeam::Measurement\""));
    }

    #[test]
    fn wrapping_keeps_every_word_within_the_width() {
        let lines = wrap("a bb ccc dddd eeeee", 8);
        assert_eq!(lines, ["a bb ccc", "dddd", "eeeee"]);
    }
}
