"""Compare extracted features with ground truth (both leafusd.features documents)."""

from __future__ import annotations

import numpy as np

from .features import FEATURES

#: Above this ratio of principal moments the principal axis is well defined and theta is compared.
ELONGATED = 1.5
COMPARED = FEATURES


def _by_frame(doc: dict) -> dict[tuple[str, int], dict[str, float]]:
    rows = {}
    for s in doc["sequences"]:
        el = s.get("elongation")
        for i, f in enumerate(s["frames"]):
            row = {k: s[k][i] for k in COMPARED}
            row["elongation"] = el[i] if el else np.inf
            rows[(s["source"], f)] = row
    return rows


def errors(features: dict, truth: dict) -> dict:
    """Absolute errors per feature over the frames both documents hold, matched by (source, frame).

    theta is compared modulo 180 and only where the true outline is elongated (``ELONGATED``).

    Returns
    -------
    dict with ``errors`` (feature -> (n,) float64 array), ``tracked`` (fraction of true frames found) and
    ``frames`` (true frame count).
    """
    got, want = _by_frame(features), _by_frame(truth)
    common = [k for k in want if k in got]
    out: dict[str, np.ndarray] = {}
    for name in COMPARED:
        e = []
        for k in common:
            d = got[k][name] - want[k][name]
            if name == "theta":
                if want[k]["elongation"] < ELONGATED:
                    continue
                d = (d + 90.0) % 180.0 - 90.0
            e.append(abs(d))
        out[name] = np.asarray(e, dtype=np.float64)
    return {"errors": out, "tracked": len(common) / max(len(want), 1), "frames": len(want)}


def summary(features: dict, truth: dict) -> dict[str, dict[str, float]]:
    """Median and 95th percentile of each feature's error, plus the tracked fraction."""
    r = errors(features, truth)
    table = {k: {"median": float(np.median(v)) if v.size else float("nan"),
                 "p95": float(np.percentile(v, 95)) if v.size else float("nan"), "n": int(v.size)}
             for k, v in r["errors"].items()}
    table["tracked"] = {"fraction": r["tracked"], "frames": r["frames"]}
    return table
