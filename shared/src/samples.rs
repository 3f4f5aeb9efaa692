//! The samples exchanged through shared memory: the pipeline's ABI.
//!
//! Plain `#[repr(C)]` structs of 8-byte fields (and 4-byte flags with
//! explicit padding), no pointers, so that a C, C++ or Python process lays
//! them out byte for byte (see the tables in docs/pipeline.md). Each carries a stable
//! iceoryx2 type name; a peer must announce the same name, size and alignment
//! or iceoryx2 refuses the connection. Stamps are CLOCK_MONOTONIC
//! nanoseconds, comparable across the processes of one machine.

use iceoryx2::prelude::ZeroCopySend;

use crate::record::{CommandOut, EstimateOut, MeasurementIn};

/// Set on the last sample of a run on every topic: the producer stops after it.
pub const FLAG_END: u32 = 1 << 31;

/// Set on an estimate or command that answers a rejected input (a non-finite
/// value, or a stamp earlier than the previous one): its values are not
/// computed from it, and a command so flagged carries the safe command.
pub const FLAG_INPUT_REJECTED: u32 = 1 << 30;

/// Measurement `k`, published by the plant (or the actuator) at tick `k`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("nbeam::Measurement")]
#[repr(C)]
pub struct Measurement {
    /// Tick index `k`, from 0, +1 per period.
    pub seq: u64,
    /// Simulated (plant) time `t_k = k Ts`, s.
    pub t: f64,
    /// CLOCK_MONOTONIC when published, ns.
    pub stamp_ns: u64,
    /// Output `y = x1 + v`.
    pub y: f64,
    /// Directly measured `[x1, x2]` where the rig measures them.
    pub x_measured: [f64; 2],
    /// The command the plant actually applied over `[t_{k-1}, t_k)`, after its limits.
    pub u_applied: f64,
    /// `FLAG_END` on the last sample.
    pub flags: u32,
    pub _pad: u32,
}

/// Truth at tick `k` (simulation only), published once command `k` is applied.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("nbeam::PlantTruth")]
#[repr(C)]
pub struct PlantTruth {
    pub seq: u64,
    pub t: f64,
    pub stamp_ns: u64,
    /// True `[x1, x2]` at `t_k`.
    pub x: [f64; 2],
    /// Disturbance `d(t_k)`.
    pub d: f64,
    /// The command applied over `[t_k, t_{k+1})`.
    pub u_applied: f64,
    /// `plant_flags` bits.
    pub flags: u32,
    pub _pad: u32,
}

/// Bits of [`PlantTruth::flags`].
pub mod plant_flags {
    /// Command `k` missed its deadline; the previous command was held.
    pub const DEADLINE_MISSED: u32 = 1 << 0;
    /// Too many consecutive misses; the safe command was applied.
    pub const SAFE_COMMAND: u32 = 1 << 1;
    /// The saturation (18) limited the command.
    pub const SATURATED: u32 = 1 << 2;
    /// The command was not finite and was replaced.
    pub const NON_FINITE_REPLACED: u32 = 1 << 3;
}

/// Estimate `k`, published by the estimator.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("nbeam::Estimate")]
#[repr(C)]
pub struct Estimate {
    pub seq: u64,
    pub stamp_ns: u64,
    /// `[x̂1, x̂2]`.
    pub x_hat: [f64; 2],
    /// `K̂1`.
    pub k1_hat: f64,
    /// Diagonal of the covariance `P` (zeros for measured states).
    pub p_diag: [f64; 3],
    pub flags: u32,
    pub _pad: u32,
}

/// Command `k`, published by the controller.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("nbeam::Command")]
#[repr(C)]
pub struct Command {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Requested input `u_c` for `[t_k, t_{k+1})`.
    pub u: f64,
    /// Disturbance estimate `d̂` (`D̂` in the saturated law).
    pub d_hat: f64,
    /// Observer variable `s`.
    pub s: f64,
    /// Sliding variable `s2` (SMC: its `s`).
    pub s2: f64,
    /// `record::command_flags` bits, and `FLAG_END`.
    pub flags: u32,
    pub _pad: u32,
}

/// Progress of the plant, published about ten times a second.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("nbeam::PlantStatus")]
#[repr(C)]
pub struct PlantStatus {
    pub seq: u64,
    pub t: f64,
    pub loop_latency_p99_ns: u64,
    pub deadline_misses: u64,
}

impl Measurement {
    pub fn to_input(&self) -> MeasurementIn {
        MeasurementIn {
            seq: self.seq,
            t: self.t,
            y: self.y,
            x_measured: self.x_measured,
            u_applied_prev: self.u_applied,
        }
    }
}

impl Estimate {
    pub fn from_output(e: &EstimateOut, stamp_ns: u64) -> Estimate {
        Estimate {
            seq: e.seq,
            stamp_ns,
            x_hat: e.x_hat,
            k1_hat: e.k1_hat,
            p_diag: e.p_diag,
            flags: 0,
            _pad: 0,
        }
    }

    pub fn to_output(&self) -> EstimateOut {
        EstimateOut {
            seq: self.seq,
            x_hat: self.x_hat,
            k1_hat: self.k1_hat,
            p_diag: self.p_diag,
        }
    }
}

impl Command {
    pub fn from_output(c: &CommandOut, stamp_ns: u64) -> Command {
        Command {
            seq: c.seq,
            stamp_ns,
            u: c.u,
            d_hat: c.d_hat,
            s: c.s,
            s2: c.s2,
            flags: c.flags,
            _pad: 0,
        }
    }
}

/// One row of an ABI table in docs/pipeline.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub offset: usize,
    pub ty: &'static str,
}

macro_rules! layout {
    ($t:ty, $( $f:ident : $ty:literal ),* $(,)?) => {
        &[ $( Field { name: stringify!($f), offset: core::mem::offset_of!($t, $f), ty: $ty } ),* ]
    };
}

/// Field offsets of every sample, as docs/pipeline.md documents them.
pub fn layouts() -> [(&'static str, usize, &'static [Field]); 5] {
    [
        (
            "nbeam::Measurement",
            core::mem::size_of::<Measurement>(),
            layout!(Measurement, seq: "u64", t: "f64", stamp_ns: "u64", y: "f64",
                x_measured: "[f64; 2]", u_applied: "f64", flags: "u32", _pad: "u32"),
        ),
        (
            "nbeam::PlantTruth",
            core::mem::size_of::<PlantTruth>(),
            layout!(PlantTruth, seq: "u64", t: "f64", stamp_ns: "u64", x: "[f64; 2]",
                d: "f64", u_applied: "f64", flags: "u32", _pad: "u32"),
        ),
        (
            "nbeam::Estimate",
            core::mem::size_of::<Estimate>(),
            layout!(Estimate, seq: "u64", stamp_ns: "u64", x_hat: "[f64; 2]", k1_hat: "f64",
                p_diag: "[f64; 3]", flags: "u32", _pad: "u32"),
        ),
        (
            "nbeam::Command",
            core::mem::size_of::<Command>(),
            layout!(Command, seq: "u64", stamp_ns: "u64", u: "f64", d_hat: "f64", s: "f64",
                s2: "f64", flags: "u32", _pad: "u32"),
        ),
        (
            "nbeam::PlantStatus",
            core::mem::size_of::<PlantStatus>(),
            layout!(PlantStatus, seq: "u64", t: "f64", loop_latency_p99_ns: "u64",
                deadline_misses: "u64"),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::align_of;

    /// A field's name and offset.
    type PinnedField = (&'static str, usize);

    /// Every sample's size and field offsets, written out by hand: a foreign
    /// peer is built against these numbers, so changing one breaks the ABI.
    const PINNED: [(&str, usize, &[PinnedField]); 5] = [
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
            64,
            &[
                ("seq", 0),
                ("t", 8),
                ("stamp_ns", 16),
                ("x", 24),
                ("d", 40),
                ("u_applied", 48),
                ("flags", 56),
                ("_pad", 60),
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
    ];

    #[test]
    fn sample_layouts_are_pinned() {
        for ((name, size, fields), (pinned_name, pinned_size, pinned)) in
            layouts().iter().zip(PINNED)
        {
            assert_eq!((*name, *size), (pinned_name, pinned_size));
            let offsets: Vec<(&str, usize)> = fields.iter().map(|f| (f.name, f.offset)).collect();
            assert_eq!(offsets, pinned, "{name}");
        }
        let aligns = [
            align_of::<Measurement>(),
            align_of::<PlantTruth>(),
            align_of::<Estimate>(),
            align_of::<Command>(),
            align_of::<PlantStatus>(),
        ];
        assert_eq!(aligns, [8; 5]);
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
        }
    }

    #[test]
    fn pipeline_doc_tables_match_the_layout() {
        let doc = include_str!("../../docs/pipeline.md");
        for (name, size, fields) in layouts() {
            assert!(
                doc.contains(&format!("`{name}` ({size} bytes")),
                "docs/pipeline.md lacks the heading for {name} ({size} bytes)"
            );
            for f in fields {
                let row = format!("| `{}` | {} | {} |", f.name, f.offset, f.ty);
                assert!(
                    doc.contains(&row),
                    "docs/pipeline.md lacks row {row} of {name}"
                );
            }
        }
    }
}
