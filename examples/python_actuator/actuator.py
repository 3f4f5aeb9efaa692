#!/usr/bin/env python3
"""A foreign-language actuator for the nanobeam pipeline.

It follows the actuator contract of the README: it is the clock, publishes
measurement k on <prefix>/measurement, applies command k from
<prefix>/command, holds the last command when one is late and applies the safe
command after `max_consecutive_misses`, applies its own limits, reports what it
applied, and ends cleanly on SIGTERM. Here the "hardware" is a beam simulated
with its own RK4 integration.

Started by the supervisor as:
    python3 actuator.py [own options] --scenario FILE --prefix P --run-dir DIR --restarts N
"""

import argparse
import ctypes
import json
import math
import os
import resource
import signal
import sys
import time
import tomllib

import iceoryx2 as iox2

# The sample types and flag bits, generated from the pipeline's one description
# of them (nbeam_abi.py, next to this file: `supervisor abi --python`).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.dont_write_bytecode = True  # no __pycache__ left in the checkout
from nbeam_abi import FLAG_END, Command, Measurement, PlantStatus  # noqa: E402

# The ids of the events on <prefix>/control (README, actuator contract).
START, STOP = 1, 2


class WrongMeasurement(ctypes.Structure):
    """A deliberately incompatible layout, for the compatibility test."""

    _fields_ = [("seq", ctypes.c_uint32), ("y", ctypes.c_float)]

    @staticmethod
    def type_name() -> str:
        return "nbeam::Measurement"


# The limits every process of a run opens its services with (README, ABI).
SUBSCRIBER_BUFFER = 4096
MAX_SUBSCRIBERS = 6
MAX_PUBLISHERS = 2
MAX_LISTENERS = 6
MAX_NOTIFIERS = 4
MAX_NODES = 16

stop_requested = False


def on_term(_signum, _frame):
    global stop_requested
    stop_requested = True


def now_ns() -> int:
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def sleep_until(deadline_ns: int) -> None:
    while True:
        remaining = deadline_ns - now_ns()
        if remaining <= 0:
            return
        time.sleep(remaining / 1e9)


class Beam:
    """x1' = x2, x2' = -K1 x1 - K2 x1^3 - g u + d(t), RK4 with the command held."""

    def __init__(self, scenario: dict):
        model = scenario.get("model", {})
        self.k1 = model.get("k1", 97.4)
        self.k2 = model.get("k2", -19.97)
        self.g = model.get("g", -1.09)
        plant = scenario["plant"]
        self.x = list(plant["x0"])
        self.substeps = plant.get("substeps", 10)
        self.terms = plant.get("disturbance", [])

    def d(self, t: float) -> float:
        total = 0.0
        for term in self.terms:
            arg = t if term["shape"] == "sin" else math.sqrt(t + 1.0)
            total += term["amplitude"] * math.sin(term["omega"] * arg)
        return total

    def f(self, x, u, t):
        return (x[1], -self.k1 * x[0] - self.k2 * x[0] ** 3 - self.g * u + self.d(t))

    def advance(self, t: float, period: float, u: float) -> None:
        h = period / self.substeps
        x = self.x
        for i in range(self.substeps):
            s = t + i * h
            a = self.f(x, u, s)
            b = self.f((x[0] + h / 2 * a[0], x[1] + h / 2 * a[1]), u, s + h / 2)
            c = self.f((x[0] + h / 2 * b[0], x[1] + h / 2 * b[1]), u, s + h / 2)
            e = self.f((x[0] + h * c[0], x[1] + h * c[1]), u, s + h)
            x = [
                x[0] + h / 6 * (a[0] + 2 * b[0] + 2 * c[0] + e[0]),
                x[1] + h / 6 * (a[1] + 2 * b[1] + 2 * c[1] + e[1]),
            ]
        self.x = x


def open_pubsub(node, prefix, topic, payload, lossless):
    name = iox2.ServiceName.new(f"{prefix}/{topic}")
    return (
        node.service_builder(name)
        .publish_subscribe(payload)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .enable_safe_overflow(not lossless)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )


def open_event(node, prefix, topic):
    name = iox2.ServiceName.new(f"{prefix}/{topic}")
    return (
        node.service_builder(name)
        .event()
        .max_listeners(MAX_LISTENERS)
        .max_notifiers(MAX_NOTIFIERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--prefix", default=os.environ.get("NBEAM_PREFIX"))
    parser.add_argument("--run-dir", default=os.environ.get("NBEAM_RUN_DIR", "."))
    # How often the supervisor restarted this role; this example publishes
    # no health report, so it only accepts the argument.
    parser.add_argument("--restarts", type=int, default=0, metavar="N")
    parser.add_argument(
        "--nan-at", type=int, default=None, metavar="K",
        help="fault injection: publish measurement K with y = NaN (the pipeline must reject it)",
    )
    parser.add_argument(
        "--wrong-layout",
        action="store_true",
        help="publish an incompatible measurement type (tests the supervisor's check)",
    )
    args = parser.parse_args()
    if not args.prefix:
        print("actuator: no --prefix and no NBEAM_PREFIX", file=sys.stderr)
        return 2
    with open(args.scenario, "rb") as fh:
        scenario = tomllib.load(fh)

    timing = scenario["timing"]
    ts = float(os.environ.get("NBEAM_TS", timing["ts"]))
    steps = round(timing["duration"] / ts)
    pipeline = scenario.get("pipeline", {})
    lockstep = pipeline.get("mode", "realtime") == "lockstep"
    lossless = lockstep
    deadline_ns = int(pipeline.get("deadline_fraction", 1.0) * ts * 1e9)
    max_misses = pipeline.get("max_consecutive_misses", 10)
    safe = pipeline.get("safe_command", 0.0)
    input_timeout = pipeline.get("input_timeout", 5.0)
    startup_timeout = pipeline.get("startup_timeout", 10.0)
    sat = scenario["plant"].get("saturation")
    u_min, u_max = (sat["u_min"], sat["u_max"]) if sat else (-math.inf, math.inf)

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    # The run's iceoryx2 domain, as every process of the pipeline uses it.
    domain = os.environ.get("NBEAM_ICEORYX2_CONFIG")
    if domain:
        iox2.config.setup_global_config_from_file(iox2.FilePath.new(domain))
    node = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new("python-actuator"))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    payload = WrongMeasurement if args.wrong_layout else Measurement
    measurements = open_pubsub(node, args.prefix, "measurement", payload, lossless)
    publisher = measurements.publisher_builder().backpressure_strategy(
        iox2.BackpressureStrategy.RetryUntilDelivered if lossless else iox2.BackpressureStrategy.DiscardData
    ).create()
    m_notifier = open_event(node, args.prefix, "measurement").notifier_builder().create()
    commands_svc = open_pubsub(node, args.prefix, "command", Command, lossless)
    commands = commands_svc.subscriber_builder().buffer_size(SUBSCRIBER_BUFFER).create()
    c_listener = open_event(node, args.prefix, "command").listener_builder().create()
    control = open_event(node, args.prefix, "control").listener_builder().create()
    status = (
        open_pubsub(node, args.prefix, "status", PlantStatus, False)
        .publisher_builder()
        .backpressure_strategy(iox2.BackpressureStrategy.DiscardData)
        .create()
    )

    started = now_ns()
    give_up = started + int(startup_timeout * 1e9)
    go = False
    while not go:
        if stop_requested or now_ns() > give_up:
            print("actuator: no start request", file=sys.stderr)
            return 1
        for e in control.timed_wait(iox2.Duration.from_millis(50)):
            if e.id.as_value == START:
                go = True
            elif e.id.as_value == STOP:
                return 0

    beam = Beam(scenario)
    counters = {"ticks": 0, "deadline_misses": 0, "late_commands": 0, "safe_command_periods": 0,
                "saturated": 0, "non_finite_replaced": 0}
    latencies = []
    last_good, consecutive, u_prev = safe, 0, 0.0
    t0 = now_ns() + 2_000_000
    status_every = max(1, int(round(0.1 / ts)))
    k = 0
    ended_by = "end of run"

    def publish(seq, flags):
        y = math.nan if seq == args.nan_at else beam.x[0]
        m = Measurement(seq=seq, t=seq * ts, stamp_ns=now_ns(), y=y,
                        u_applied=u_prev, flags=flags)
        m.x_measured[0], m.x_measured[1] = beam.x[0], beam.x[1]
        sample = publisher.loan_uninit()
        sample = sample.write_payload(m)
        sample.send()
        m_notifier.notify()
        return m.stamp_ns

    while k < steps:
        if stop_requested:
            ended_by = "terminated"
            break
        if any(e.id.as_value == STOP for e in control.try_wait()):
            ended_by = "stopped"
            break
        scheduled = t0 + k * int(ts * 1e9)
        if not lockstep:
            sleep_until(scheduled)
        sent = publish(k, 0)
        due = sent + int(input_timeout * 1e9) if lockstep else scheduled + deadline_ns
        command = None
        while command is None:
            sample = commands.receive()
            while sample is not None:
                c = sample.payload().contents
                if c.seq == k:
                    command = c.u
                    latencies.append(now_ns() - sent)
                elif c.seq < k:
                    counters["late_commands"] += 1
                sample = commands.receive()
            remaining = due - now_ns()
            if command is not None or remaining <= 0 or stop_requested:
                break
            # The listener's timeout is a socket timeout in whole microseconds,
            # and 0 means "block forever": never ask for less than 1 µs.
            try:
                c_listener.timed_wait(iox2.Duration.from_nanos(max(remaining, 1_000)))
            except iox2.ListenerWaitError:
                # A signal interrupted the wait: SIGTERM sets stop_requested.
                pass
        if command is None:
            if lockstep and not stop_requested:
                print(f"actuator: no command {k} within {input_timeout} s", file=sys.stderr)
                return 1
            counters["deadline_misses"] += 1
            consecutive += 1
            if consecutive >= max_misses:
                counters["safe_command_periods"] += 1
                command = safe
            else:
                command = last_good
        else:
            consecutive = 0
            last_good = command
        if not math.isfinite(command):
            counters["non_finite_replaced"] += 1
            command = safe
        applied = min(max(command, u_min), u_max)
        if applied != command:
            counters["saturated"] += 1
        beam.advance(k * ts, ts, applied)
        u_prev = applied
        if k % status_every == 0:
            st = PlantStatus(seq=k, t=k * ts, loop_latency_p99_ns=0,
                             deadline_misses=counters["deadline_misses"])
            status.loan_uninit().write_payload(st).send()
        k += 1
        counters["ticks"] = k

    publish(k, FLAG_END)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    latencies.sort()

    def pct(q):
        if not latencies:
            return 0.0
        return latencies[min(len(latencies) - 1, int(q * len(latencies)))] / 1000.0

    report = {
        "role": "plant", "pid": os.getpid(), "handled": counters["ticks"],
        "handling_us": {"count": 0, "p50": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0},
        "cpu_user_s": usage.ru_utime, "cpu_system_s": usage.ru_stime,
        "wall_s": (now_ns() - started) / 1e9, "rejected": 0, "ended_by": ended_by,
        "mode": "lockstep" if lockstep else "realtime",
        "loop_latency_us": {"count": len(latencies), "p50": pct(0.5), "p99": pct(0.99),
                            "p999": pct(0.999), "max": latencies[-1] / 1000.0 if latencies else 0.0},
        "tick_lateness_us": {"count": 0, "p50": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0},
        **counters,
    }
    path = os.path.join(args.run_dir, "plant.report.json")
    with open(path + ".tmp", "w") as fh:
        json.dump(report, fh)
    os.replace(path + ".tmp", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
