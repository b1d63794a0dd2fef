#!/usr/bin/env python3
"""Independent numpy transcription of docs/sampling.md, used to cross-check topology::sampling.

Writes sampling_ref.json next to this file. Run from the repo root:
    python3 core/src/topology/testdata/gen_sampling_ref.py
Mesh: the embedded sphere2562 (core/assets), positions scaled per axis by (1.5, 0.7, 1.1) in f32, with
every 7th face (f % 7 == 3) removed. Cases: (seed, stage, n, min_per_face).
"""
import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ASSETS = os.path.join(HERE, "..", "..", "..", "assets")
MASK = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15


class SplitMix64:
    def __init__(self, state):
        self.state = state & MASK

    def next_u64(self):
        self.state = (self.state + GAMMA) & MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        return z ^ (z >> 31)

    def next_f64(self):
        return (self.next_u64() >> 11) * 2.0 ** -53


def fnv1a64(data):
    h = 0xCBF29CE484222325
    for byte in data:
        h = ((h ^ byte) * 0x100000001B3) & MASK
    return h


def sample(V, F, alive, n, k, rng):
    live = np.nonzero(alive)[0]
    Fl = F[live]
    a, b, c = (V[Fl[:, i]].astype(np.float64) for i in range(3))
    cr = np.cross(b - a, c - a)
    w = np.sqrt(cr[:, 0] ** 2 + cr[:, 1] ** 2 + cr[:, 2] ** 2)
    cum = np.cumsum(w)
    total = cum[-1]
    assert np.isfinite(total) and total > 0
    ids = [f for f in live for _ in range(k)]
    picks = np.array([rng.next_f64() * total for _ in range(n)], dtype=np.float64)
    j = np.clip(np.searchsorted(cum, picks, side="left"), 0, len(live) - 1)
    ids = np.sort(np.concatenate([np.array(ids, dtype=np.int64), live[j]]))
    m = len(ids)
    r1 = np.array([rng.next_f64() for _ in range(m)])
    r2 = np.array([rng.next_f64() for _ in range(m)])
    flip = r1 + r2 > 1
    r1 = np.where(flip, 1 - r1, r1).astype(np.float32)
    r2 = np.where(flip, 1 - r2, r2).astype(np.float32)
    A, B, C = (V[F[ids, i]] for i in range(3))  # float32
    P = A + r1[:, None] * (B - A) + r2[:, None] * (C - A)
    assert P.dtype == np.float32
    return ids, P


def main():
    V = np.fromfile(os.path.join(ASSETS, "sphere2562_vertices.f32le"), dtype="<f4").reshape(-1, 3)
    F = np.fromfile(os.path.join(ASSETS, "sphere2562_faces.u16le"), dtype="<u2").reshape(-1, 3).astype(np.int64)
    V = (V * np.array([1.5, 0.7, 1.1], dtype=np.float32)).astype(np.float32)
    alive = np.arange(len(F)) % 7 != 3
    cases = []
    for seed, stage, n, k in [(0x5EED7A4E70000001, 1, 10000, 0), (0x5EED7A4E70000001, 2, 300, 0), (12345, 1, 50, 1)]:
        rng = SplitMix64(seed ^ ((GAMMA * stage) & MASK))
        ids, P = sample(V, F, alive, n, k, rng)
        bits = P.view(np.uint32).reshape(-1)
        cases.append({
            "seed": str(seed), "stage": stage, "n": n, "min_per_face": k, "m": len(ids),
            # first 64 samples in full, all of them through FNV-1a 64 over u32 LE words
            "face_head": [int(x) for x in ids[:64]],
            "points_bits_head": [int(x) for x in bits[:192]],
            "fnv_face": str(fnv1a64(ids.astype("<u4").tobytes())),
            "fnv_points": str(fnv1a64(bits.astype("<u4").tobytes())),
            "state_after": str(rng.state),
        })
    with open(os.path.join(HERE, "sampling_ref.json"), "w") as fh:
        json.dump({"desc": __doc__.strip().splitlines()[0], "cases": cases}, fh, indent=0)


if __name__ == "__main__":
    main()
