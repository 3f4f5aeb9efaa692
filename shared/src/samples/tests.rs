//! The ABI pinned: every sample's size and offsets written out by hand.

use super::*;
use iceoryx2::prelude::ZeroCopySend;

/// A field's name and offset.
type PinnedField = (&'static str, usize);

/// Every sample's size and field offsets, written out by hand: a foreign
/// peer is built against these numbers, so changing one breaks the ABI.
const PINNED: [(&str, usize, &[PinnedField]); 7] = [
    (
        "nbeam::Measurement",
        64,
        &[
            ("seq", 0),
            ("t", 8),
            ("stamp_ns", 16),
            ("y", 24),
            ("x_measured", 32),
            ("u_applied", 48),
            ("flags", 56),
            ("_pad", 60),
        ],
    ),
    (
        "nbeam::PlantTruth",
        192,
        &[
            ("seq", 0),
            ("t", 8),
            ("stamp_ns", 16),
            ("x", 24),
            ("d", 40),
            ("u_applied", 48),
            ("flags", 56),
            ("modes", 60),
            ("q", 64),
            ("q_dot", 128),
        ],
    ),
    (
        "nbeam::Estimate",
        72,
        &[
            ("seq", 0),
            ("stamp_ns", 8),
            ("x_hat", 16),
            ("k1_hat", 32),
            ("p_diag", 40),
            ("flags", 64),
            ("_pad", 68),
        ],
    ),
    (
        "nbeam::Command",
        56,
        &[
            ("seq", 0),
            ("stamp_ns", 8),
            ("u", 16),
            ("d_hat", 24),
            ("s", 32),
            ("s2", 40),
            ("flags", 48),
            ("_pad", 52),
        ],
    ),
    (
        "nbeam::PlantStatus",
        32,
        &[
            ("seq", 0),
            ("t", 8),
            ("loop_latency_p99_ns", 16),
            ("deadline_misses", 24),
        ],
    ),
    (
        "nbeam::RunInfo",
        48,
        &[
            ("abi_version", 0),
            ("mode", 4),
            ("ts", 8),
            ("steps", 16),
            ("deadline_ns", 24),
            ("max_consecutive_misses", 32),
            ("has_truth", 36),
            ("safe_command", 40),
        ],
    ),
    (
        "nbeam::Health",
        128,
        &[
            ("seq", 0),
            ("stamp_ns", 8),
            ("window_ns", 16),
            ("handled", 24),
            ("handled_window", 32),
            ("handling_p50_ns", 40),
            ("handling_p99_ns", 48),
            ("cpu_ns", 56),
            ("periods", 64),
            ("loop_latency_p50_ns", 72),
            ("loop_latency_p99_ns", 80),
            ("tick_lateness_p99_ns", 88),
            ("deadline_misses", 96),
            ("deadline_misses_window", 104),
            ("restarts", 112),
            ("role", 116),
            ("flags", 120),
            ("_pad", 124),
        ],
    ),
];

#[test]
fn sample_layouts_are_pinned() {
    for (desc, (pinned_name, pinned_size, pinned)) in DESCRIPTIONS.iter().zip(PINNED) {
        assert_eq!((desc.type_name, desc.size), (pinned_name, pinned_size));
        let offsets: Vec<(&str, usize)> = desc.fields.iter().map(|f| (f.name, f.offset)).collect();
        assert_eq!(offsets, pinned, "{}", desc.type_name);
        assert_eq!(desc.align, 8, "{}", desc.type_name);
    }
}

#[test]
fn fields_tile_each_sample_without_gaps() {
    // A foreign struct written field after field has the same layout
    // only if no field leaves implicit padding behind it.
    for desc in DESCRIPTIONS {
        let mut at = 0;
        for f in desc.fields {
            assert_eq!(f.offset, at, "{}.{}", desc.type_name, f.name);
            at += f.kind.size();
        }
        assert_eq!(at, desc.size, "{}", desc.type_name);
    }
}

#[test]
fn every_field_is_described() {
    for desc in DESCRIPTIONS {
        assert!(!desc.meaning().is_empty(), "{}", desc.type_name);
        for f in desc.value_fields() {
            assert!(!f.meaning().is_empty(), "{}.{}", desc.type_name, f.name);
            if f.kind.len > 0 {
                assert_eq!(
                    f.column_names().len(),
                    f.kind.len,
                    "{}.{}",
                    desc.type_name,
                    f.name
                );
            }
        }
        let bits: Vec<u32> = desc.flags.iter().map(|b| b.bit).collect();
        let mut sorted = bits.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(
            bits, sorted,
            "{}: flag bits ascending and distinct",
            desc.type_name
        );
    }
}

#[test]
fn flag_constants_equal_their_descriptions() {
    let bit = |d: &SampleDesc, name: &str| {
        1u32 << d
            .flags
            .iter()
            .find(|f| f.name == name)
            .map(|f| f.bit)
            .unwrap_or(99)
    };
    assert_eq!(
        bit(&Measurement::DESC, "READ_FAULT"),
        measurement_flags::READ_FAULT
    );
    assert_eq!(bit(&Measurement::DESC, "FLAG_END"), FLAG_END);
    assert_eq!(bit(&Health::DESC, "FLAG_END"), FLAG_END);
    assert_eq!(
        bit(&PlantTruth::DESC, "DEADLINE_MISSED"),
        plant_flags::DEADLINE_MISSED
    );
    assert_eq!(
        bit(&PlantTruth::DESC, "SAFE_COMMAND"),
        plant_flags::SAFE_COMMAND
    );
    assert_eq!(bit(&PlantTruth::DESC, "SATURATED"), plant_flags::SATURATED);
    assert_eq!(
        bit(&PlantTruth::DESC, "NON_FINITE_REPLACED"),
        plant_flags::NON_FINITE_REPLACED
    );
    assert_eq!(
        bit(&Estimate::DESC, "FLAG_INPUT_REJECTED"),
        FLAG_INPUT_REJECTED
    );
    assert_eq!(
        bit(&Command::DESC, "SINGULARITY_FLOORED"),
        command_flags::SINGULARITY_FLOORED
    );
    assert_eq!(
        bit(&Command::DESC, "NON_FINITE_REPLACED"),
        command_flags::NON_FINITE_REPLACED
    );
}

#[test]
fn type_names_are_stable() {
    // Foreign processes match on these strings.
    unsafe {
        assert_eq!(Measurement::type_name(), "nbeam::Measurement");
        assert_eq!(PlantTruth::type_name(), "nbeam::PlantTruth");
        assert_eq!(Estimate::type_name(), "nbeam::Estimate");
        assert_eq!(Command::type_name(), "nbeam::Command");
        assert_eq!(PlantStatus::type_name(), "nbeam::PlantStatus");
        assert_eq!(RunInfo::type_name(), "nbeam::RunInfo");
        assert_eq!(Health::type_name(), "nbeam::Health");
    }
    for desc in DESCRIPTIONS {
        assert_eq!(desc.type_name, format!("nbeam::{}", desc.rust_name));
    }
}

#[test]
fn pipeline_doc_tables_are_the_generated_ones() {
    let doc = include_str!("../../../docs/pipeline.md");
    for desc in DESCRIPTIONS {
        let table = crate::abi::markdown::table(&desc);
        assert!(
            doc.contains(&table),
            "docs/pipeline.md lacks the table of {} as `supervisor abi --markdown` prints it:\n{table}",
            desc.type_name
        );
    }
}
