"""Novel yet faithful: SOM patterns against replayed samples and a Gaussian HMM, judged on held-out sequences.

Exact features of synthesized falls are split into training and held-out sequences. Three sources generate
motion from the training sequences:
  som     leafusd learn's patterns, played at their pace (frames_per_neuron), i.e. resampled to capture frames;
  replay  the training sequences themselves, played back;
  hmm     a Gaussian HMM (hmmlearn, full covariance) fitted to the training sequences, sampled.
For each source it prints, in normalised feature units (the held-out std per dimension):
  fidelity  |mean - held-out mean| and |std - held-out std| per feature, and the dominant frequency of dx and
            theta (cycles per capture frame, median over sequences) against the held-out sequences';
  smoothness the mean frame-to-frame change, against the held-out sequences';
  novelty   the distance from each generated sequence to the nearest training sequence (mean frame-to-frame
            distance at the best alignment), median;
  diversity the same distance between generated sequences, median over pairs.
Then, for start radii from 0.5 to 40 neurons: the paper's claim about sigma (leafusd.learn.sigma_metrics), and
each pattern's mean step from neuron to neuron over that of its own training sequences resampled to its length
(leafusd.learn.step_ratios; a map that fell apart into units in random order steps several times as far).

    python bench/learn_quality.py [--clips 70] [--held-out 20] [--networks 50] [--seed 99]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from leafusd import learn, som, synth
from leafusd.features import recentre_theta
from leafusd.learn import DIMS


def as_array(s: dict) -> np.ndarray:
    a = learn.pattern_array(s)
    a[:, 0] = recentre_theta(a[:, 0])
    return a


def paced(pattern: dict) -> np.ndarray:
    """A pattern resampled from neurons to capture frames at its own pace."""
    a = learn.pattern_array(pattern)
    f = pattern["frames_per_neuron"]
    pos = np.arange(0.0, len(a) - 1, 1.0 / f)
    return np.stack([np.interp(pos, np.arange(len(a)), a[:, j]) for j in range(a.shape[1])], axis=1)


def aligned_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean frame-to-frame distance of the shorter sequence slid along the longer, at the best offset."""
    if len(a) > len(b):
        a, b = b, a
    windows = np.lib.stride_tricks.sliding_window_view(b, (len(a), b.shape[1]))[:, 0]
    return float(np.linalg.norm(windows - a[None], axis=2).mean(axis=1).min())


def dominant_frequency(v: np.ndarray) -> float:
    v = v - v.mean()
    spec = np.abs(np.fft.rfft(v, n=512))
    spec[0] = 0.0
    return float(np.argmax(spec) / 512.0)


def report(name: str, seqs: list[np.ndarray], held: list[np.ndarray], train: list[np.ndarray],
           scale: np.ndarray) -> None:
    h_all, s_all = np.concatenate(held), np.concatenate(seqs)
    mean_err = np.abs(s_all.mean(axis=0) - h_all.mean(axis=0)) / scale
    std_err = np.abs(s_all.std(axis=0) - h_all.std(axis=0)) / scale
    freq = {j: (np.median([dominant_frequency(s[:, j]) for s in seqs]),
                np.median([dominant_frequency(s[:, j]) for s in held])) for j in (0, 3)}
    norm = [s / scale for s in seqs]
    train_n = [t / scale for t in train]
    novelty = np.median([min(aligned_distance(s, t) for t in train_n) for s in norm])
    pairs = [aligned_distance(norm[i], norm[j]) for i in range(len(norm)) for j in range(i + 1, len(norm))]
    rough = np.median([np.linalg.norm(np.diff(s, axis=0), axis=1).mean() for s in norm])
    rough_held = np.median([np.linalg.norm(np.diff(h / scale, axis=0), axis=1).mean() for h in held])
    print(f"\n{name}: {len(seqs)} sequences, {np.median([len(s) for s in seqs]):.0f} frames (median)")
    print("  fidelity |mean error| " + "  ".join(f"{d} {e:.3f}" for d, e in zip(DIMS, mean_err, strict=True)))
    print("           |std error|  " + "  ".join(f"{d} {e:.3f}" for d, e in zip(DIMS, std_err, strict=True)))
    print(f"  dominant frequency dx {freq[3][0]:.4f} (held-out {freq[3][1]:.4f}), "
          f"theta {freq[0][0]:.4f} (held-out {freq[0][1]:.4f}) cycles/frame")
    print(f"  smoothness: frame-to-frame change {rough:.3f} (held-out {rough_held:.3f})")
    print(f"  novelty (to nearest training sequence) {novelty:.3f}   diversity (between generated) "
          f"{np.median(pairs):.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", type=int, default=70)
    ap.add_argument("--held-out", type=int, default=20)
    ap.add_argument("--networks", type=int, default=50)
    ap.add_argument("--seed", type=int, default=99)
    args = ap.parse_args()
    t0 = time.perf_counter()
    doc = synth.truth_features(clips=args.clips, seed=args.seed)
    train_doc = {**doc, "sequences": doc["sequences"][args.held_out:]}
    held = [as_array(s) for s in doc["sequences"][: args.held_out]]
    train = [as_array(s) for s in train_doc["sequences"]]
    scale = np.concatenate(held).std(axis=0)
    print(f"{args.clips} synthesized falls ({time.perf_counter() - t0:.1f} s): {len(train)} to train on, "
          f"{len(held)} held out; units: held-out std per feature")

    t = time.perf_counter()
    learned = learn.learn(train_doc, networks=args.networks, seed=args.seed)
    patterns = learned["patterns"]
    print(f"leafusd learn: {len(patterns)} patterns in {time.perf_counter() - t:.1f} s")
    chain = learn.step_ratios(learned, train_doc)
    print(f"  step from neuron to neuron over the own samples' (resampled): median {np.median(chain):.2f}, "
          f"worst {chain.max():.2f}")
    som_seqs = [paced(p) for p in patterns]
    for s in som_seqs:
        s[:, 0] = recentre_theta(s[:, 0])

    try:
        from hmmlearn.hmm import GaussianHMM
    except ImportError:
        raise SystemExit("the HMM peer needs hmmlearn: pip install hmmlearn==0.3.3") from None
    t = time.perf_counter()
    mean, std = np.concatenate(train).mean(axis=0), np.concatenate(train).std(axis=0)
    hmm = GaussianHMM(n_components=8, covariance_type="full", n_iter=100, random_state=args.seed)
    hmm.fit((np.concatenate(train) - mean) / std, lengths=[len(s) for s in train])
    length = int(np.median([len(s) for s in train]))
    hmm_seqs = [hmm.sample(length, random_state=args.seed + i)[0] * std + mean for i in range(args.networks)]
    print(f"hmmlearn GaussianHMM (8 states): fitted and sampled in {time.perf_counter() - t:.1f} s")

    report("som (leafusd patterns, paced)", som_seqs, held, train, scale)
    report("replay (training sequences)", train, held, train, scale)
    report("hmm (Gaussian HMM samples)", hmm_seqs, held, train, scale)
    report("held-out vs training (reference)", held, held, train, scale)

    print("\nthe paper's claim about sigma (16 networks of 40 neurons, same training sequences; see "
          "leafusd.learn.sigma_metrics), and the step ratio (leafusd.learn.step_ratios)")
    centre, spread_scale = np.concatenate(train).mean(axis=0), np.concatenate(train).std(axis=0)
    by_id = {s["id"]: s for s in train_doc["sequences"]}
    print(f"  {'sigma':>6} {'spread':>8} {'to_average':>11} {'follow':>8} {'step median':>12} {'step worst':>11}")
    for sigma in (0.5, 1.5, 5.0, 15.0, 40.0):
        out = learn.learn(train_doc, networks=16, neurons=40, steps=4000, sigma=sigma, seed=args.seed)
        pats = [learn.pattern_array(p) for p in out["patterns"]]
        own = [learn.training_matrix({"sequences": [by_id[i] for i in p["sources"]]})[0] for p in out["patterns"]]
        m = learn.sigma_metrics(pats, own, spread_scale, centre)
        r = learn.step_ratios(out, train_doc)
        print(f"  {sigma:6.1f} {m['spread']:8.3f} {m['to_average']:11.3f} {m['follow']:8.3f} "
              f"{np.median(r):12.2f} {r.max():11.2f}")
    print("  large sigma: patterns close to the average and to each other; small sigma: they follow the samples")
    print(f"  (sigma never falls below leafusd.som.SIGMA_FLOOR = {som.SIGMA_FLOOR:.4f} neurons)")


if __name__ == "__main__":
    main()
