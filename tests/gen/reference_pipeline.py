"""Reference re-implementation of the authors' generate.py inference (jnypan/TMNet), seeded.

Geometry, sampling, pruning, cleanup and boundary logic: pure numpy, following
  * /work/shared/reference/tmnet-official-code.md sections 0 and 4 (authors' utils.py prune/get_boundary),
  * docs/sampling.md (normative SplitMix64 area-weighted sampling; implemented line by line here).
Networks: tests/gen/tmnet_torch.py (eval mode, float32) with detweights.

Choices where the original is unspecified or random (documented in tests/gen/README.md):
  * sampling: docs/sampling.md stream, seed 0x5EED7A4E70000001 (stage 1 / stage 2 streams),
  * prune threshold: compared in float32, face_err (f32 = max e*e) > float32(tau / 10),
  * cleanup single-face pass: vertices with use count 1 processed in ascending vertex order,
    each zeroing the first (lowest-index) row that still contains it,
  * boundary neighbour order: ascending vertex index; pairs (v, n_i, n_i+1) for consecutive sorted
    neighbours of v, pairs ordered by (v, i); refinement writes pairs in that order (last write wins),
  * refinement arithmetic in float32: u = d / sqrt(((d0+1e-6)^2 + (d1+1e-6)^2) + (d2+1e-6)^2),
    v' = ((alpha*u1) + (beta*u2)) + v  (the authors' outs1*vector1 + outs2*vector2 + points order).

Usage:
    python3 tests/gen/reference_pipeline.py --check      # prune_test_vectors.json only (no torch needed)
    python3 tests/gen/reference_pipeline.py              # check + golden pipeline -> tests/fixtures/golden/
"""
import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from tmnet_rng import DEFAULT_SAMPLING_SEED, SplitMix64, stage_state  # noqa: E402

SHARED = os.environ.get("TMNET_SHARED", "/work/shared")
REF = os.path.join(SHARED, "reference")
GOLDEN = os.path.join(HERE, "..", "fixtures", "golden")

N_SAMPLES = 10000
TAU = 0.1
TAU_DECAY = 2.0


# ------------------------------------------------------------------------------------------------ template
def load_template(path=None):
    """sphere2562.obj in file order -> V0 float32 [2562,3] (f64 text -> f32, RNE), F0 int64 [5120,3] 0-based."""
    path = path or os.path.join(REF, "sphere2562.obj")
    v, f = [], []
    for line in open(path):
        if line.startswith("v "):
            v.append([float(t) for t in line.split()[1:4]])
        elif line.startswith("f "):
            f.append([int(t) - 1 for t in line.split()[1:4]])
    return np.array(v, dtype=np.float64).astype(np.float32), np.array(f, dtype=np.int64)


# ------------------------------------------------------------------------------------------------ sampling
class SamplingError(Exception):
    pass


def face_weights(V, F, live):
    """w_f = |(b-a) x (c-a)| in f64 from f32 coordinates, for the live faces (ascending id)."""
    T = V[F[live]].astype(np.float64)  # [L,3,3]
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    ab = b - a
    ac = c - a
    cx = ab[:, 1] * ac[:, 2] - ab[:, 2] * ac[:, 1]
    cy = ab[:, 2] * ac[:, 0] - ab[:, 0] * ac[:, 2]
    cz = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    return np.sqrt((cx * cx + cy * cy) + cz * cz)


def sample_points(V, F, live_mask, n, seed, stage):
    """docs/sampling.md. Returns (points f32 [n,3], face ids int64 [n] (ids into F, sorted ascending))."""
    rng = SplitMix64(stage_state(seed, stage))
    live = np.nonzero(live_mask)[0]
    if live.size == 0:
        raise SamplingError("no live faces")
    w = face_weights(V, F, live)
    cum = np.add.accumulate(w)  # sequential running sum in f64, face order
    total = float(cum[-1])
    if not np.isfinite(total) or total == 0.0:
        raise SamplingError("total area %r" % total)
    pick = rng.next_f64_block(n) * total
    idx = np.searchsorted(cum, pick, side="left")
    idx = np.clip(idx, 0, live.size - 1)
    fid = np.sort(live[idx], kind="stable")
    r1 = rng.next_f64_block(n)
    r2 = rng.next_f64_block(n)
    flip = (r1 + r2) > 1.0
    r1 = np.where(flip, 1.0 - r1, r1).astype(np.float32)
    r2 = np.where(flip, 1.0 - r2, r2).astype(np.float32)
    A = V[F[fid, 0]]
    B = V[F[fid, 1]]
    C = V[F[fid, 2]]
    P = (A + r1[:, None] * (B - A)) + r2[:, None] * (C - A)
    assert P.dtype == np.float32
    return P, fid.astype(np.int64)


# ------------------------------------------------------------------------------------------------ pruning
def face_errors(e, fid, n_faces):
    """face_err[f] = max(0, max_{s in f} e_s^2) in f32; nan_face[f] = some sample of f is NaN."""
    e = np.asarray(e, dtype=np.float32)
    err = e * e
    face_err = np.zeros(n_faces, dtype=np.float32)
    np.maximum.at(face_err, fid, np.where(np.isnan(err), np.float32(0), err))
    nan_face = np.zeros(n_faces, dtype=bool)
    nan_face[fid[np.isnan(err)]] = True
    return face_err, nan_face


def threshold(tau):
    return np.float32(tau / 10.0)


def live_rows(Farr):
    return Farr.sum(1) != 0  # the authors' criterion (removed faces are [0,0,0] rows)


def boundary_edges(Farr):
    """Undirected edges (a<b) used by exactly one live row, sorted lexicographically. int64 [E,2]."""
    T = Farr[live_rows(Farr)]
    if T.shape[0] == 0:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.concatenate((T[:, [0, 1]], T[:, [0, 2]], T[:, [1, 2]]), 0)
    e.sort(1)
    uniq, cnt = np.unique(e, axis=0, return_counts=True)
    return uniq[cnt == 1].astype(np.int64)


def cleanup(Farr):
    """The authors' single-pass cleanup (utils.py prune, after thresholding). Returns a new array."""
    Farr = Farr.copy()
    be = boundary_edges(Farr)
    if be.size:
        vs, cnt = np.unique(be.reshape(-1), return_counts=True)
        pinch = vs[cnt > 2]
        if pinch.size:
            hit = np.isin(Farr, pinch).any(1)
            Farr[hit] = 0
    vals, cnt = np.unique(Farr.reshape(-1), return_counts=True)  # includes the zeros of removed rows
    for vi in vals[cnt == 1]:  # ascending vertex order
        rows = np.nonzero((Farr == vi).any(1))[0]
        if rows.size == 0:
            continue
        Farr[rows[0]] = 0
    return Farr


def prune(Farr, face_err, nan_face, tau):
    """Threshold (+NaN) then cleanup. Farr: int64 [F,3] with zero rows for removed faces."""
    Farr = Farr.copy()
    kill = (face_err > threshold(tau)) | nan_face
    Farr[kill] = 0
    after_threshold = int(live_rows(Farr).sum())
    return cleanup(Farr), after_threshold


def boundary_info(Farr):
    """(edges [E,2], boundary vertices [B] ascending, pairs int64 [P,3] rows (v,a,b), loops)."""
    be = boundary_edges(Farr)
    if be.size == 0:
        return be, np.zeros(0, np.int64), np.zeros((0, 3), np.int64), 0
    verts = np.unique(be.reshape(-1))
    nb = {}
    for a, b in be:
        nb.setdefault(int(a), []).append(int(b))
        nb.setdefault(int(b), []).append(int(a))
    pairs = []
    for v in sorted(nb):
        ns = sorted(nb[v])
        for i in range(len(ns) - 1):
            pairs.append((v, ns[i], ns[i + 1]))
    # boundary loops = connected components of the boundary-edge graph
    parent = {v: v for v in nb}

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in be:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    loops = len({find(v) for v in nb})
    return be, verts.astype(np.int64), np.array(pairs, dtype=np.int64).reshape(-1, 3), loops


def refine(V2, pairs, alpha_beta):
    """V3 from V2 (f32), pairs (v,a,b) and alpha_beta f32 [P,2] (tanh outputs for pairs[:,0])."""
    V3 = V2.copy()
    if pairs.shape[0] == 0:
        return V3
    pv = V2[pairs[:, 0]]
    d1 = V2[pairs[:, 1]] - pv
    d2 = V2[pairs[:, 2]] - pv
    eps = np.float32(1e-6)

    def unit(d):
        t = d + eps
        n = np.sqrt((t[:, 0] * t[:, 0] + t[:, 1] * t[:, 1]) + t[:, 2] * t[:, 2])
        return d / n[:, None]

    u1, u2 = unit(d1), unit(d2)
    al = alpha_beta[:, 0:1].astype(np.float32)
    be = alpha_beta[:, 1:2].astype(np.float32)
    out = (al * u1 + be * u2) + pv
    assert out.dtype == np.float32
    for k in range(pairs.shape[0]):  # last write wins
        V3[pairs[k, 0]] = out[k]
    return V3


# ------------------------------------------------------------------------------------------------ test vectors
def check_prune_test_vectors(verbose=True):
    tv = json.load(open(os.path.join(REF, "prune_test_vectors.json")))
    V0, F0 = load_template()
    cen = V0.astype(np.float64)[F0].mean(1)
    results = {}
    # case A: faces with centroid z > 0.6 get face_err_sq 0.02 > 0.01
    fe = np.where(cen[:, 2] > 0.6, 0.02, 0.0).astype(np.float32)
    FA, kept_thr = prune(F0, fe, np.zeros(len(F0), bool), TAU)
    _, bv, pairs, loops = boundary_info(FA)
    got = {"kept_faces": int(live_rows(FA).sum()), "boundary_vertices": len(bv), "pairs": len(pairs)}
    want = {k: tv["A"][k] for k in got}
    assert got == want, ("case A", got, want)
    results["A"] = dict(got, loops=loops, kept_after_threshold=kept_thr)
    # case B: x > 0.7 cap + 3% random faces
    sel = (cen[:, 0] > 0.7) | (np.random.RandomState(0).rand(len(F0)) < 0.03)
    fe = np.where(sel, 0.02, 0.0).astype(np.float32)
    FB, kept_thr = prune(F0, fe, np.zeros(len(F0), bool), TAU)
    _, bv, pairs, loops = boundary_info(FB)
    removed = np.nonzero(~live_rows(FB))[0].tolist()
    got = {"kept_after_threshold": kept_thr, "kept_after_cleanup": int(live_rows(FB).sum()),
           "boundary_vertices": len(bv), "pairs": len(pairs), "removed_face_ids_after_cleanup": removed}
    want = {k: tv["B"][k] for k in got}
    assert got == want, ("case B", {k: (got[k], want[k]) for k in got if k != "removed_face_ids_after_cleanup"})
    results["B"] = {k: v for k, v in got.items() if k != "removed_face_ids_after_cleanup"}
    results["B"]["loops"] = loops
    if verbose:
        print("prune_test_vectors.json: case A", results["A"], "OK")
        print("prune_test_vectors.json: case B", results["B"], "+ %d removed ids OK" % len(removed))
    return results, FA, FB


# ------------------------------------------------------------------------------------------------ pipeline
def run_pipeline(model, z, V0, F0, seed=DEFAULT_SAMPLING_SEED, n=N_SAMPLES):
    """model: tmnet_torch.SVR_TMNet in eval mode; z: torch [latent]. Returns a dict of numpy results."""
    import torch

    def head(name, pts, pre=False):
        with torch.no_grad():
            return model.run_head(name, z, torch.from_numpy(np.ascontiguousarray(pts)), pre=pre).numpy()

    r = {}
    live0 = np.ones(len(F0), dtype=bool)
    V1 = head("decoder.0", V0)                                            # stage 1: absolute
    P1, fid1 = sample_points(V1, F0, live0, n, seed, 1)
    e1 = head("estimate", P1)[:, 0]
    fe1, nan1 = face_errors(e1, fid1, len(F0))
    F1, thr1 = prune(F0, fe1, nan1, TAU)
    V2 = head("decoder2.0", V1) + V1                                      # stage 2: offsets, all vertices
    P2, fid2 = sample_points(V2, F1, live_rows(F1), n, seed, 2)
    e2 = head("estimate2", P2)[:, 0]
    fe2, nan2 = face_errors(e2, fid2, len(F0))
    F2, thr2 = prune(F1, fe2, nan2, TAU / TAU_DECAY)
    be, bverts, pairs, loops = boundary_info(F2)
    ab = head("refine", V2[pairs[:, 0]]) if len(pairs) else np.zeros((0, 2), np.float32)
    V3 = refine(V2, pairs, ab)
    r.update(V1=V1, V2=V2, V3=V3, F1=F1, F2=F2, P1=P1, fid1=fid1, e1=e1, P2=P2, fid2=fid2, e2=e2,
             face_err1=fe1, face_err2=fe2, kept_thr1=thr1, kept_thr2=thr2, boundary_edges=be,
             boundary_vertices=bverts, pairs=pairs, loops=loops, alpha_beta=ab)
    return r


def summarize(r, n_faces):
    k1 = int(live_rows(r["F1"]).sum())
    k2 = int(live_rows(r["F2"]).sum())
    moved = int((r["V3"] != r["V2"]).any(1).sum())
    thr1, thr2 = threshold(TAU), threshold(TAU / TAU_DECAY)
    sampled1 = np.unique(r["fid1"])
    sampled2 = np.unique(r["fid2"])
    return {
        "faces": n_faces,
        "stage1": {"kept_after_threshold": r["kept_thr1"], "kept_after_cleanup": k1,
                   "pruned_fraction": 1 - k1 / n_faces, "faces_sampled": len(sampled1),
                   "e_min": float(r["e1"].min()), "e_max": float(r["e1"].max()),
                   "threshold_f32": float(thr1),
                   "min_abs_margin": float(np.abs(r["face_err1"][sampled1] - thr1).min())},
        "stage2": {"live_in": k1, "kept_after_threshold": r["kept_thr2"], "kept_after_cleanup": k2,
                   "pruned_fraction_of_live": 1 - k2 / k1, "pruned_fraction_total": 1 - k2 / n_faces,
                   "faces_sampled": len(sampled2),
                   "e_min": float(r["e2"].min()), "e_max": float(r["e2"].max()),
                   "threshold_f32": float(thr2),
                   "min_abs_margin": float(np.abs(r["face_err2"][sampled2] - thr2).min())},
        "boundary": {"edges": len(r["boundary_edges"]), "vertices": len(r["boundary_vertices"]),
                     "pairs": len(r["pairs"]), "loops": r["loops"], "vertices_moved": moved,
                     "max_move": float(np.abs(r["V3"] - r["V2"]).max())},
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true", help="only check prune_test_vectors.json")
    args = ap.parse_args()
    res, FA, FB = check_prune_test_vectors()
    if args.check:
        return
    import torch
    import detweights as D
    import tmnet_torch as T
    from bundle import write_bundle

    # template (spec section 3 checksums) so that Rust tests need no /work/shared
    V0, F0 = load_template()
    import hashlib
    hv = hashlib.sha256(V0.astype("<f4").tobytes()).hexdigest()
    hf = hashlib.sha256(F0.astype("<i4").tobytes()).hexdigest()
    # spec section 3 abbreviates this as 67e89391...dcc16; the real digest ends ...9cdc16 (typo in the spec)
    assert hv == "67e89391e9859354cec41e3343cc951702c7117294dcea44f5836af6e99cdc16", hv
    assert hf.startswith("2a7ded4a") and hf.endswith("926aa"), hf
    write_bundle(GOLDEN, "template", [("V0", V0), ("F0", F0.astype(np.int32))],
                 {"source": "shared/reference/sphere2562.obj (file order; 1-based faces made 0-based)",
                  "v_f32_sha256": hv, "f_i32_sha256": hf}, "tests/gen/reference_pipeline.py")
    print("wrote tests/fixtures/golden/template.{json,bin} (sphere2562: v sha256 %s, f sha256 %s)" % (hv, hf))

    # prune_test_vectors.json cases A/B, expanded to full masks + boundary pairs (our neighbour order)
    cen = V0.astype(np.float64)[F0].mean(1)
    errA = np.where(cen[:, 2] > 0.6, 0.02, 0.0).astype(np.float32)
    errB = np.where((cen[:, 0] > 0.7) | (np.random.RandomState(0).rand(len(F0)) < 0.03), 0.02, 0.0).astype(np.float32)
    arrays = []
    for case, err, Fc in (("A", errA, FA), ("B", errB, FB)):
        _, bv, pairs, _ = boundary_info(Fc)
        arrays += [(case + "_face_err", err), (case + "_kept", live_rows(Fc).astype(np.uint8)),
                   (case + "_boundary_vertices", bv.astype(np.int32)), (case + "_pairs", pairs.astype(np.int32))]
    write_bundle(GOLDEN, "prune_cases", arrays,
                 dict(res, tau=TAU, threshold_f32=float(threshold(TAU)),
                      notes="prune_test_vectors.json cases A and B: per-face errors (squared, compared with "
                            "f32(tau/10)), kept masks after threshold+cleanup, boundary vertices, pairs (v,a,b) "
                            "with a<b consecutive ascending boundary neighbours. Case A: centroid z > 0.6; "
                            "case B: centroid x > 0.7 or numpy RandomState(0).rand(5120) < 0.03 (centroids "
                            "in f64 from the f32 template)."),
                 "tests/gen/reference_pipeline.py")
    print("wrote tests/fixtures/golden/prune_cases.{json,bin}")
    torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))

    x = np.load(os.path.join(REF, "p2m_sample_1a0bc9ab_00_tmnet_input.npy"))
    for tag, cfg in (("full", T.FULL), ("small", T.SMALL)):
        model = T.SVR_TMNet(cfg).eval()
        if tag == "full":
            T.assert_official_keys(model)
        model.load_state_dict({k: torch.from_numpy(v) for k, v in D.state_dict(D.DEFAULT_SEED, cfg)})
        with torch.no_grad():
            z = model.encode(torch.from_numpy(x)[None])[0]
        r = run_pipeline(model, z, V0, F0)
        s = summarize(r, len(F0))
        print("pipeline_%s:" % tag, json.dumps(s, indent=1))
        # the fixture is only useful if it exercises pruning and refinement
        assert 0.05 <= s["stage1"]["pruned_fraction"] <= 0.40, s["stage1"]
        assert 0.05 <= s["stage2"]["pruned_fraction_of_live"] <= 0.40, s["stage2"]
        assert s["boundary"]["vertices"] > 0 and s["boundary"]["vertices_moved"] > 0
        meta = dict(s, detweights_seed="0x%016x" % D.DEFAULT_SEED, arch=tag,
                    enc_width=cfg.enc_width, latent=cfg.latent, pool=cfg.pool,
                    sampling_seed="0x%016x" % DEFAULT_SAMPLING_SEED,
                    n_samples=N_SAMPLES, tau1=TAU, tau2=TAU / TAU_DECAY,
                    input="p2m_sample_1a0bc9ab_00_tmnet_input.npy (= tensor 'input' of encoder_full.json)",
                    notes="kept masks: 1 = face alive; removed faces are [0,0,0] rows in the authors' array. "
                          "samples are sorted by face id; *_first100 = the first 100 of 10000. "
                          "pairs: rows (v,a,b), a<b consecutive ascending boundary neighbours of v; "
                          "alpha_beta: refine head (tanh) output per pair row; V3 = last write wins. "
                          "samplesK_sha256 / fidK_sha256: sha256 of all 10000 points (f32 LE [N,3]) / "
                          "face ids (i64 LE) of stage K.")
        import hashlib
        for k in ("1", "2"):
            meta["samples%s_sha256" % k] = hashlib.sha256(r["P" + k].astype("<f4").tobytes()).hexdigest()
            meta["fid%s_sha256" % k] = hashlib.sha256(r["fid" + k].astype("<i8").tobytes()).hexdigest()
        arrays = [
            ("z", z.numpy().astype(np.float32)),
            ("kept1", live_rows(r["F1"]).astype(np.uint8)),
            ("kept2", live_rows(r["F2"]).astype(np.uint8)),
            ("V1", r["V1"]), ("V2", r["V2"]), ("V3", r["V3"]),
            ("face_err1", r["face_err1"]), ("face_err2", r["face_err2"]),
            ("samples1_first100", r["P1"][:100]), ("samples1_fid_first100", r["fid1"][:100]),
            ("e1_first100", r["e1"][:100]),
            ("samples2_first100", r["P2"][:100]), ("samples2_fid_first100", r["fid2"][:100]),
            ("e2_first100", r["e2"][:100]),
            ("boundary_vertices", r["boundary_vertices"].astype(np.int32)),
            ("pairs", r["pairs"].astype(np.int32)),
            ("alpha_beta", r["alpha_beta"].astype(np.float32)),
        ]
        idx = write_bundle(GOLDEN, "pipeline_" + tag, arrays, meta, "tests/gen/reference_pipeline.py")
        print("wrote tests/fixtures/golden/pipeline_%s.{json,bin}: %d bytes, sha256 %s"
              % (tag, idx["blob_bytes"], idx["blob_sha256"]))


if __name__ == "__main__":
    main()
