"""Compare extracted features with ground truth (both leafusd.features documents)."""

from __future__ import annotations

from itertools import chain

import numpy as np

from .errors import InputError
from .features import FEATURES

#: Above this ratio of principal moments the principal axis is well defined and theta is compared.
ELONGATED = 1.5
COMPARED = FEATURES


def _frame_table(doc: dict, name: str, sources: dict[str, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every frame of ``doc`` as arrays, the lists of each sequence converted once.

    Returns
    -------
    source : (n,) int64
        Each row's source, numbered in ``sources`` (shared between documents, so equal names get equal numbers).
    frame : (n,) int64
    values : (n, len(COMPARED) + 1) float64
        The COMPARED features, then the elongation (inf where a sequence has none).
    """
    seqs = doc["sequences"]
    lengths = np.array([len(s["frames"]) for s in seqs], dtype=np.int64)
    for s, n in zip(seqs, lengths.tolist(), strict=True):
        for k in (*COMPARED, "elongation"):
            if k in s and len(s[k]) != n:
                raise InputError(f"{name}: sequence {s['id']!r}: {k} has {len(s[k])} values for {n} frames")
    total = int(lengths.sum())
    source = np.repeat(np.array([sources.setdefault(s["source"], len(sources)) for s in seqs], dtype=np.int64),
                       lengths)
    try:
        frame = np.fromiter(chain.from_iterable(s["frames"] for s in seqs), dtype=np.int64, count=total)
    except OverflowError:
        raise InputError(f"{name}: a frame number is too large (at most {np.iinfo(np.int64).max})") from None
    values = np.empty((total, len(COMPARED) + 1), dtype=np.float64)
    for j, k in enumerate(COMPARED):
        values[:, j] = np.fromiter(chain.from_iterable(s[k] for s in seqs), dtype=np.float64, count=total)
    values[:, -1] = np.fromiter(chain.from_iterable(s.get("elongation") or [np.inf] * len(s["frames"])
                                                    for s in seqs), dtype=np.float64, count=total)
    return source, frame, values


def errors(features: dict, truth: dict, *, names: tuple[str, str] = ("features", "truth")) -> dict:
    """Absolute errors per feature over the frames both documents hold, matched by (source, frame).

    theta is compared modulo 180 and only where the true outline is elongated (``ELONGATED``). A (source,
    frame) that a document holds twice counts once, with its last values. The errors are in the order of the
    true frames.

    Parameters
    ----------
    features, truth : dict
        leafusd.features documents.
    names : (str, str)
        What to call them in an error (their files).

    Returns
    -------
    dict with ``errors`` (feature -> (n,) float64 array), ``tracked`` (fraction of true frames found) and
    ``frames`` (true frame count).

    Raises
    ------
    InputError
        A sequence whose feature lists and frames differ in length, or a frame number beyond int64.
    """
    sources: dict[str, int] = {}
    g_src, g_frame, got = _frame_table(features, names[0], sources)
    w_src, w_frame, want = _frame_table(truth, names[1], sources)
    # one integer key per (source, frame): the frame's rank among all frame numbers, offset by source
    uniq, rank = np.unique(np.concatenate([g_frame, w_frame]), return_inverse=True)
    keys = np.concatenate([g_src, w_src]) * len(uniq) + rank.reshape(-1)
    g_key, w_key = keys[: len(g_frame)], keys[len(g_frame):]

    def last(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each distinct key, ascending, and the row of its last occurrence."""
        u, first_from_end = np.unique(k[::-1], return_index=True)
        return u, len(k) - 1 - first_from_end

    g_keys, g_rows = last(g_key)
    w_keys, w_rows = last(w_key)
    _, w_first = np.unique(w_key, return_index=True)
    order = np.argsort(w_first)  # the true frames in the order they first appear
    w_keys, w_rows = w_keys[order], w_rows[order]
    pos = np.searchsorted(g_keys, w_keys).clip(max=max(len(g_keys) - 1, 0))
    shared = (g_keys[pos] == w_keys) if len(g_keys) else np.zeros(len(w_keys), dtype=bool)
    g_rows, w_rows = g_rows[pos[shared]], w_rows[shared]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(COMPARED):
        d = got[g_rows, j] - want[w_rows, j]
        if name == "theta":
            d = d[~(want[w_rows, -1] < ELONGATED)]
            d = (d + 90.0) % 180.0 - 90.0
        out[name] = np.abs(d)
    return {"errors": out, "tracked": int(shared.sum()) / max(len(w_keys), 1), "frames": len(w_keys)}


def summary(features: dict, truth: dict, *, names: tuple[str, str] = ("features", "truth")
            ) -> dict[str, dict[str, float]]:
    """Median and 95th percentile of each feature's error, plus the tracked fraction (see :func:`errors`)."""
    r = errors(features, truth, names=names)
    table = {k: {"median": float(np.median(v)) if v.size else float("nan"),
                 "p95": float(np.percentile(v, 95)) if v.size else float("nan"), "n": int(v.size)}
             for k, v in r["errors"].items()}
    table["tracked"] = {"fraction": r["tracked"], "frames": r["frames"]}
    return table
