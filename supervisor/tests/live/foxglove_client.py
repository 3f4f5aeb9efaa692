"""A Foxglove WebSocket client, written from the protocol's specification
(github.com/foxglove/ws-protocol, docs/spec.md): it offers the subprotocol
`foxglove.websocket.v1`, reads `serverInfo` and `advertise`, subscribes to
one channel, and decodes each binary message-data frame (opcode 0x01, u32
subscription id, u64 timestamp, payload) with the schema the channel was
advertised with (`ros2msg` definitions, CDR payloads, decoded by
mcap-ros2-support as any third-party tool would).

Prints one JSON object: the advertised channels, every message received
(its seq and fields), and when it arrived.

    foxglove_client.py URL --topic measurement --seconds 2 [--stall-after A --stall-for B]
"""

import argparse
import asyncio
import json
import socket
import struct
import sys
import time
from urllib.parse import urlsplit

import websockets
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory


def fields_of(msg):
    """The decoded message's fields by name (arrays as lists)."""
    out = {}
    for name in msg.__slots__:
        v = getattr(msg, name)
        out[name] = list(v) if isinstance(v, (list, tuple)) else v
    return out


def finite_or_none(v):
    if isinstance(v, float) and v != v:
        return None
    return v


async def listen(args):
    advertised = {}
    received = []
    started = None
    extra = {}
    if args.stall_after is not None:
        # A small receive buffer, so that a stall is felt by the server at
        # once rather than after megabytes of kernel buffering.
        host, port = urlsplit(args.url).hostname, urlsplit(args.url).port
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect((host, port))
        extra["sock"] = sock
    async with websockets.connect(
        args.url, subprotocols=["foxglove.websocket.v1"], max_size=None, **extra
    ) as ws:
        if ws.subprotocol != "foxglove.websocket.v1":
            raise SystemExit(f"server chose subprotocol {ws.subprotocol!r}")
        server_info = None
        decoder = None
        channel_id = None
        # serverInfo first, then advertise.
        while channel_id is None:
            frame = await asyncio.wait_for(ws.recv(), timeout=10)
            if isinstance(frame, bytes):
                continue
            m = json.loads(frame)
            if m["op"] == "serverInfo":
                server_info = m
            elif m["op"] == "advertise":
                for c in m["channels"]:
                    advertised[c["topic"]] = c
                if args.topic not in advertised:
                    raise SystemExit(f"{args.topic} not advertised: {sorted(advertised)}")
                c = advertised[args.topic]
                if (c["encoding"], c["schemaEncoding"]) != ("cdr", "ros2msg"):
                    raise SystemExit(f"unexpected encodings {c}")
                schema = Schema(id=1, name=c["schemaName"], encoding="ros2msg",
                                data=c["schema"].encode())
                decoder = DecoderFactory().decoder_for("cdr", schema)
                channel_id = c["id"]
        sub_id = 42
        await ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": sub_id, "channelId": channel_id}]}))
        # The window opens with the first message: the loop may still be
        # starting when the subscription is made.
        started = None
        stalled = False
        while True:
            now = 0.0 if started is None else time.monotonic() - started
            if now >= args.seconds:
                break
            if (args.stall_after is not None and not stalled and now >= args.stall_after):
                # Stop reading altogether: the server must drop, not wait.
                stalled = True
                time.sleep(args.stall_for)
                continue
            wait = args.connect_within if started is None else args.seconds - now
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=wait)
            except asyncio.TimeoutError:
                break
            if isinstance(frame, str):
                m = json.loads(frame)
                if m.get("op") == "status":
                    print(f"status: {m}", file=sys.stderr)
                continue
            op, sub, ts = struct.unpack_from("<BIQ", frame, 0)
            if op != 0x01 or sub != sub_id:
                raise SystemExit(f"unexpected frame op={op} subscription={sub}")
            if started is None:
                started = time.monotonic()
            msg = decoder(frame[13:])
            fields = {k: (list(map(finite_or_none, v)) if isinstance(v, list) else finite_or_none(v))
                      for k, v in fields_of(msg).items()}
            received.append({"at": time.monotonic() - started, "log_time": ts, "fields": fields})
        await ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [sub_id]}))
    print(json.dumps({
        "server_info": server_info,
        "advertised": sorted(advertised),
        "messages": received,
    }))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("--topic", default="measurement")
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--stall-after", type=float, help="seconds after the first message")
    p.add_argument("--stall-for", type=float, default=3.0)
    p.add_argument("--connect-within", type=float, default=20.0)
    args = p.parse_args()
    deadline = time.monotonic() + args.connect_within
    while True:
        try:
            asyncio.run(listen(args))
            return
        except (ConnectionRefusedError, OSError) as e:
            if time.monotonic() > deadline:
                raise SystemExit(f"cannot connect to {args.url}: {e}")
            time.sleep(0.05)


if __name__ == "__main__":
    main()
