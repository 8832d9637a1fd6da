"""Why recorded FRF features of the random test differ from the exact ones, channel by channel.

For healthy operating conditions of a model on its stand, the features of simulated random
tests (the processing of diagnosis time) are compared with the exact route
(``faulted_features``: the Welch-smoothed model FRF plus the coherence error model), and the
difference ``d = recorded − exact`` of the log10 magnitudes is split into the candidate causes:

* ``sensor noise``: the test of the condition as drawn (noise 1-5 % of the channel's rms);
* ``no noise``: the same test without sensor noise -- what is left is not sensor noise
  (the coherence model predicts zero for it);
* ``no noise, 4x longer``: if ``d`` of the noise-free test shrinks as ``1/sqrt(T)`` it is a
  random error of the finite record (leakage of the response to drive outside each segment,
  the estimated cross-spectra of the uncorrelated drives), if it stays it is a bias;
* ``gain error``: the per-channel common shift of ``d`` (mean over the channel's magnitudes),
  which a calibration error of the sensor would produce, against the residual.

    python benchmarks/diagnosis_feature_error.py [MODEL] [--runs N] [--duration S]

Prints, per channel, the rms of ``d`` (log10) in each band for each variant, the modelled
standard deviation (sensor noise only, and with the leakage residual of
``railrig.diagnosis.frftest.welch_frf_and_leakage``), and the rms of the channel-common
shift.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import railrig as rr
from railrig.diagnosis.faults import Scenario, apply_scenario, sample_conditions
from railrig.diagnosis.features import (
    default_feature_set,
    faulted_features,
    feature_channel,
    features_from_recording,
    select_channels,
    simulate_faulted_run,
)
from railrig.diagnosis.frftest import expected_random_features


def main(model_name: str, runs: int, duration: float, exclude: str) -> None:
    model = rr.load_model(model_name)
    fs = default_feature_set(model, test="random")
    if exclude:
        fs = select_channels(fs, exclude=[exclude])
    inst = fs.instrument(model)
    names = fs.names
    mag = np.array([n.startswith("frf_magnitude") for n in names])
    conds = sample_conditions(runs, seed=7, tolerance=0.0)
    variants = {"sensor noise": (1.0, 1.0), "no noise": (0.0, 1.0), "no noise, 4x longer":
                (0.0, 4.0)}
    d = {v: [] for v in variants}
    sd, sd_noise = [], []
    for k, cond in enumerate(conds):
        for v, (noise_scale, length) in variants.items():
            c = dataclasses.replace(cond, noise=cond.noise * noise_scale)
            fm = apply_scenario(inst, Scenario((), c))
            rec = simulate_faulted_run(fm, fs, duration_s=duration * length, seed=1000 + k)
            ex = faulted_features(fm, fs, duration * length)
            d[v].append(features_from_recording(rec, fs).values - ex.values)
            if v == "sensor noise":
                sd.append(ex["sd"].values)
                sd_noise.append(expected_random_features(fm, fs, duration * length,
                                                         leakage=False)["sd"].values)
        print(f"run {k + 1}/{runs} done", flush=True)
    sd, sd_noise = np.array(sd), np.array(sd_noise)
    D = {v: np.array(x) for v, x in d.items()}
    bands = [f"{b[0]:g}-{b[1]:g}Hz" for b in fs.bands]
    print(f"\n{model_name}: rms of recorded - exact log10 |H| over {runs} healthy tests of "
          f"{duration:g} s (4x: {4 * duration:g} s); sd: the modelled error, sensor noise only "
          "and with the leakage residual")
    print(f"{'channel':30s} {'variant':22s} " + " ".join(f"{b:>9s}" for b in bands)
          + "   common  resid.")
    for c in fs.channels:
        cols = np.array([mag[i] and feature_channel(n) == c for i, n in enumerate(names)])
        for v, x in [("sd, noise only", sd_noise), ("sd, with leakage", sd)] + list(D.items()):
            per_band = []
            for b in bands:
                sel = cols & np.array([n.endswith(b) for n in names])
                per_band.append(float(np.sqrt(np.mean(x[:, sel] ** 2))))
            if v.startswith("sd,"):
                common = resid = float("nan")
            else:
                shift = x[:, cols].mean(axis=1, keepdims=True)
                common = float(np.sqrt(np.mean(shift ** 2)))
                resid = float(np.sqrt(np.mean((x[:, cols] - shift) ** 2)))
            print(f"{c:30s} {v:22s} " + " ".join(f"{p:9.4f}" for p in per_band)
                  + f"  {common:7.4f} {resid:7.4f}")
    print("\nall channels, log10 |H|: rms d (noise) / (no noise) / (no noise, 4x) = "
          + " / ".join(f"{float(np.sqrt(np.mean(D[v][:, mag] ** 2))):.4f}" for v in variants)
          + f"; modelled sd rms {float(np.sqrt(np.mean(sd_noise[:, mag] ** 2))):.4f} "
          f"(noise only), {float(np.sqrt(np.mean(sd[:, mag] ** 2))):.4f} (with leakage)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model", nargs="?", default="coach-on-stand")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--exclude", default="axlebox")
    ns = ap.parse_args()
    main(ns.model, ns.runs, ns.duration, ns.exclude)
