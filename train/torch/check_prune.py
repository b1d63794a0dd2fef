#!/usr/bin/env python3
"""Checks the trainer's copy of the core's pruning (tmnet_train.prune_like_core / cleanup_np) against
the authors' test vectors (../shared/reference/prune_test_vectors.json, also used by
core/src/topology/tests.rs): the same faces must survive thresholding and the cleanup, with the same
boundary vertices and refinement pairs; and the stage-3 move (tmnet_train.refine_batch) against
core::topology::refine's formula.

  python3 train/torch/check_prune.py
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tmnet_train as T  # noqa: E402


def check_pairs(name, f, kept, ref):
    """Boundary vertices and pairs (core::topology::boundary) of the kept faces, as the reference counts them."""
    pairs = T.boundary_pairs_np(f, kept, last_only=False)
    live = f[kept]
    e = np.sort(np.concatenate([live[:, [0, 1]], live[:, [1, 2]], live[:, [2, 0]]]), axis=1)
    u, cnt = np.unique(e, axis=0, return_counts=True)
    nbv = len(np.unique(u[cnt == 1]))
    print(f"{name}: {nbv} boundary vertices (reference {ref['boundary_vertices']}), {len(pairs)} pairs "
          f"(reference {ref['pairs']})")
    return nbv == ref["boundary_vertices"] and len(pairs) == ref["pairs"]


def main():
    ref = json.load(open(os.path.join(T.SHARED, "reference", "prune_test_vectors.json")))
    v, f = T.load_sphere()
    centroid = v[f].mean(axis=1)
    ok = True

    def run(err, tau=0.1):
        # prune_like_core's threshold and cleanup (T.prune_faces), with the per-face errors given;
        # the count after the threshold alone is the same rule without the cleanup.
        alive = torch.ones(1, len(f), dtype=torch.bool)
        ferr = torch.from_numpy(err).unsqueeze(0)
        cut = (~(ferr > tau / 10.0))[0].numpy()
        return cut, T.prune_faces(ferr, alive, tau, f)[0].numpy()

    # A: faces with centroid z > 0.6 get error^2 0.02 > tau / 10.
    err = np.where(centroid[:, 2] > 0.6, 0.02, 0.0).astype(np.float32)
    _, kept = run(err)
    print(f"A: kept {kept.sum()} faces (reference {ref['A']['kept_faces']})")
    ok &= int(kept.sum()) == ref["A"]["kept_faces"]
    ok &= check_pairs("A", f, kept, ref["A"])

    # B: the x > 0.7 cap plus 3 % random faces.
    rnd = np.random.RandomState(0).rand(len(f)) < 0.03
    err = np.where((centroid[:, 0] > 0.7) | rnd, 0.02, 0.0).astype(np.float32)
    cut, kept = run(err)
    removed = np.nonzero(~kept)[0].tolist()
    print(f"B: {cut.sum()} after the threshold (reference {ref['B']['kept_after_threshold']}), "
          f"{kept.sum()} after the cleanup (reference {ref['B']['kept_after_cleanup']})")
    ok &= int(cut.sum()) == ref["B"]["kept_after_threshold"]
    ok &= int(kept.sum()) == ref["B"]["kept_after_cleanup"]
    ok &= removed == ref["B"]["removed_face_ids_after_cleanup"]
    ok &= check_pairs("B", f, kept, ref["B"])

    # Stage 3 on a hand-made boundary: the last pair of a vertex wins, u1 / u2 as the core's edge_unit.
    v3, _, _ = T.refine_batch(lambda p, z: torch.full((*p.shape[:2], 2), 0.5), torch.from_numpy(v).unsqueeze(0),
                              None, f, torch.from_numpy(kept).unsqueeze(0))
    pairs = T.boundary_pairs_np(f, kept)
    pv = v[pairs[:, 0]]
    u = lambda a, b: (b - a) / np.linalg.norm(b - a + 1e-6, axis=1, keepdims=True)
    want = pv + 0.5 * u(pv, v[pairs[:, 1]]) + 0.5 * u(pv, v[pairs[:, 2]])
    moved = np.abs(v3[0].numpy() - v).max(axis=1) > 0
    err3 = float(np.abs(v3[0].numpy()[pairs[:, 0]] - want).max())
    print(f"refine: {moved.sum()} vertices moved ({len(pairs)} boundary vertices with a pair), "
          f"max |torch - formula| {err3:.2e}")
    ok &= int(moved.sum()) == len(pairs) and err3 < 1e-6

    # The batched step: per-face max of e^2 over samples, as core::topology::prune::face_errors.
    fid = torch.tensor([[0, 0, 1, 2]])
    e = torch.tensor([[0.05, 0.2, 0.01, float("nan")]])
    ferr = T.face_errors((1, 4), fid, e)
    print(f"face errors {ferr.tolist()}")
    ok &= abs(float(ferr[0, 0]) - 0.04) < 1e-7 and abs(float(ferr[0, 1]) - 1e-4) < 1e-9
    ok &= float(ferr[0, 2]) == float("inf") and float(ferr[0, 3]) == 0.0
    print("pruning matches the reference" if ok else "MISMATCH")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
