//! The sample types that cross the link and how each is judged on arrival.

use iceoryx2::prelude::ZeroCopySend;

use nbeam_shared::ipc::topic;
use nbeam_shared::link::{decode, Frame, Inlet, Rejection};
use nbeam_shared::node::Sequenced;
use nbeam_shared::samples::{Command, Described, Measurement, PlantStatus, PlantTruth};

/// A sample type that crosses the link: how it is judged on arrival.
pub trait Crossing: Described + Copy + std::fmt::Debug + ZeroCopySend + 'static {
    const TOPIC: &'static str;
    fn seq_of(&self) -> u64;
    /// Judge an arriving frame, counting a rejection on `inlet`.
    fn judge(inlet: &mut Inlet, frame: &[u8]) -> Result<Frame<Self>, Rejection>;
}

macro_rules! sequenced_crossing {
    ($ty:ty, $topic:expr) => {
        impl Crossing for $ty {
            const TOPIC: &'static str = $topic;
            fn seq_of(&self) -> u64 {
                Sequenced::seq(self)
            }
            fn judge(inlet: &mut Inlet, frame: &[u8]) -> Result<Frame<Self>, Rejection> {
                inlet.accept(frame)
            }
        }
    };
}
sequenced_crossing!(Measurement, topic::MEASUREMENT);
sequenced_crossing!(Command, topic::COMMAND);
sequenced_crossing!(PlantTruth, topic::TRUTH);

impl Crossing for PlantStatus {
    const TOPIC: &'static str = topic::STATUS;
    fn seq_of(&self) -> u64 {
        self.seq
    }
    /// Progress only: form and finiteness, no order (it overwrites).
    fn judge(inlet: &mut Inlet, frame: &[u8]) -> Result<Frame<Self>, Rejection> {
        let f = decode::<PlantStatus>(frame).map_err(|e| inlet.reject(e))?;
        if !f.sample.t.is_finite() {
            return Err(inlet.reject(Rejection::NonFinite {
                sample: "PlantStatus",
                seq: f.sample.seq,
            }));
        }
        Ok(f)
    }
}
