"""Per-topic digests of a bag's message data, to show that two runs recorded the same numbers.

    python scripts/bag_digest.py BAG.mcap                  print {topic: [count, sha256]} as JSON
    python scripts/bag_digest.py BAG.mcap --against REF.json
                                                           exit 1 naming every topic that differs

Read with `mcap` (not our reader). The digest of a topic hashes its messages' serialized CDR in log
order; the visualizer's topics and /rosout are left out (an observer's output, not the run's data).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys

from mcap.reader import make_reader

SKIPPED_PREFIXES = ("/viz", "/rosout", "/parameter_events")


def digests(path: str) -> dict[str, list]:
    hashes: dict[str, "hashlib._Hash"] = {}
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.topic.startswith(SKIPPED_PREFIXES):
                continue
            hashes.setdefault(channel.topic, hashlib.sha256()).update(message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return {t: [counts[t], hashes[t].hexdigest()] for t in sorted(hashes)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag", help="an .mcap file")
    ap.add_argument("--against", metavar="JSON", help="reference digests; every topic in it must match")
    a = ap.parse_args(argv)
    got = digests(a.bag)
    if not a.against:
        print(json.dumps(got, indent=1))
        return 0
    with open(a.against) as f:
        ref = json.load(f)
    bad = [t for t in ref if got.get(t) != ref[t]]
    for t in bad:
        print(f"{t}: {got.get(t)} != reference {ref[t]}")
    print(f"{len(ref) - len(bad)} of {len(ref)} topics bit-equal")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
