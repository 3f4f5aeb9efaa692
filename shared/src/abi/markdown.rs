//! The ABI tables of docs/pipeline.md, generated from the descriptions
//! (`supervisor abi --markdown` prints them; a test checks the chapter holds
//! exactly these).

use std::fmt::Write;

use super::SampleDesc;

/// One sample's heading, field table, flag bits and end-of-run sample.
pub fn table(desc: &SampleDesc) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "`{}` ({} bytes, alignment {}), topic `{}`: {}",
        desc.type_name,
        desc.size,
        desc.align,
        desc.topic,
        desc.meaning()
    );
    out.push('\n');
    out.push_str("| field | offset | type | unit | meaning |\n|---|---|---|---|---|\n");
    for f in desc.fields {
        let _ = writeln!(
            out,
            "| `{}` | {} | {} | {} | {} |",
            f.name,
            f.offset,
            f.kind.rust(),
            f.unit,
            f.meaning()
        );
    }
    if !desc.flags.is_empty() {
        out.push('\n');
        out.push_str("Flag bits:");
        for b in desc.flags {
            let _ = write!(out, " bit {} `{}`: {};", b.bit, b.name, b.meaning);
        }
        out.pop();
        out.push_str(".\n");
    }
    if !desc.end_sample.is_empty() {
        out.push('\n');
        let _ = writeln!(out, "End-of-run sample: {}.", desc.end_sample);
    }
    out
}

/// Every sample's table, as the chapter holds them.
pub fn tables(descs: &[SampleDesc]) -> String {
    descs.iter().map(table).collect::<Vec<_>>().join("\n")
}
