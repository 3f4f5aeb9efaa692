//! No heap allocation per period in the transport calls a process makes:
//! publish, poll, receive, drain.
//! A counting global allocator sees every allocation of this test binary.

use nbeam_shared::alloc_count::{allocations, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

use nbeam_shared::ipc::{self, topic, Delivery, Inlet, Outlet};
use nbeam_shared::samples::Measurement;
use nbeam_shared::wait::WaitPolicy;

#[test]
fn a_receiving_stage_allocates_nothing_per_period() {
    ipc::quiet_logging();
    let node = ipc::node("alloc-test").expect("node");
    let prefix = format!("nbeam-test/alloc/{}", std::process::id());
    let outlet =
        Outlet::<Measurement>::open(&node, &prefix, topic::MEASUREMENT, Delivery::Overwrite)
            .expect("outlet");
    let inlet = Inlet::<Measurement>::open(&node, &prefix, topic::MEASUREMENT, Delivery::Overwrite)
        .expect("inlet");
    let waitset = ipc::waitset().expect("waitset");
    let _guard = ipc::attach(&waitset, inlet.listener()).expect("attach");
    let spin = WaitPolicy {
        strategy: nbeam_shared::config::WaitStrategy::Spin,
        prewake_ns: 0,
        spin_ns: 0,
    };
    // Warm up: the first send connects the ports.
    outlet.send(Measurement::default()).expect("send");
    while inlet.try_receive().expect("receive").is_some() {}
    inlet.drain();

    let mut ours = 0;
    let mut sends = 0;
    for seq in 0..1000 {
        sends += allocations(|| {
            outlet
                .send(Measurement {
                    seq,
                    ..Measurement::default()
                })
                .expect("send")
        });
        ours += allocations(|| {
            let far = nbeam_shared::clock::monotonic_ns() + 1_000_000_000;
            spin.wait(
                &waitset,
                || inlet.has_samples(),
                || inlet.drain(),
                None,
                far,
            )
            .expect("wait");
            assert_eq!(
                inlet.try_receive().expect("receive").map(|m| m.seq),
                Some(seq)
            );
        });
    }
    assert_eq!(
        ours, 0,
        "{ours} allocations in 1000 poll/receive/drain cycles"
    );
    // iceoryx2 0.10's publish-and-notify allocates a little per sample; keep
    // it bounded so a regression shows.
    eprintln!("iceoryx2 publish + notify: {sends} allocations per 1000 samples");
    assert!(sends <= 2000, "{sends} allocations per 1000 sends");

    // Blocking in iceoryx2's WaitSet also allocates: its wait collects the
    // triggered descriptors into a fresh Vec.
    let mut blocking = 0;
    for seq in 0..100 {
        outlet
            .send(Measurement {
                seq,
                ..Measurement::default()
            })
            .expect("send");
        blocking += allocations(|| {
            ipc::wait(&waitset, std::time::Duration::from_secs(1), || {
                inlet.drain()
            })
            .expect("wait");
        });
        while inlet.try_receive().expect("receive").is_some() {}
    }
    eprintln!("WaitSet blocking path: {blocking} allocations per 100 wake-ups");
    assert!(
        blocking <= 300,
        "{blocking} allocations per 100 WaitSet wake-ups"
    );
}
