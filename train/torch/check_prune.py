#!/usr/bin/env python3
"""Checks the trainer's copy of the core's pruning (tmnet_train.prune_like_core / cleanup_np) against
the authors' test vectors (../shared/reference/prune_test_vectors.json, also used by
core/src/topology/tests.rs): the same faces must survive thresholding and the cleanup.

  python3 train/torch/check_prune.py
"""
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tmnet_train as T  # noqa: E402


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
