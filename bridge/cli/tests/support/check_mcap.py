"""Reads a handsim MCAP log with the independent Python `mcap` reader (CRCs validated) and
prints what the Rust tests assert on, as one JSON object.

usage: check_mcap.py full FILE     # a complete log: summary, metadata, attachments, counts
       check_mcap.py stream FILE   # a possibly truncated log: messages until the first error
"""

import json
import sys

from mcap.reader import NonSeekingReader, make_reader


def full(path):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        counts = {}
        first_json = {}
        for _schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.message_encoding == "json" and channel.topic not in first_json:
                first_json[channel.topic] = json.loads(message.data)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [
            {"name": a.name, "media_type": a.media_type, "size": len(a.data)} for a in reader.iter_attachments()
        ]
        return {
            "counts": counts,
            "schemas": {s.name: s.encoding for s in summary.schemas.values()},
            "encodings": {c.topic: c.message_encoding for c in summary.channels.values()},
            "metadata": metadata,
            "attachments": attachments,
            "chunks": len(summary.chunk_indexes),
            "first_json": first_json,
        }


def stream(path):
    count, error = 0, None
    with open(path, "rb") as f:
        try:
            for record in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                count += 1
        except Exception as e:  # the truncated tail
            error = f"{type(e).__name__}: {e}"
    return {"messages": count, "error": error}


if __name__ == "__main__":
    mode, path = sys.argv[1], sys.argv[2]
    print(json.dumps({"full": full, "stream": stream}[mode](path)))
