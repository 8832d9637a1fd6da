"""The quick check a new user makes: a training set over a few vertical dampers and springs of
a library vehicle on its stand, both diagnosers trained with the defaults of ``railrig
train``, then new faulty runs with ``railrig fault-run`` (dampers at 50 % of their value,
springs at 70 %) with payload, speed, sensor noise, seed and parameter scatter of their own,
each diagnosed with ``railrig diagnose --format json``.

Usage::

    python benchmarks/diagnosis_quick_check.py DIR [--model power-car-hydraulic-stand]

Prints one line per run and diagnoser (the fault, the first suspect, its confidence, whether
the diagnoser called the run unknown) and the counts of right first suspects.  Everything is
the documented command line: the recommended diagnostic random test (``--drive random``,
``--features recorded``), the driven-side channels left out (axleboxes, pistons, the stand's
foundation), the training scatter of the protocol (``benchmarks/diagnosis_protocol.py``).
About 1–2 s of one core per simulated 120-s test.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

CANDIDATES = ["elements.secondary_1L.c[2]", "elements.secondary_2R.c[2]",
              "elements.primary_1L.c[2]", "elements.primary_3R.c[2]",
              "elements.primary_2L.k[2]", "elements.secondary_1R.k[2]"]
SCATTER = ["--tolerance", "0.04", "--damper-tolerance", "0.06", "--gain-error", "0.03"]
EXCLUDE = "axlebox|piston|foundation"


def railrig(*args: str) -> str:
    cmd = [sys.executable, "-m", "railrig.cli", *args]
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--model", default="power-car-hydraulic-stand")
    ap.add_argument("--runs", type=int, default=10, help="faulty runs (default 10)")
    ap.add_argument("--exclude", default=EXCLUDE,
                    help=f"channels left out (regular expression; default {EXCLUDE!r})")
    args = ap.parse_args()
    d = args.dir
    d.mkdir(parents=True, exist_ok=True)
    tag = "" if args.exclude == EXCLUDE else "-" + "".join(c for c in args.exclude
                                                           if c.isalnum())
    train = d / f"{args.model}-quick{tag}-train.nc"
    if not train.exists():
        railrig("dataset", args.model, "--candidates", *CANDIDATES, "--conditions", "10",
                "--healthy", "3", "--severities", "0.3:0.8", "--draws", "2", "--seed", "1",
                "--drive", "random", "--features", "recorded", "--exclude-channel",
                args.exclude, *SCATTER,
                "--damper-drift=-0.15:0.15", "--duration", "120", "--no-progress",
                "-o", str(train))
    stem = d / f"{args.model}-quick{tag}"
    out = railrig("train", str(train), "--split", "1,0,0", "--repeats", "0", "-o", str(stem))
    print(f"$ railrig train {train.name} --split 1,0,0 --repeats 0 -o {stem.name}")
    print("\n".join(line for line in out.splitlines() if line.startswith((
        "calibrated", "not calibrated", "the model says", "groups the model says"))))
    right = {"neural": 0, "fuzzy": 0}
    unknown = {"neural": 0, "fuzzy": 0}
    print(f"{'fault':34s} {'diagnoser':9s} {'first suspect':22s} confidence  unknown")
    for i in range(1, args.runs + 1):
        path = CANDIDATES[(i - 1) % len(CANDIDATES)]
        factor = "0.5" if path.endswith(".c[2]") else "0.7"
        run = d / f"{args.model}-quick{tag}-run{i}.nc"
        railrig("fault-run", args.model, "--drive", "random", "--fault", f"{path}={factor}",
                "--diagnoser", f"{stem}.neural.pkl", "--payload", str((i * 1700) % 9000),
                "--speed", str(22 + (i * 7) % 28), "--noise", f"0.0{1 + i % 4}",
                "--seed", str(500 + i), *SCATTER, "--damper-drift", "0.08",
                "--duration", "120", "-o", str(run))
        for kind, ext in (("neural", "pkl"), ("fuzzy", "json")):
            doc = json.loads(railrig("diagnose", str(run), "--diagnoser",
                                     f"{stem}.{kind}.{ext}", "--format", "json"))
            best = doc["suspects"][0]
            ok = best["label"] == path.removeprefix("elements.")
            right[kind] += ok
            unknown[kind] += bool(doc["unknown"])
            print(f"{path + '=' + factor:34s} {kind:9s} {best['label']:22s} "
                  f"{best['confidence']:10.3f}  {'yes' if doc['unknown'] else 'no'}"
                  f"{'' if ok else '  WRONG'}")
    for kind in right:
        print(f"{kind}: {right[kind]} of {args.runs} first suspects right, "
              f"{unknown[kind]} called unknown")


if __name__ == "__main__":
    main()
