"""What bus.guarded's lock costs a publication: ``Publisher.put_bytes`` (lock + closed check +
put) against a bare zenoh publisher's ``put``, same session, same payload, interleaved.

    .venv/bin/python bench/guarded_put.py [--n 200000] [--reps 3]

No subscriber: the figure is the caller's cost per put, what the sim's owner thread pays.
Prints one JSON object with both figures (us per put) and their ratio per repetition.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bus.messages import Ack  # noqa: E402
from bus.pubsub import Publisher  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=200_000)
    p.add_argument("--reps", type=int, default=3)
    args = p.parse_args()
    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(config)
    raw = session.declare_publisher("bench/guarded_put/raw")
    pub = Publisher(session, "bench/guarded_put/guarded", Ack)
    data = Ack(id=1, t=0.0).encode()
    reps = []
    try:
        for _ in range(args.reps):
            t0 = time.perf_counter()
            for _ in range(args.n):
                raw.put(data)
            t1 = time.perf_counter()
            for _ in range(args.n):
                pub.put_bytes(data)
            t2 = time.perf_counter()
            bare, guarded = 1e6 * (t1 - t0) / args.n, 1e6 * (t2 - t1) / args.n
            reps.append({"bare_us": round(bare, 3), "guarded_us": round(guarded, 3),
                         "ratio": round(guarded / bare, 3)})
    finally:
        pub.close()
        raw.undeclare()
        session.close()
    print(json.dumps({"n": args.n, "reps": reps}))


if __name__ == "__main__":
    main()
