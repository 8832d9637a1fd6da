"""The diagnosis evaluation protocol of docs/diagnosis-and-sweeps.md, end to end.

Builds (or reuses, in DIR) the training set and the held-out sets of two vehicle/stand pairs
with `railrig dataset`, then prints `railrig evaluate` for each pair.

    python benchmarks/diagnosis_protocol.py [DIR] [--drive random|track]
        [--heldout-seed SEED] [--heldout-conditions N] [--neural elements|classes]

``--drive random`` (the recommended diagnostic test, the default): every actuator driven by
its own uncorrelated band-limited noise, FRF features.  Every set, the training sets
included, is features of full simulated 120-s random tests (`--features recorded`, the
processing of diagnosis time), the training sets with the same kinds and sizes of scatter as
the held-out sets but their own seeds, so the diagnosers are scored on recordings they never
saw.  1348 simulated tests (about 1 s of one core each), then the evaluations.
``--heldout-seed 201`` builds and scores a second, differently seeded held-out family
against the same training sets; ``--heldout-conditions N`` gives every held-out set N
operating conditions instead of 5 (20: 280 coach damper cases, the size on which an ECE of
0.05 can be shown; files tagged ``-cN``).

The neural diagnoser scored (``--neural elements``, the default) has element outputs and is
trained on the training set plus the pair part of ``diagnosis_doubles.py`` (built here when
missing) and on pairs superposed from the single faults of each operating condition
(``--superpose-pairs``; never the held-out pairs); the fuzzy diagnoser is scored in a second
evaluation on the training set.  ``--neural classes`` scores the softmax over classes
trained on the single faults, with the fuzzy diagnoser in one evaluation (the former
default).

``--drive track``: the track-replay test with band-energy features, every set from simulated
120-s tests (about 1200 simulated tests: 30-60 minutes on one core).

Every step is a command shown in the docs; this script only runs them in order.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# the training set draws the fleet's variability like the held-out sets do (other seeds):
# tolerance classes of every element, damper drift, sensor gain errors, payload, noise
TEST_SCATTER = ["--tolerance", "0.04", "--damper-tolerance", "0.06",
                "--damper-drift=-0.15:0.15", "--gain-error", "0.03"]
TRAIN_SCATTER = {"random": TEST_SCATTER,
                 "track": ["--tolerance", "0.03", "--damper-tolerance", "0.05",
                           "--damper-drift=-0.1:0.1", "--gain-error", "0.02"]}
COMMON = ["--duration", "120", "--no-progress", "--scheduler", "serial"]
# with the random test the drive is measured: sensors on the driven side of the primary
# suspension (axleboxes, pistons, the stand's foundation) add little to it and are left out
EXCLUDE = {"coach-on-stand": ["--exclude-channel", "axlebox"],
           "freight-wagon-hydraulic-stand": ["--exclude-channel", "axlebox|piston|foundation"]}
PAIRS = {
    "coach-on-stand": ["elements.secondary_1L.c[2]+elements.primary_3R.c[2]",
                       "elements.secondary_2R.c[2]+elements.secondary_1R.k[2]",
                       "elements.primary_1L.k[2]+elements.primary_4R.c[2]",
                       "elements.secondary_2L.c[2]+elements.primary_2R.c[2]"],
    "freight-wagon-hydraulic-stand": ["elements.primary_1L.c[2]+elements.primary_2R.c[2]",
                                      "elements.primary_1R.k[2]+elements.primary_2L.c[2]"],
}
SINGLE = {"coach-on-stand": "elements.primary_2L.c[2]",  # one single fault beside the pairs
          "freight-wagon-hydraulic-stand": "elements.primary_1L.c[2]"}


def railrig(*args: str) -> str:
    cmd = [sys.executable, "-m", "railrig.cli", *args]
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def paths(model: str, field: str) -> list[str]:
    import railrig as rr
    from railrig.diagnosis.faults import suspension_paths

    return suspension_paths(rr.load_model(model), (field,), include="^(secondary|primary)",
                            components=(2,))


HELDOUT_CONDITIONS = 5  # operating conditions per held-out set (the sets of the docs' tables)


def family(base: int, conditions: int = HELDOUT_CONDITIONS) -> str:
    """File-name tag of a held-out family: ``-sSEED`` unless the seed is 101, ``-cN`` unless
    the sets have the default number of operating conditions."""
    return ("" if base == 101 else f"-s{base}") + (
        "" if conditions == HELDOUT_CONDITIONS else f"-c{conditions}")


def build(model: str, d: Path, drive: str, base: int = 101,
          conditions: int = HELDOUT_CONDITIONS) -> list[Path]:
    """The training set and the held-out sets of seeds ``base``, ``base + 1``, ``base + 2``
    with ``conditions`` operating conditions each (file names tagged by :func:`family`)."""
    tag = "" if drive == "track" else "-random"
    fam = family(base, conditions)
    out = {k: d / f"{model}{tag}-{k}{'' if k == 'train' else fam}.nc"
           for k in ("train", "dampers", "springs", "doubles")}
    if drive == "track":
        train_opts = ["--features", "recorded", "--conditions", "10"]
        test_opts = ["--features", "recorded"]
    else:
        # trained on simulated recordings, processed like the held-out tests
        train_opts = ["--drive", "random", "--features", "recorded", "--conditions", "16",
                      *EXCLUDE[model]]
        test_opts = ["--drive", "random", "--features", "recorded", *EXCLUDE[model]]
    jobs = {
        "train": ["--preset", "vertical-suspension", "--healthy", "3",
                  "--severities", "0.3:0.8", "--draws", "2", "--seed", "1",
                  *TRAIN_SCATTER[drive]],
        "dampers": ["--candidates", *paths(model, "c"), "--conditions", str(conditions),
                    "--healthy", "2", "--severities", "0.5", "--seed", str(base), *TEST_SCATTER],
        "springs": ["--candidates", *paths(model, "k"), "--conditions", str(conditions),
                    "--healthy", "0", "--severities", "0.7", "--seed", str(base + 1),
                    *TEST_SCATTER],
        "doubles": ["--candidates", SINGLE[model], "--conditions", str(conditions),
                    "--healthy", "0", "--severities", "0.5", "--seed", str(base + 2),
                    *TEST_SCATTER,
                    *[a for p in PAIRS[model] for a in ("--pair", p)]],
    }
    for kind, args in jobs.items():
        if not out[kind].exists():
            extra = train_opts if kind == "train" else test_opts
            railrig("dataset", model, *args, *extra, *COMMON, "-o", str(out[kind]))
    return [out[k] for k in ("train", "dampers", "springs", "doubles")]


def evaluate(train: Path, tests: list[Path], opts: list[str], plot: Path) -> None:
    print(f"$ railrig evaluate {train.name} " + " ".join(f"--test {t.name}" for t in tests)
          + "".join(f" {o}" for o in opts) + f" --plot {plot.name}")
    print(railrig("evaluate", str(train), *[a for t in tests for a in ("--test", str(t))],
                  *opts, "--plot", str(plot)))


def main(d: Path, drive: str, base: int = 101, build_only: bool = False,
         conditions: int = HELDOUT_CONDITIONS, neural: str = "elements") -> None:
    d.mkdir(parents=True, exist_ok=True)
    for model in PAIRS:
        train, *tests = build(model, d, drive, base, conditions)
        if build_only:
            continue
        fam = family(base, conditions)
        plot = d / f"{model}{'' if drive == 'track' else '-random'}{fam}-reliability.png"
        if drive == "track":
            evaluate(train, tests, [], plot)
            continue
        # three networks and three calibration folds keep the run within its budget
        opts = ["--members", "3", "--folds", "3"]
        if neural == "classes":
            evaluate(train, tests, opts, plot)
            continue
        # the neural diagnoser that meets the targets: element outputs trained with the pair
        # part of diagnosis_doubles.py and pairs superposed from the single faults (never
        # the held-out pairs); the fuzzy diagnoser on the training set as before
        from diagnosis_doubles import build as build_pair_part

        pair_train, _ = build_pair_part(model, d)
        evaluate(pair_train, tests, [*opts, "--diagnoser", "neural", "--neural-output",
                                     "elements", "--superpose-pairs"],
                 plot.with_name(plot.stem + "-neural.png"))
        evaluate(train, tests, ["--diagnoser", "fuzzy", "--folds", "3"],
                 plot.with_name(plot.stem + "-fuzzy.png"))


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", nargs="?", default="/tmp/railrig-protocol",
                    help="where the datasets are built (reused when present)")
    ap.add_argument("--drive", choices=("random", "track"), default="random",
                    help="the stand test (default random)")
    ap.add_argument("--heldout-seed", type=int, default=101, metavar="SEED",
                    help="first seed of the held-out family (default 101; the sets use SEED, "
                    "SEED+1, SEED+2)")
    ap.add_argument("--heldout-conditions", type=int, default=HELDOUT_CONDITIONS, metavar="N",
                    help="operating conditions per held-out set (default "
                    f"{HELDOUT_CONDITIONS}: 70 coach damper cases; 20 gives 280, enough to "
                    "show an ECE of 0.05, whose sampling null is ~0.05-0.1 on 70 cases)")
    ap.add_argument("--neural", choices=("elements", "classes"), default="elements",
                    help="random test: the neural diagnoser scored (default 'elements': "
                    "element outputs trained with the pair part of diagnosis_doubles.py and "
                    "superposed pairs, which meets the targets; 'classes': the softmax over "
                    "classes trained on single faults, with the fuzzy diagnoser in one run)")
    ap.add_argument("--build-only", action="store_true", help="build the sets, do not evaluate")
    ns = ap.parse_args()
    if ns.heldout_conditions < 1:
        ap.error(f"--heldout-conditions must be at least 1, got {ns.heldout_conditions}")
    main(Path(ns.dir), ns.drive, ns.heldout_seed, ns.build_only, ns.heldout_conditions,
         ns.neural)
