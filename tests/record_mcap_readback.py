"""Independent read-back of an rcmot MCAP recording with the `mcap` package (PyPI).

Usage: record_mcap_readback.py <file.mcap>
Prints JSON: per topic its schema name and encoding, message encoding, message count (from
iterating and from the summary statistics), first/last log time, and whether log times never
go backwards, publish time never exceeds log time, and every rcmot.raw message length fits the
channel's declared layout (header_bytes + n * element_bytes). Exit 1 on a failed check.
"""
import json
import sys

from mcap.reader import make_reader


def main(path):
    out = {}
    ok = True
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        stats = summary.statistics.channel_message_counts if summary and summary.statistics else {}
        last_log = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            t = out.setdefault(channel.topic, {
                "schema": schema.name if schema else "",
                "schema_encoding": schema.encoding if schema else "",
                "message_encoding": channel.message_encoding,
                "count": 0,
                "summary_count": stats.get(channel.id, -1),
                "first_log": message.log_time,
                "last_log": message.log_time,
                "monotonic": True,
                "publish_le_log": True,
                "lengths_fit": True,
            })
            t["count"] += 1
            t["last_log"] = message.log_time
            if message.log_time < last_log.get(channel.id, 0):
                t["monotonic"] = False
            last_log[channel.id] = message.log_time
            if message.publish_time > message.log_time:
                t["publish_le_log"] = False
            if channel.message_encoding == "rcmot.raw":
                hb = int(channel.metadata.get("header_bytes", "0"))
                eb = int(channel.metadata.get("element_bytes", "0"))
                n = len(message.data)
                fits = n == hb if eb == 0 else (n >= hb and (n - hb) % eb == 0)
                if not fits:
                    t["lengths_fit"] = False
    for t in out.values():
        ok = ok and t["monotonic"] and t["lengths_fit"] and t["count"] == t["summary_count"]
    print(json.dumps(out, indent=1, sort_keys=True))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
