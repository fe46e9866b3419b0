"""Long falls: patterns chained end to end (see "Long falls" in :mod:`leafusd.scene`).

:func:`prepare_patterns` paces every pattern and finds, by the join search, which patterns follow each one most
smoothly and where they are entered; :func:`draw_chains` draws every leaf's chain of them, and :func:`play_chains`
samples it at the leaf's output frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..records import check_patterns, paced

CANDIDATES = 3  # next patterns drawn among the nearest this many
BLEND = 12  # capture frames cross-faded at a join (fewer for very short patterns)
#: Bytes of candidate windows the join search compares at once (a few such temporaries are alive together).
JOIN_SEARCH_BYTES = 32 * 2**20


@dataclass
class PatternSet:
    """Patterns resampled to capture frames, with the join table of the chain.

    segments : list of (n_p, 5) float64, theta re-centred, at capture frames
    """

    ids: list[str]
    segments: list[np.ndarray]
    candidates: np.ndarray  # (P, C) int, the patterns that can follow each, nearest first
    entry: np.ndarray  # (P, C) int, the frame of the candidate at which the cross-fade starts
    blend: int
    scale: np.ndarray  # (5,) per-dimension std used for the join distance
    atlas: _Atlas | None = None  # every piece a chain is made of, built once by prepare_patterns

    @property
    def lengths(self) -> np.ndarray:
        return np.array([len(s) for s in self.segments])


def prepare_patterns(doc: dict) -> PatternSet:
    """Pace every pattern and find, for each, the patterns (and the frames of them) that follow it most smoothly.

    The last ``w`` frames of pattern ``p`` are compared with every window of ``w`` frames in the first half of
    pattern ``q`` (normalised units, theta modulo 180); the best window is where ``q`` is entered.
    """
    check_patterns(doc, "patterns")  # each spans enough frames, and together they fall
    segments = [paced(p) for p in doc["patterns"]]
    shortest = min(len(s) for s in segments)
    w = max(1, min(BLEND, (shortest - 2) // 3))
    scale = np.concatenate(segments).std(axis=0)
    scale[scale == 0] = 1.0
    n_p = len(segments)
    tails = np.stack([s[-w:] for s in segments]) / scale  # (P, w, 5)
    dist = np.full((n_p, n_p), np.inf)
    entry = np.zeros((n_p, n_p), dtype=np.int64)
    for q, seg in enumerate(segments):
        last = len(seg) - 2 * w - 1  # leave at least one core frame after the cross-fade
        windows = np.lib.stride_tricks.sliding_window_view(seg[: last + w] / scale, (w, 5))[:, 0]  # (O, w, 5)
        # the tails in blocks, so the (block, O, w, 5) candidates stay near JOIN_SEARCH_BYTES whatever P and O
        block = max(1, JOIN_SEARCH_BYTES // (windows.size * 8))
        for p0 in range(0, n_p, block):
            t = tails[p0 : p0 + block]
            shift = 180.0 / scale[0] * np.round((t[:, None, -1, 0] - windows[None, :, 0, 0]) * scale[0] / 180.0)
            cand = windows[None].repeat(len(t), axis=0)
            cand[..., 0] += shift[..., None]
            d = np.linalg.norm(t[:, None] - cand, axis=3).mean(axis=2)  # (block, O)
            entry[p0 : p0 + block, q] = np.argmin(d, axis=1)
            dist[p0 : p0 + block, q] = d[np.arange(len(t)), entry[p0 : p0 + block, q]]
    k = min(CANDIDATES, n_p)
    candidates = np.argsort(dist, axis=1, kind="stable")[:, :k]
    ps = PatternSet([p["id"] for p in doc["patterns"]], segments, candidates,
                    np.take_along_axis(entry, candidates, axis=1), w, scale)
    ps.atlas = _atlas(ps)
    return ps


@dataclass
class _Atlas:
    """Every piece a chain is made of, end to end: pattern heads, and for every candidate join its cross-fade and
    the rest of the next pattern up to its own tail."""

    values: np.ndarray  # (A, 5) features per capture frame
    cum: np.ndarray  # (A, 2) cumulative dx, dy within the piece, up to and including each frame
    start: np.ndarray  # (pieces,) first row in values
    length: np.ndarray  # (pieces,)
    total: np.ndarray  # (pieces, 2) summed dx, dy of the piece
    theta_shift: np.ndarray  # (pieces,) what a join adds to theta from then on
    head: np.ndarray  # (P,) piece id of pattern p's head
    join: np.ndarray  # (P, C) piece id of the cross-fade from p into its c-th candidate
    core: np.ndarray  # (P, C) piece id of the rest of that candidate after the cross-fade


def _atlas(ps: PatternSet) -> _Atlas:
    w = ps.blend
    pieces, shifts = [], []
    s = np.arange(1, w + 1) / (w + 1)
    fade = (s * s * (3 - 2 * s))[:, None]  # smoothstep
    head = []
    for seg in ps.segments:
        head.append(len(pieces))
        pieces.append(seg[: len(seg) - w])
        shifts.append(0.0)
    join = np.zeros(ps.candidates.shape, dtype=np.int64)
    core = np.zeros(ps.candidates.shape, dtype=np.int64)
    for p, seg in enumerate(ps.segments):
        tail = seg[len(seg) - w:]
        for c, (q, o) in enumerate(zip(ps.candidates[p], ps.entry[p], strict=True)):
            nxt = ps.segments[q]
            window = nxt[o: o + w].copy()
            shift = 180.0 * np.round((tail[-1, 0] - window[0, 0]) / 180.0)
            window[:, 0] += shift
            join[p, c] = len(pieces)
            pieces.append(tail * (1 - fade) + window * fade)
            shifts.append(shift)
            core[p, c] = len(pieces)
            pieces.append(nxt[o + w: len(nxt) - w])
            shifts.append(0.0)
    length = np.array([len(x) for x in pieces])
    start = np.concatenate([[0], np.cumsum(length)[:-1]])
    values = np.concatenate(pieces)
    cum = np.concatenate([np.cumsum(x[:, 3:5], axis=0) for x in pieces])  # position after each frame's motion
    total = np.array([x[:, 3:5].sum(axis=0) for x in pieces])
    return _Atlas(values, cum, start, length, total, np.array(shifts), np.array(head), join, core)


def chain(ps: PatternSet, first: np.ndarray, joins: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Draw the chain of every leaf: the pattern after each join, and the pieces end to end.

    Returns
    -------
    order : (L, joins + 1) int, pattern indices
    pieces : (L, 2 * joins + 1) int, piece ids: head, then cross-fade and rest for each join
    """
    atlas = ps.atlas
    n = len(first)
    order = np.empty((n, joins + 1), dtype=np.int64)
    order[:, 0] = first
    pieces = np.empty((n, 2 * joins + 1), dtype=np.int64)
    pieces[:, 0] = atlas.head[first]
    pick = rng.integers(0, ps.candidates.shape[1], size=(n, joins))
    for j in range(joins):
        cur = order[:, j]
        order[:, j + 1] = ps.candidates[cur, pick[:, j]]
        pieces[:, 2 * j + 1] = atlas.join[cur, pick[:, j]]
        pieces[:, 2 * j + 2] = atlas.core[cur, pick[:, j]]
    return order, pieces


def sample_chains(ps: PatternSet, pieces: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Features and integrated motion of each leaf's chain at fractional capture frames ``tau``.

    Parameters
    ----------
    pieces : (L, K) int, from :func:`chain`
    tau : (L, F) float, capture frames from the start of each chain (clipped to its length)

    Returns
    -------
    values : (L, F, 5) float64, theta (with the joins' shifts), l1, l2, dx, dy
    position : (L, F, 2) float64, the sum of dx, dy up to and including ``tau``, px
    """
    atlas = ps.atlas
    length = atlas.length[pieces]  # (L, K)
    ends = np.cumsum(length, axis=1)
    starts = ends - length
    base = np.cumsum(atlas.total[pieces], axis=1) - atlas.total[pieces]  # (L, K, 2)
    # theta offset of each piece: the shifts of the joins before it (a blend already holds its own)
    shift = np.cumsum(atlas.theta_shift[pieces], axis=1) - atlas.theta_shift[pieces]  # (L, K)
    top = ends[:, -1:].astype(np.float64) - 1.0
    tau = np.clip(tau, 0.0, top)
    lo = np.floor(tau).astype(np.int64)
    frac = tau - lo
    hi = np.minimum(lo + 1, top.astype(np.int64))

    def at(index: np.ndarray):
        k = np.empty(index.shape, dtype=np.int64)
        for i in range(index.shape[0]):  # per leaf: which piece holds each frame
            k[i] = np.searchsorted(ends[i], index[i], side="right")
        rows = np.arange(index.shape[0])[:, None]
        piece = pieces[rows, k]
        local = index - starts[rows, k]
        row = atlas.start[piece] + local
        v = atlas.values[row].copy()
        v[..., 0] += shift[rows, k]
        pos = base[rows, k] + atlas.cum[row]
        return v, pos

    v0, p0 = at(lo)
    v1, p1 = at(hi)
    f = frac[..., None]
    values = v0 * (1 - f) + v1 * f
    # dx[k] = cx[k] - cx[k-1]: the position at frame k includes frame k's own motion
    return values, p0 * (1 - f) + p1 * f



class Chains(NamedTuple):
    """The chain of patterns each of L leaves plays, and where in it each of F output frames falls."""

    order: np.ndarray  # (L, J + 1) int64, pattern indices, from :func:`chain`
    pieces: np.ndarray  # (L, 2 J + 1) int64, atlas piece ids, from :func:`chain`
    offset: np.ndarray  # (L,) float64, capture frame of the chain at which the leaf appears
    tau: np.ndarray  # (L, F) float64, capture frame of the chain at each output frame



def draw_chains(ps: PatternSet, appear: np.ndarray, *, frames: int, per_output: float,
                rng: np.random.Generator) -> Chains:
    """Draw, for every leaf, a chain of patterns long enough for the rest of the shot.

    Each chain is entered at a random frame of its first pattern (mid-pattern, so the leaves do not start in
    step); from the leaf's first frame on, every output frame advances ``per_output`` capture frames.

    Parameters
    ----------
    appear : (L,) int64
        First visible frame of each leaf.
    frames : int
        Output frames F.
    per_output : float
        Capture frames per output frame.
    rng
        Draws, in this order: first pattern, entry frame, the join choices (:func:`chain`).
    """
    n = len(appear)
    needed = (frames - appear) * per_output + 2.0
    first = rng.integers(0, len(ps.segments), size=n)
    offset = rng.uniform(0.0, 1.0, n) * (ps.lengths[first] - ps.blend - 1)  # start mid-pattern
    atlas = ps.atlas
    step_min = int((atlas.length[atlas.join] + atlas.length[atlas.core]).min())  # frames a join adds, at least
    joins = int(np.ceil((needed.max() + offset.max()) / step_min)) + 1
    order, pieces = chain(ps, first, joins, rng)
    f = np.arange(frames)[None, :]
    tau = offset[:, None] + np.maximum(f - appear[:, None], 0) * per_output
    return Chains(order, pieces, offset, tau)


def play_chains(ps: PatternSet, chains: Chains) -> tuple[np.ndarray, np.ndarray]:
    """Features of each leaf's chain at its output frames, and its motion since it appeared.

    Returns
    -------
    values : (L, F, 5) float64
        theta, l1, l2, dx, dy (:func:`sample_chains`).
    moved : (L, F, 2) float64
        Summed dx, dy since the chain's entry frame, capture pixels (image y down).
    """
    values, moved = sample_chains(ps, chains.pieces, chains.tau)
    moved -= sample_chains(ps, chains.pieces, chains.offset[:, None])[1]
    return values, moved

def played_patterns(ps: PatternSet, chains: Chains) -> list[list[str]]:
    """The ids of the patterns each leaf plays in the shot, each once, in the order the leaf first plays it."""
    ends = np.cumsum(ps.atlas.length[chains.pieces], axis=1)
    n, k = chains.pieces.shape
    last = np.array([np.searchsorted(ends[i], chains.tau[i].max(), side="right") for i in range(n)])
    return [list(dict.fromkeys(ps.ids[p] for p in chains.order[i, : min(last[i], k - 1) // 2 + 1]))
            for i in range(n)]


