//! No heap allocation per period in the transport calls a process makes:
//! publish, poll, receive, drain.
//! A counting global allocator sees every allocation of this test binary.

use nbeam_testkit::alloc_count::{allocations, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

use iceoryx2::prelude::Node;
use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::config::WaitStrategy;
use nbeam_shared::ipc::{self, topic, Delivery, Inlet, Ipc, Outlet};
use nbeam_shared::samples::Measurement;
use nbeam_shared::wait::WaitPolicy;

/// An outlet and an inlet on a service of their own, connected: the first
/// send connects the ports, so it is made and consumed here.
struct Ports {
    outlet: Outlet<Measurement>,
    inlet: Inlet<Measurement>,
    _node: Node<Ipc>,
}

impl Ports {
    fn connected(tag: &str) -> Ports {
        ipc::quiet_logging();
        let node = ipc::node(format!("alloc-{tag}")).expect("node");
        let prefix = format!("nbeam-test/alloc-{tag}/{}", std::process::id());
        let d = Delivery::Overwrite;
        let outlet = Outlet::open(&node, &prefix, topic::MEASUREMENT, d).expect("outlet");
        let inlet = Inlet::open(&node, &prefix, topic::MEASUREMENT, d).expect("inlet");
        let ports = Ports {
            outlet,
            inlet,
            _node: node,
        };
        ports.send(0);
        ports.discard_waiting();
        ports.inlet.drain();
        ports
    }

    fn send(&self, seq: u64) {
        self.outlet
            .send(Measurement {
                seq,
                ..Measurement::default()
            })
            .expect("send");
    }

    fn discard_waiting(&self) {
        while self.inlet.try_receive().expect("receive").is_some() {}
    }
}

fn a_second_from_now() -> u64 {
    monotonic_ns() + 1_000_000_000
}

#[test]
fn a_receiving_stage_allocates_nothing_per_period() {
    let ports = Ports::connected("spin");
    let spin = WaitPolicy {
        strategy: WaitStrategy::Spin,
        prewake_ns: 0,
        spin_ns: 0,
    };
    let mut ours = 0;
    let mut sends = 0;
    for seq in 0..1000 {
        sends += allocations(|| ports.send(seq));
        ours += allocations(|| {
            spin.wait_on(&ports.inlet, None, a_second_from_now())
                .expect("wait");
            assert_eq!(
                ports.inlet.try_receive().expect("receive").map(|m| m.seq),
                Some(seq)
            );
        });
    }
    assert_eq!(
        ours, 0,
        "{ours} allocations in 1000 poll/receive/drain cycles"
    );
    // iceoryx2 0.10 allocates once per loan (see below); keep it bounded so
    // a regression shows.
    eprintln!("iceoryx2 publish + notify: {sends} allocations per 1000 samples");
    assert!(sends <= 1000, "{sends} allocations per 1000 sends");
}

/// Blocking on the input's listener, as every loop stage does, allocates
/// nothing either.
#[test]
fn blocking_on_the_input_listener_allocates_nothing() {
    let ports = Ports::connected("block");
    let inlet = &ports.inlet;
    let event = WaitPolicy::event();
    let mut blocking = 0;
    // The first wait sets up iceoryx2's signal handler; the rest are counted.
    for seq in 0..101 {
        ports.send(seq);
        ports.discard_waiting();
        let n = allocations(|| {
            // The sample is taken, its event still pending: the wait returns
            // on the event and consumes it.
            let wake = event
                .wait(
                    inlet.listener(),
                    || false,
                    || inlet.drain(),
                    None,
                    a_second_from_now(),
                )
                .expect("wait");
            assert_eq!(wake, ipc::Wake::Checked);
        });
        if seq > 0 {
            blocking += n;
        }
    }
    assert_eq!(blocking, 0, "{blocking} allocations per 100 blocking waits");
    assert!(
        !inlet.listener().try_wait(|_| {}).is_ok_and(|n| n > 0),
        "every wait consumed its event"
    );
}

/// iceoryx2's WaitSet (the logger's `event` wait over four listeners)
/// allocates: its wait collects the triggered attachments into a fresh Vec.
/// Bounded, so that a regression shows.
#[test]
fn a_waitset_wait_allocates_a_bounded_amount() {
    let ports = Ports::connected("waitset");
    let waitset = ipc::waitset().expect("waitset");
    let _guard = ipc::attach(&waitset, ports.inlet.listener()).expect("attach");
    let mut waitset_allocs = 0;
    for seq in 0..100 {
        ports.send(seq);
        waitset_allocs += allocations(|| {
            ipc::wait(&waitset, std::time::Duration::from_secs(1), || {
                ports.inlet.drain()
            })
            .expect("wait");
        });
        ports.discard_waiting();
    }
    eprintln!("WaitSet blocking path: {waitset_allocs} allocations per 100 wake-ups");
    assert!(
        waitset_allocs <= 300,
        "{waitset_allocs} allocations per 100 WaitSet wake-ups"
    );
}

/// Where iceoryx2 0.10 allocates on the sending side: each loan builds the
/// sample's shared state in a fresh `Arc` (`ChunkMutSharedState::new`);
/// sending, notifying, receiving and draining allocate nothing. If an
/// upgrade removes the loan's allocation, the first assertion says so.
#[test]
fn iceoryx2_allocates_once_per_loan_and_nowhere_else() {
    ipc::quiet_logging();
    let node = ipc::node("alloc-split").expect("node");
    let prefix = format!("nbeam-test/alloc-split/{}", std::process::id());
    let (_, service) =
        ipc::open_topic::<Measurement>(&node, &prefix, topic::MEASUREMENT, Delivery::Overwrite)
            .expect("service");
    let (_, event) = ipc::open_event(&node, &prefix, topic::MEASUREMENT).expect("event");
    let publisher = service.publisher_builder().create().expect("publisher");
    let subscriber = service.subscriber_builder().create().expect("subscriber");
    let notifier = event.notifier_builder().create().expect("notifier");
    let listener = event.listener_builder().create().expect("listener");
    publisher
        .send_copy(Measurement::default())
        .expect("first send");
    notifier.notify().expect("first notify");

    let [mut loan, mut send, mut notify, mut receive, mut drain] = [0u64; 5];
    for seq in 0..1000 {
        let mut loaned = None;
        loan += allocations(|| loaned = Some(publisher.loan_uninit().expect("loan")));
        let sample = loaned.expect("loaned").write_payload(Measurement {
            seq,
            ..Measurement::default()
        });
        send += allocations(|| {
            sample.send().expect("send");
        });
        notify += allocations(|| {
            notifier.notify().expect("notify");
        });
        receive += allocations(|| while subscriber.receive().expect("receive").is_some() {});
        drain += allocations(|| {
            let _ = listener.try_wait(|_| {});
        });
    }
    eprintln!(
        "per 1000: loan {loan}, send {send}, notify {notify}, receive {receive}, drain {drain}"
    );
    assert_eq!(loan, 1000, "one allocation per loan in iceoryx2 0.10");
    assert_eq!([send, notify, receive, drain], [0; 4]);
}
