//! The two-hosts harness keeps its promise: TCP crosses the veth pair,
//! shared memory and iceoryx2's files do not cross between the sides or
//! reach the machine, and taking it down leaves no namespace, link or
//! process behind.

use std::process::Command;
use std::time::{Duration, Instant};

use nbeam_testkit::two_hosts::{Side, TwoHosts};

fn namespaces() -> String {
    let out = Command::new("ip")
        .args(["netns", "list"])
        .output()
        .expect("ip netns list");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn alive(pid: u32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}

#[test]
fn only_the_network_crosses_between_the_two_hosts_and_nothing_is_left() {
    let private = std::env::temp_dir().join(format!("nbt-two-hosts-{}", std::process::id()));
    let name = format!("nbt{}", std::process::id() % 100_000);
    let hosts = TwoHosts::up(&name, &[&private]);
    let (rig_ns, op_ns) = (hosts.namespace(Side::Rig), hosts.namespace(Side::Op));
    assert!(namespaces().contains(&rig_ns) && namespaces().contains(&op_ns));

    // A TCP echo on the rig, a client on the operator's side.
    let mut server = hosts
        .command(
            Side::Rig,
            "python3",
            &["-c", "import socket\ns=socket.create_server(('10.77.0.1', 7459))\nc,_=s.accept()\nc.sendall(c.recv(64))"],
        )
        .spawn()
        .expect("starting the echo server on the rig");
    let client = "import socket,time\nfor _ in range(100):\n  try:\n    c=socket.create_connection(('10.77.0.1', 7459), timeout=1); break\n  except OSError: time.sleep(0.05)\nc.sendall(b'across'); print(c.recv(64).decode())";
    let out = hosts
        .command(Side::Op, "python3", &["-c", client])
        .output()
        .expect("running the client on the operator's side");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "across",
        "{out:?}"
    );
    let _ = server.wait();

    // Files in /dev/shm, iceoryx2's root and the private directory stay on their side.
    let probe = format!(
        "/dev/shm/{name}-probe /tmp/iceoryx2/{name}-probe {}/probe",
        private.display()
    );
    let made = hosts.sh(Side::Rig, &format!("touch {probe} && ls {probe}"));
    assert!(made.status.success(), "{made:?}");
    let seen = hosts.sh(
        Side::Op,
        &format!("for f in {probe}; do test -e $f && echo $f; done; true"),
    );
    assert_eq!(
        String::from_utf8_lossy(&seen.stdout),
        "",
        "the operator's side sees the rig's files"
    );
    for f in probe.split(' ') {
        assert!(!std::path::Path::new(f).exists(), "{f} reached the machine");
    }

    // Down: a process still running on a side is stopped with it.
    let mut sleeper = hosts
        .command(Side::Rig, "sleep", &["600"])
        .spawn()
        .expect("sleep on the rig");
    let pid = sleeper.id();
    drop(hosts);
    let _ = sleeper.wait();
    let deadline = Instant::now() + Duration::from_secs(5);
    while alive(pid) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive(pid), "a process on the rig outlived the pair");
    let left = namespaces();
    assert!(!left.contains(&rig_ns) && !left.contains(&op_ns), "{left}");
    let links = Command::new("ip")
        .args(["-br", "link"])
        .output()
        .expect("ip link");
    assert!(
        !String::from_utf8_lossy(&links.stdout).contains(&name),
        "a veth end is left"
    );
    let _ = std::fs::remove_dir_all(&private);
}
