"""The neural diagnoser on double faults it never saw: softmax classes against element outputs.

Uses the datasets of ``benchmarks/diagnosis_protocol.py DIR`` (random test) and adds, per
vehicle/stand pair:

* a **pair part** of the training set: a seeded random subset of all pairs of candidates
  (none of the held-out pairs), both elements at 55 % lost, exact features plus the
  coherence error model and the training set's error floor, 16 operating conditions of their
  own (seed 2) with the training scatter; merged with the training set into
  ``MODEL-random-pairtrain.nc``;
* a **new held-out doubles set** ``MODEL-random-newdoubles.nc``: other seeded random pairs
  (none in training, none in the protocol's doubles set), 50 % + 50 % lost, 3 operating
  conditions (seed 104) with the held-out scatter, every case a full simulated 120-s random
  test (recorded features).

Then ``railrig evaluate`` of the neural ensemble (3 networks, 3 folds) on the protocol's
held-out sets and the new doubles: the softmax over classes trained on single faults, the
softmax trained with the pair part, the element outputs trained with the pair part, and the
element outputs trained with the pair part and pairs superposed from the single faults of
each operating condition (``--superpose-pairs``; never the held-out pairs) — the protocol's
neural diagnoser.

    python benchmarks/diagnosis_doubles.py [DIR]
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

MODELS = {"coach-on-stand": (48, 10), "freight-wagon-hydraulic-stand": (12, 6)}  # pairs
# the scatter of benchmarks/diagnosis_protocol.py's random-test sets (training and held-out
# sets draw the same kinds and sizes, with their own seeds)
TEST_SCATTER = dict(tolerance=0.04, damper_tolerance=0.06, damper_drift=(-0.15, 0.15),
                    gain_error=0.03)
TRAIN_SCATTER = TEST_SCATTER


def railrig(*args: str) -> str:
    cmd = [sys.executable, "-m", "railrig.cli", *args]
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def _labels_as_objects(ds):
    # variable-length labels: a fixed-width string coordinate would cut "a+b" to the width
    # of the single-fault labels when the two sets are joined
    return ds.assign_coords(label=("case", np.array([str(v) for v in ds["label"].values],
                                                    object)))


def build(model_name: str, d: Path) -> tuple[Path, Path]:
    import xarray as xr

    from railrig.diagnosis import build_dataset, load_dataset, save_dataset
    from railrig.diagnosis.dataset import card_of, feature_set_of, model_of

    n_train, n_new = MODELS[model_name]
    out_train = d / f"{model_name}-random-pairtrain.nc"
    out_new = d / f"{model_name}-random-newdoubles.nc"
    train = load_dataset(d / f"{model_name}-random-train.nc")
    held = load_dataset(d / f"{model_name}-random-doubles.nc")
    card = card_of(train)
    model, fs = model_of(train), feature_set_of(train)
    held_pairs = {frozenset(p) for p in card_of(held)["pairs"]}
    pairs = [tuple(sorted(p)) for p in itertools.combinations(card["candidates"], 2)
             if frozenset(p) not in held_pairs]
    order = np.random.default_rng([2026, 12, 17]).permutation(len(pairs))
    train_pairs = [pairs[i] for i in order[:n_train]]
    new_pairs = [pairs[i] for i in order[n_train:n_train + n_new]]
    print(f"{model_name}: {len(pairs) + len(held_pairs)} pairs of {len(card['candidates'])} "
          f"candidates; {len(held_pairs)} in the protocol's doubles set, {n_train} in "
          f"training, {n_new} in the new doubles set")
    if not out_train.exists():
        part = build_dataset(model, candidates=[train_pairs[0][0]], n_conditions=16,
                             severities=(0.55,), per_severity=False, healthy=0,
                             pairs=train_pairs, feature_set=fs, features="exact",
                             duration_s=card["duration_s"], seed=2, **TRAIN_SCATTER)
        part = part.isel(case=np.flatnonzero(["+" in str(v) for v in part["label"].values]))
        part = part.assign_coords(group=part["group"] + int(train["group"].max()) + 1)
        a, b = _labels_as_objects(train), _labels_as_objects(part)
        merged = xr.concat([a.drop_vars([c for c in a.coords if c not in b.coords]),
                            b.drop_vars([c for c in b.coords if c not in a.coords])], dim="case")
        merged = merged.assign_coords(case=np.arange(merged.sizes["case"]))
        labels = [str(v) for v in merged["label"].values]
        card.update(labels={k: labels.count(k) for k in sorted(set(labels))},
                    pairs=[list(p) for p in train_pairs], n_cases=len(labels),
                    extra={"pair part": f"{n_train} seeded random pairs at 55 % + 55 % lost, "
                           "16 operating conditions of their own (seed 2), exact features"})
        merged.attrs = dict(train.attrs, data_card=json.dumps(card))
        save_dataset(merged, out_train)
    if not out_new.exists():
        new = build_dataset(model, candidates=[new_pairs[0][0]], n_conditions=3,
                            severities=(0.5,), per_severity=False, healthy=0, pairs=new_pairs,
                            feature_set=fs, features="recorded", duration_s=card["duration_s"],
                            seed=104, **TEST_SCATTER)
        save_dataset(new, out_new)
    return out_train, out_new


def main(d: Path, families: list[str], elements_only: bool) -> None:
    for model_name in MODELS:
        pair_train, new = build(model_name, d)
        tests = [d / f"{model_name}-random-{k}{fam}.nc" for fam in families
                 for k in ("dampers", "springs", "doubles")]
        tests.append(new)
        runs = [("softmax over classes, single faults only",
                 d / f"{model_name}-random-train.nc", "classes"),
                ("softmax over classes, with the pair part", pair_train, "classes"),
                ("element outputs, with the pair part", pair_train, "elements"),
                ("element outputs, with the pair part and superposed pairs", pair_train,
                 "elements+")]
        if elements_only:
            runs = runs[-1:]
        for title, train, output in runs:
            args = [str(train), *[a for t in tests for a in ("--test", str(t))],
                    "--diagnoser", "neural", "--neural-output", output.rstrip("+"),
                    *(["--superpose-pairs"] if output.endswith("+") else []), "--members",
                    "3", "--folds", "3"]
            print(f"# {title}")
            print(f"$ railrig evaluate {train.name} " + " ".join(
                f"--test {t.name}" for t in tests) + " " + " ".join(args[len(tests) * 2 + 1:]))
            print(railrig("evaluate", *args))


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", nargs="?", default="/tmp/railrig-protocol",
                    help="the datasets of benchmarks/diagnosis_protocol.py (random test)")
    ap.add_argument("--heldout-seed", type=int, action="append", metavar="SEED",
                    help="first seed of a held-out family of diagnosis_protocol.py to score "
                    "(repeatable; default 101)")
    ap.add_argument("--elements-only", action="store_true",
                    help="only the element outputs with the pair part and superposed pairs")
    ap.add_argument("--heldout-conditions", type=int, action="append", metavar="N",
                    help="operating conditions of the held-out families to score (repeatable, "
                    "each with every --heldout-seed; default 5)")
    ns = ap.parse_args()
    from diagnosis_protocol import family

    main(Path(ns.dir), [family(b, c) for c in ns.heldout_conditions or [5]
                        for b in ns.heldout_seed or [101]], ns.elements_only)
