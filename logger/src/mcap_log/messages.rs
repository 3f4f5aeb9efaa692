//! The JSON messages of the four channels: every field of a sample except
//! its padding, non-finite floats as `null`.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use nbeam_shared::node::Sequenced;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

/// A float that is `null` in JSON when it is not finite.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Real(pub f64);

impl Serialize for Real {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // serde_json writes non-finite floats as null.
        s.serialize_f64(self.0)
    }
}

impl<'de> Deserialize<'de> for Real {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Real, D::Error> {
        Ok(Real(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
    }
}

fn reals<const N: usize>(v: [f64; N]) -> [Real; N] {
    v.map(Real)
}

/// A sample type with a channel of its own in the file.
pub trait Channel: Sequenced {
    /// Position of the channel in [`TOPICS`](super::TOPICS).
    const INDEX: usize;
    type Msg: Serialize;
    fn message(&self) -> Self::Msg;
}

/// [`Measurement`] as the JSON message of the `measurement` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasurementMsg {
    pub seq: u64,
    pub t: Real,
    pub stamp_ns: u64,
    pub y: Real,
    pub x_measured: [Real; 2],
    pub u_applied: Real,
    pub flags: u32,
}

/// [`PlantTruth`] as the JSON message of the `truth` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthMsg {
    pub seq: u64,
    pub t: Real,
    pub stamp_ns: u64,
    pub x: [Real; 2],
    pub d: Real,
    pub u_applied: Real,
    pub flags: u32,
}

/// [`Estimate`] as the JSON message of the `estimate` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimateMsg {
    pub seq: u64,
    pub stamp_ns: u64,
    pub x_hat: [Real; 2],
    pub k1_hat: Real,
    pub p_diag: [Real; 3],
    pub flags: u32,
}

/// [`Command`] as the JSON message of the `command` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandMsg {
    pub seq: u64,
    pub stamp_ns: u64,
    pub u: Real,
    pub d_hat: Real,
    pub s: Real,
    pub s2: Real,
    pub flags: u32,
}

impl From<&Measurement> for MeasurementMsg {
    fn from(m: &Measurement) -> Self {
        MeasurementMsg {
            seq: m.seq,
            t: Real(m.t),
            stamp_ns: m.stamp_ns,
            y: Real(m.y),
            x_measured: reals(m.x_measured),
            u_applied: Real(m.u_applied),
            flags: m.flags,
        }
    }
}

impl From<&PlantTruth> for TruthMsg {
    fn from(t: &PlantTruth) -> Self {
        TruthMsg {
            seq: t.seq,
            t: Real(t.t),
            stamp_ns: t.stamp_ns,
            x: reals(t.x),
            d: Real(t.d),
            u_applied: Real(t.u_applied),
            flags: t.flags,
        }
    }
}

impl From<&Estimate> for EstimateMsg {
    fn from(e: &Estimate) -> Self {
        EstimateMsg {
            seq: e.seq,
            stamp_ns: e.stamp_ns,
            x_hat: reals(e.x_hat),
            k1_hat: Real(e.k1_hat),
            p_diag: reals(e.p_diag),
            flags: e.flags,
        }
    }
}

impl From<&Command> for CommandMsg {
    fn from(c: &Command) -> Self {
        CommandMsg {
            seq: c.seq,
            stamp_ns: c.stamp_ns,
            u: Real(c.u),
            d_hat: Real(c.d_hat),
            s: Real(c.s),
            s2: Real(c.s2),
            flags: c.flags,
        }
    }
}

/// Each sample type's channel, in the order of [`TOPICS`](super::TOPICS).
macro_rules! channel {
    ($sample:ty, $msg:ty, $index:expr) => {
        impl Channel for $sample {
            const INDEX: usize = $index;
            type Msg = $msg;
            fn message(&self) -> $msg {
                <$msg>::from(self)
            }
        }
    };
}

channel!(Measurement, MeasurementMsg, 0);
channel!(PlantTruth, TruthMsg, 1);
channel!(Estimate, EstimateMsg, 2);
channel!(Command, CommandMsg, 3);
