"""Read an MCAP file with the independent Python readers (`mcap`, `mcap-ros2-support`: they
parse the ros2msg schemas stored in the file and decode the CDR messages) and print one JSON
line per message: topic, schema, log time and the decoded fields this test compares. The first
line holds the header and the message count of the file's summary (null when the file was not
closed, so it has no summary).

Usage: read_mcap.py FILE
"""
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def fields(schema, m):
    if schema == "geometry_msgs/msg/PointStamped":
        return {"x": m.point.x, "y": m.point.y, "z": m.point.z, "frame_id": m.header.frame_id,
                "stamp_ns": m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec}
    if schema == "geometry_msgs/msg/PoseArray":
        return {"poses": [[p.position.x, p.position.y, p.orientation.w] for p in m.poses]}
    if schema == "std_msgs/msg/Float32MultiArray":
        return {"dims": [[d.label, d.size, d.stride] for d in m.layout.dim], "data": list(m.data)}
    if schema == "std_msgs/msg/Bool":
        return {"data": m.data}
    if schema == "diagnostic_msgs/msg/DiagnosticArray":
        return {"values": {kv.key: kv.value for kv in m.status[0].values}, "level": m.status[0].level}
    raise SystemExit(f"unexpected schema {schema}")


def main():
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        try:
            # The summary and its statistics sit behind the last message: a file that was not
            # closed has none.
            summary = reader.get_summary()
            closed = None if summary is None or summary.statistics is None else summary.statistics.message_count
        except Exception:  # noqa: BLE001 (a truncated file raises one of several errors)
            closed = None
        print(json.dumps({"profile": header.profile, "library": header.library, "summary_messages": closed}))
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            print(json.dumps({
                "topic": channel.topic, "schema": schema.name, "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding, "log_time": message.log_time,
                "fields": fields(schema.name, decoded),
            }))


if __name__ == "__main__":
    main()
