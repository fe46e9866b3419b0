"""Pattern generation: the paper's SOM training, orientation, the sigma claim, determinism, bad input."""

import functools
import json

import cv2
import numpy as np
import pytest

from leafusd import learn, som, synth
from leafusd.errors import InputError
from leafusd.features import recentre_theta
from leafusd.files import jsonio, schema

from .conftest import ROOT, run_cli

MAPLE = ROOT / "samples" / "features" / "maple_small.json"


@pytest.fixture(scope="module")
def samples() -> dict:
    """Exact features of 12 synthesized falls (no frames rendered)."""
    return synth.truth_features(clips=12, seed=4321)


@pytest.fixture(scope="module")
def features_file(samples, tmp_path_factory):
    path = tmp_path_factory.mktemp("learn") / "features.json"
    jsonio.write(path, samples, "leafusd.features")
    return path


@pytest.mark.slow
def test_patterns_validate_and_keep_what_later_stages_need(samples):
    doc = learn.learn(samples, networks=12, neurons=40, steps=3000, subset=3, sigma=(2.0, 8.0), seed=1)
    schema.validate(doc, "leafusd.patterns")
    assert doc["fps"] == 125.0 and doc["frame_size"] == [480, 420]
    assert doc["pixel_size"] == samples["pixel_size"]
    ids = {s["id"] for s in samples["sequences"]}
    for p in doc["patterns"]:
        assert len(p["sources"]) == 3 and set(p["sources"]) <= ids
        assert 2.0 <= p["sigma"] <= 8.0
        assert all(len(p[k]) == 40 for k in learn.DIMS)
        assert np.mean(p["dy"]) > 0  # a falling object
        assert p["direction"] >= 0 and p["frames_per_neuron"] > 0
    # patterns are in feature units: within the range of the samples they learned from
    all_l1 = np.concatenate([s["l1"] for s in samples["sequences"]])
    for p in doc["patterns"]:
        assert all_l1.min() - 1 <= min(p["l1"]) and max(p["l1"]) <= all_l1.max() + 1
    rest = doc["rest_size"]
    assert np.percentile(all_l1, 90) <= rest[0] <= all_l1.max()


@pytest.mark.slow
def test_more_patterns_than_samples_and_all_different(samples):
    doc = learn.learn(samples, networks=30, neurons=30, steps=2000, seed=2)
    arrays = [learn.pattern_array(p) for p in doc["patterns"]]
    assert len(arrays) > len(samples["sequences"])
    dists = [np.abs(a - b).max() for i, a in enumerate(arrays) for b in arrays[i + 1:]]
    assert min(dists) > 1e-3


@pytest.mark.parametrize("sigma", ["3:15", "0.5"])  # 0.5: every step at the floor
@pytest.mark.slow
def test_same_seed_same_bytes_other_seed_other_patterns(features_file, tmp_path, sigma):
    outs = []
    for name, seed in (("a", "5"), ("b", "5"), ("c", "6")):
        out = tmp_path / f"{name}.json"
        r = run_cli("learn", str(features_file), "-o", str(out), "--networks", "6", "--neurons", "30",
                    "--steps", "2000", "--seed", seed, "--sigma", sigma, "--quiet")
        assert r.returncode == 0, r.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] and outs[0] != outs[2]


def test_orientation_runs_forward_in_time():
    # Sequences whose features all ramp up in time: a forward pattern ramps up along its neurons.
    rng = np.random.default_rng(0)
    seqs = []
    for i in range(6):
        t = np.linspace(0, 1, 60)
        v = {k: (10 + 20 * t + rng.normal(0, 0.3, 60)).tolist() for k in ("theta", "l1", "l2")}
        cx = np.cumsum(1 + t)
        cy = np.cumsum(2 + 3 * t)
        seqs.append({"id": f"s{i}", "source": "x", "frame_size": [480, 420], "frames": list(range(60)),
                     "cx": cx.tolist(), "cy": cy.tolist(), **v, "dx": np.gradient(cx).tolist(),
                     "dy": np.gradient(cy).tolist()})
    doc = {"format": "leafusd.features", "version": 1, "fps": 125.0, "sequences": seqs}
    out = learn.learn(doc, networks=10, neurons=20, steps=3000, sigma=3.0, seed=3)
    for p in out["patterns"]:
        assert p["l1"][-1] > p["l1"][0] and np.mean(np.diff(p["theta"])) > 0
        assert p["direction"] > 0.5


@pytest.mark.slow
def test_sigma_claim(samples):
    """Large sigma: patterns near the average and alike. Small sigma: patterns follow their own samples.
    The small start decays onto the floor (1.5 x 0.25 < 0.85), so this holds with the floor in force."""
    assert 1.5 * 0.25 < som.SIGMA_FLOOR
    train, _, _, _ = learn.training_matrix(samples)
    centre, scale = train.mean(axis=0), train.std(axis=0)
    metrics = {}
    for sigma in (1.5, 40.0):  # start radius: a few neurons, or the whole 40-neuron line
        doc = learn.learn(samples, networks=16, neurons=40, steps=4000, sigma=sigma, seed=7)
        by_id = {s["id"]: s for s in samples["sequences"]}
        patterns = [learn.pattern_array(p) for p in doc["patterns"]]
        own = [learn.training_matrix({"sequences": [by_id[i] for i in p["sources"]]})[0] for p in doc["patterns"]]
        metrics[sigma] = learn.sigma_metrics(patterns, own, scale, centre)
    small, large = metrics[1.5], metrics[40.0]
    assert large["spread"] < 0.7 * small["spread"]
    assert large["to_average"] < 0.7 * small["to_average"]
    assert small["follow"] < 0.7 * large["follow"]


@pytest.fixture(scope="module")
def maple() -> dict:
    """The shipped features file (samples/features/maple_small.json: 12 synthesized maple falls, seed 2026)."""
    return jsonio.read(MAPLE, "leafusd.features")


CHAIN = dict(networks=24, neurons=60, steps=4000, seed=0)  # the measurement: 24 x 60 neurons x 4,000 steps


@pytest.mark.parametrize("sigma", [0.5, 1.0, 3.0, 15.0])
@pytest.mark.parametrize("data", ["samples", "maple"])
def test_patterns_step_like_their_samples_at_every_sigma(request, data, sigma):
    """A pattern is one chain, not k-means units in random order: neuron to neuron, it steps at most 3x as far as
    its own training sequences do once resampled to its length (normalised feature units)."""
    features = request.getfixturevalue(data)
    doc = learn.learn(features, sigma=sigma, **CHAIN)
    ratios = learn.step_ratios(doc, features)
    assert ratios.shape == (24,)
    assert ratios.max() <= 3.0, (sigma, np.round(ratios, 2))


@pytest.mark.slow
def test_without_the_floor_small_sigma_breaks_the_chain(samples, maple, monkeypatch):
    """The check above can fail: with the unfloored schedule (sigma 0.5 -> 0.125), the maps fall apart."""
    monkeypatch.setattr(som, "train_networks", functools.partial(som.train_networks, sigma_floor=0.0))
    for features in (samples, maple):
        ratios = learn.step_ratios(learn.learn(features, sigma=0.5, **CHAIN), features)
        assert np.sum(ratios > 3.0) >= 12, np.round(ratios, 2)


def test_step_ratio_of_a_sample_against_itself_is_one(maple):
    seq = maple["sequences"][0]
    train, _, _, _ = learn.training_matrix({"sequences": [seq]})
    mean, std = train.mean(axis=0), train.std(axis=0)
    a = learn.resample(train, 40)
    pattern = {"id": "p", "sources": [seq["id"]], **{k: a[:, j].tolist() for j, k in enumerate(learn.DIMS)}}
    doc = {"training": {"mean": mean.tolist(), "std": std.tolist()}, "patterns": [pattern]}
    assert learn.step_ratios(doc, maple) == pytest.approx([1.0], rel=1e-12)
    jumbled = {**pattern, **{k: a[np.random.default_rng(0).permutation(40), j].tolist()
                             for j, k in enumerate(learn.DIMS)}}
    assert learn.step_ratios({**doc, "patterns": [jumbled]}, maple)[0] > 3.0  # the same values in random order


def _pixels_of(img: np.ndarray, rgb: np.ndarray) -> int:
    """Pixels of ``img`` (RGB) within 2 levels of the colour ``rgb`` (0-255)."""
    return int(np.count_nonzero(np.abs(img.astype(np.int16) - rgb.round()).max(axis=2) <= 2))


@pytest.mark.slow
def test_plot_draws_features_and_patterns(features_file, samples, tmp_path):
    import matplotlib

    patterns = tmp_path / "p.json"
    assert run_cli("learn", str(features_file), "-o", str(patterns), "--networks", "4", "--neurons", "20",
                   "--steps", "500", "--quiet").returncode == 0
    learned = len(jsonio.read(patterns, "leafusd.patterns")["patterns"])
    # plot_file draws the first 8 series, coloured viridis(0 ... 0.9) in order
    for src, extra, curves in ((features_file, [], min(8, len(samples["sequences"]))),
                               (patterns, ["--samples", str(features_file)], learned)):
        png = tmp_path / f"{src.stem}.png"
        r = run_cli("plot", str(src), "-o", str(png), *extra)
        assert r.returncode == 0, r.stderr
        img = cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB)
        # a 15 x 8 in figure at 100 dpi, on a 2 x 6 grid: theta, L1, L2 above and dx, dy below in the left
        # half (one 250 x 400 px cell each, the sixth empty), the (theta, L1, L2) space in the right half
        assert img.shape == (800, 1500, 3)
        colours = matplotlib.colormaps["viridis"](np.linspace(0, 0.9, curves))[:, :3] * 255
        panels = {"theta": img[:400, :250], "l1": img[:400, 250:500], "l2": img[:400, 500:750],
                  "dx": img[400:, :250], "dy": img[400:, 250:500], "space": img[:, 750:]}
        # each series' curve in each panel (a curve across a panel is a few hundred pixels of its colour); a
        # different number of curves would have other colours, all but the first and the last
        for name, panel in panels.items():
            assert min(_pixels_of(panel, c) for c in colours) >= 20, (src.name, name)
        assert max(_pixels_of(img[400:, 500:750], c) for c in colours) == 0


# ------------------------------------------------------------------------------------------- bad input
@pytest.mark.slow
def test_the_thread_count_changes_no_byte(features_file, tmp_path):
    """--jobs 1, 2 and more threads than CPUs (capped) write the same file, over uneven blocks of networks."""
    outs = []
    for jobs in ("1", "2", "1000"):
        out = tmp_path / f"{jobs}.json"
        r = run_cli("learn", str(features_file), "-o", str(out), "--networks", "7", "--neurons", "25",
                    "--steps", "1500", "--jobs", jobs, "--quiet")
        assert r.returncode == 0, r.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] == outs[2]


@pytest.mark.parametrize("jobs, message", [(0, "jobs must be at least 1, got 0"),
                                           (-3, "jobs must be at least 1, got -3"),
                                           (2.0, "jobs must be a whole number, got 2.0")])
def test_learn_refuses_a_bad_thread_count_before_any_work(jobs, message):
    with pytest.raises(InputError) as e:
        learn.learn({"sequences": []}, networks=2, steps=10, jobs=jobs)  # no sequences: jobs is checked first
    assert str(e.value) == message and e.value.parameter == "jobs"


def _doc(**seq_changes):
    s = {"id": "a", "source": "a.mp4", "frame_size": [480, 420], "frames": [0, 1, 2], "cx": [1, 2, 3],
         "cy": [1, 3, 5], "theta": [0, 1, 2], "l1": [9, 9, 9], "l2": [4, 4, 4], "dx": [1, 1, 1], "dy": [2, 2, 2]}
    s.update(seq_changes)
    return {"format": "leafusd.features", "version": 1, "fps": 125.0, "sequences": [s]}


@pytest.mark.parametrize("content, args, message", [
    ({"format": "leafusd.features", "version": 1, "fps": 125.0, "sequences": []}, [], "holds no sequences"),
    (_doc(frames=[0], cx=[1], cy=[1], theta=[0], l1=[9], l2=[4], dx=[1], dy=[1]), [], "too short"),
    (_doc(l1=[9, 9]), [], "l1 has 2 values for 3 frames"),
    ("NaN", [], "NaN"),
    (_doc(), ["--neurons", "1"], "--neurons must be an integer >= 2"),
    (_doc(), ["--sigma", "0"], "--sigma must be from 1e-06 to 1e+15 neurons; got 0"),
    (_doc(), ["--sigma=-1:3"], "--sigma must be from 1e-06 to 1e+15 neurons; got -1"),
    (_doc(), ["--sigma", "1e-320"], "--sigma must be from 1e-06 to 1e+15 neurons; got 9.99989e-321"),
    (_doc(), ["--sigma", "5:2"], "A <= B"),
    (_doc(), ["--steps", "0"], "--steps must be an integer >= 1"),
    (_doc(), ["--subset", "3"], "--subset 3 is larger than the 1 sequences"),
    (_doc(), ["--jobs", "0"], "--jobs must be at least 1, got 0"),
    (_doc(), ["--jobs", "-2"], "--jobs must be at least 1, got -2"),
    ({"format": "leafusd.patterns", "version": 1}, [], "not a leafusd.features file"),
    ({"format": "leafusd.features", "version": 2, "fps": 1, "sequences": []}, [], "version 2 is not supported"),
])
def test_bad_input_is_named_and_explained(tmp_path, content, args, message):
    f = tmp_path / "features.json"
    if content == "NaN":
        doc = _doc()
        f.write_text(json.dumps(doc).replace('"l1": [9, 9, 9]', '"l1": [9, NaN, 9]'))
    else:
        f.write_text(json.dumps(content))
    out = tmp_path / "patterns.json"
    r = run_cli("learn", str(f), "-o", str(out), "--subset", "1", *args)
    assert r.returncode == 2, r.stdout
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def _per_sequence_matrix(doc):
    """training_matrix by its definition, one sequence at a time."""
    rows = [np.c_[recentre_theta(s["theta"]), *(s[k] for k in learn.PATTERN_FEATURES[1:])] for s in doc["sequences"]]
    time = [np.linspace(0.0, 1.0, len(s["theta"])) for s in doc["sequences"]]
    seq = [np.full(len(s["theta"]), i) for i, s in enumerate(doc["sequences"])]
    return np.concatenate(rows), np.concatenate(seq), np.concatenate(time)


def test_training_matrix_is_every_sequence_in_turn():
    doc = json.loads(MAPLE.read_text())
    doc["sequences"][2]["theta"] = [v + 540.0 for v in doc["sequences"][2]["theta"]]  # re-centred on its own
    samples, seq, time, rest = learn.training_matrix(doc)
    want = _per_sequence_matrix(doc)
    for got, exp in zip((samples, seq, time), want, strict=True):
        np.testing.assert_array_equal(got, exp)
    np.testing.assert_array_equal(rest, np.percentile(want[0][:, 1:3], 95, axis=0))


@pytest.mark.parametrize("where, change, message", [
    (7, {"l2": "short"}, "sequence 'clip_007': l2 has"),
    (9, {"cy": "nan"}, "sequence 'clip_009': cy holds NaN or inf"),
    (5, {"frames": "gap"}, "sequence 'clip_005': its frames are not consecutive"),
    (4, {"frames": "huge"}, "sequence 'clip_004': its frames are not consecutive"),  # beyond float64's integers
    (3, {"all": "one frame"}, "sequence 'clip_003' has 1 frame"),
])
def test_the_first_broken_sequence_is_named(where, change, message):
    """The whole-file check finds the problem; the message names the first broken sequence in file order, with
    another broken one after it."""
    doc = json.loads(MAPLE.read_text())
    for i in (where, 11):
        s = doc["sequences"][i]
        kind = next(iter(change.values()))
        key = next(iter(change))
        if kind == "short":
            s[key] = s[key][:-1]
        elif kind == "nan":
            s[key][4] = float("inf")
        elif kind == "gap":
            s[key] = s[key][:10] + [f + 1 for f in s[key][10:]]
        elif kind == "huge":
            n = len(s[key])  # ..., 2**53 - 1, then 2**53 + 1: a gap that float64 (2**53 + 1 -> 2**53) would hide
            s[key] = [2**53 - n + 1 + k for k in range(n - 1)] + [2**53 + 1]
        else:
            for k in ("frames", *learn.FEATURES, "elongation"):
                s[k] = s[k][:1]
    with pytest.raises(InputError) as e:
        learn.check_features(doc, "f.json")
    assert str(e.value).startswith(f"f.json: {message}")
