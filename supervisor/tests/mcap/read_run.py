"""Read a run's run.mcap as a third party does: Python's `mcap` reader with
the ROS 2 decoder of `mcap-ros2-support`, from the schemas in the file.
Prints one JSON object: per topic, the channel's encodings and schema name,
and every decoded message's fields (NaN as null)."""

import json
import math
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def plain(v):
    if isinstance(v, float) and math.isnan(v):
        return None
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    return v


def main(path):
    topics = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            t = topics.setdefault(channel.topic, {
                "message_encoding": channel.message_encoding,
                "schema_encoding": schema.encoding,
                "schema_name": schema.name,
                "messages": [],
            })
            fields = {name: plain(getattr(decoded, name)) for name in decoded.__slots__}
            t["messages"].append({"log_time": message.log_time, "fields": fields})
    print(json.dumps(topics))


if __name__ == "__main__":
    main(sys.argv[1])
