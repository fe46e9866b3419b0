"""compare's matching of frames: the array version gives what the definition frame by frame gives."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from leafusd import evaluate
from leafusd.errors import InputError

from .conftest import ROOT

MAPLE = ROOT / "samples" / "features" / "maple_small.json"


def errors_by_definition(features: dict, truth: dict) -> dict:
    """The definition, one frame at a time: frames matched by (source, frame), the last of a repeated one kept,
    in the order the true frames first appear; theta modulo 180 where the true outline is elongated."""

    def by_frame(doc):
        rows = {}
        for s in doc["sequences"]:
            el = s.get("elongation")
            for i, f in enumerate(s["frames"]):
                row = {k: s[k][i] for k in evaluate.COMPARED}
                row["elongation"] = el[i] if el else np.inf
                rows[(s["source"], f)] = row
        return rows

    got, want = by_frame(features), by_frame(truth)
    common = [k for k in want if k in got]
    out = {}
    for name in evaluate.COMPARED:
        e = []
        for k in common:
            d = got[k][name] - want[k][name]
            if name == "theta":
                if want[k]["elongation"] < evaluate.ELONGATED:
                    continue
                d = (d + 90.0) % 180.0 - 90.0
            e.append(abs(d))
        out[name] = np.asarray(e, dtype=np.float64)
    return {"errors": out, "tracked": len(common) / max(len(want), 1), "frames": len(want)}


def measured(truth: dict, seed: int) -> dict:
    """``truth`` as an extractor might give it back: noisy, some sequences cut short or missing, a frame
    repeated in a later sequence, a source renamed, theta off by whole turns, no elongation in one sequence."""
    rng = np.random.default_rng(seed)
    doc = copy.deepcopy(truth)
    for s in doc["sequences"]:
        for k in evaluate.COMPARED:
            s[k] = [v + float(rng.normal(0, 0.5)) + (180.0 * int(rng.integers(-2, 3)) if k == "theta" else 0.0)
                    for v in s[k]]
    del doc["sequences"][3]
    cut = doc["sequences"][0]
    for k in ("frames", *evaluate.COMPARED, "elongation"):
        cut[k] = cut[k][5:-7]
    again = copy.deepcopy(doc["sequences"][1])  # frames 10-19 of sequence 1 again, with other values
    for k in ("frames", *evaluate.COMPARED, "elongation"):
        again[k] = again[k][10:20]
    again["theta"] = [v + 3.0 for v in again["theta"]]
    again["id"] += "#again"
    doc["sequences"].append(again)
    doc["sequences"][2]["source"] = "elsewhere.mp4"
    del doc["sequences"][4]["elongation"]
    doc["sequences"][5]["frames"] = [float(f) for f in doc["sequences"][5]["frames"]]  # JSON's 7.0 is frame 7
    return doc


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_matching_by_arrays_equals_the_frame_by_frame_definition(seed):
    truth = json.loads(MAPLE.read_text())
    truth["sequences"][6]["elongation"] = [1.2] * len(truth["sequences"][6]["frames"])  # round: no theta
    features = measured(truth, seed)
    for a, b in ((features, truth), (truth, features), (truth, truth)):
        want = errors_by_definition(a, b)
        got = evaluate.errors(a, b)
        assert got["tracked"] == want["tracked"] and got["frames"] == want["frames"]
        for k in evaluate.COMPARED:
            np.testing.assert_array_equal(got["errors"][k], want["errors"][k], err_msg=k)
    r = evaluate.errors(features, truth)
    assert 0.5 < r["tracked"] < 1 and len(r["errors"]["theta"]) < len(r["errors"]["cx"])
    assert np.all(r["errors"]["theta"] <= 90)


def test_a_column_of_the_wrong_length_is_named():
    truth = json.loads(MAPLE.read_text())
    features = copy.deepcopy(truth)
    features["sequences"][2]["dy"] = features["sequences"][2]["dy"][:-1]
    n = len(features["sequences"][2]["frames"])
    with pytest.raises(InputError) as e:
        evaluate.summary(features, truth, names=("f.json", "t.json"))
    assert str(e.value) == f"f.json: sequence 'clip_002': dy has {n - 1} values for {n} frames"
