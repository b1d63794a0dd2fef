#!/usr/bin/env python3
"""Cross-check the tmnet-lite-eval metrics against SciPy.

Writes seeded random point sets to a temporary directory, runs the Rust example
`metrics_cli` (built once with `cargo build -p tmnet-lite-eval --example metrics_cli --release`)
on them and compares:

* Chamfer (both directions and the sum) with scipy.spatial.cKDTree — relative error <= 1e-5;
* F-score precision/recall with the same cKDTree distances — identical up to one point;
* EMD with scipy.optimize.linear_sum_assignment on the float64 cost matrix (<= 2000 points)
  — relative gap (rust - exact) / exact in [0, 1%], and the Rust dual lower bound <= exact;
* ICP recovering a known rigid motion — rotation error < 1e-3 rad, translation error < 1e-4.

Prints a table and exits non-zero if a check fails.

Usage: python3 eval/python/check_metrics.py [--quick] [--keep DIR]
Needs numpy and scipy. Point files are raw little-endian float32 xyz triples.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def build_cli():
    """Builds metrics_cli in release mode and returns the executable path."""
    cmd = ["cargo", "build", "-p", "tmnet-lite-eval", "--example", "metrics_cli", "--release",
           "--message-format=json-render-diagnostics"]
    out = subprocess.run(cmd, cwd=REPO, check=True, stdout=subprocess.PIPE, text=True).stdout
    exe = None
    for line in out.splitlines():
        try:
            msg = json.loads(line)
        except json.JSONDecodeError:
            continue
        if msg.get("reason") == "compiler-artifact" and msg.get("target", {}).get("name") == "metrics_cli":
            exe = msg.get("executable") or exe
    if not exe:
        sys.exit("could not find the metrics_cli executable in cargo's output")
    return exe


class Runner:
    def __init__(self, exe, tmp):
        self.exe, self.tmp, self.n = exe, tmp, 0

    def write(self, pts):
        self.n += 1
        path = os.path.join(self.tmp, f"p{self.n}.f32")
        np.ascontiguousarray(pts, dtype="<f4").tofile(path)
        return path

    def run(self, cmd, a, b, *extra):
        pa, pb = self.write(a), self.write(b)
        out = subprocess.run([self.exe, cmd, pa, pb, *extra], check=True, stdout=subprocess.PIPE, text=True).stdout
        return json.loads(out)


# ---------------------------------------------------------------- point sets (all float32)

def uniform(rng, n):
    return rng.random((n, 3)).astype(np.float32)


def sphere_surface(rng, n, r=0.5):
    v = rng.normal(size=(n, 3))
    return (r * v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def gaussian(rng, n, s=0.3):
    return (rng.normal(size=(n, 3)) * s).astype(np.float32)


def box_surface(rng, n, size=(1.0, 0.6, 0.3)):
    size = np.asarray(size)
    p = rng.random((n, 3)) * size
    face = rng.integers(0, 3, n)
    side = rng.random(n) < 0.5
    p[np.arange(n), face] = np.where(side, 0.0, size[face])
    return (p - size / 2).astype(np.float32)


def chair_like(rng, n):
    """A thin, disconnected shape (seat + 4 legs + back), the regime TMNet cares about."""
    parts = [((-.25, -.05, -.25), (.25, 0., .25), 4), ((-.25, 0., .2), (.25, .5, .25), 3)]
    for x in (-.22, .19):
        for z in (-.22, .19):
            parts.append(((x, -.5, z), (x + .03, -.05, z + .03), 1))
    w = np.array([p[2] for p in parts], float)
    k = rng.choice(len(parts), n, p=w / w.sum())
    lo = np.array([parts[i][0] for i in k])
    hi = np.array([parts[i][1] for i in k])
    return (lo + rng.random((n, 3)) * (hi - lo)).astype(np.float32)


def random_rotation(rng, angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def rot_angle(r):
    c = (np.trace(r) - 1) / 2
    s = np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2
    return float(np.arctan2(s, c))


# ---------------------------------------------------------------- checks

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller EMD sizes (<= 1000 points)")
    ap.add_argument("--keep", help="write the point files here instead of a temporary directory")
    args = ap.parse_args()

    exe = build_cli()
    rows = []  # (metric, case, rust, reference, error, limit, ok, seconds)

    def add(metric, case, rust, ref, err, limit, secs, ok=None):
        ok = (err <= limit) if ok is None else ok
        rows.append((metric, case, rust, ref, err, limit, ok, secs))

    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = args.keep or tmpdir
        os.makedirs(tmp, exist_ok=True)
        r = Runner(exe, tmp)
        rng = np.random.default_rng(20190901)

        # Chamfer + F-score ------------------------------------------------------
        cases = [
            ("uniform 10000 vs 10000", uniform(rng, 10000), uniform(rng, 10000)),
            ("sphere 2048 vs gauss 3000", sphere_surface(rng, 2048), gaussian(rng, 3000)),
            ("chair-like 10000 vs box 2500", chair_like(rng, 10000), box_surface(rng, 2500)),
            ("1 vs 5", uniform(rng, 1), uniform(rng, 5)),
            ("duplicates 500 vs 400", np.repeat(uniform(rng, 50), 10, 0), uniform(rng, 400)),
            ("offset +100, 3000 vs 3000", uniform(rng, 3000) + np.float32(100), uniform(rng, 3000) + np.float32(100)),
        ]
        for name, a, b in cases:
            out = r.run("chamfer", a, b)
            a64, b64 = a.astype(np.float64), b.astype(np.float64)
            t = time.perf_counter()
            dab = cKDTree(b64).query(a64)[0] ** 2
            dba = cKDTree(a64).query(b64)[0] ** 2
            ref_t = time.perf_counter() - t
            ref = {"a_to_b": dab.mean(), "b_to_a": dba.mean(), "cd": dab.mean() + dba.mean()}
            for key in ("cd", "a_to_b", "b_to_a"):
                rel = abs(out[key] - ref[key]) / max(abs(ref[key]), 1e-300)
                add(f"chamfer.{key}", name, out[key], ref[key], rel, 1e-5,
                    f"{out['seconds'] * 1e3:.1f} ms (scipy {ref_t * 1e3:.1f} ms)" if key == "cd" else "")
            thr = [0.002, 0.0001]
            f = r.run("fscore", a, b, "--thr", ",".join(map(str, thr)), "--squared")["fscore"]
            for k, t2 in enumerate(thr):
                p_ref = float(np.mean(dab < t2))
                r_ref = float(np.mean(dba < t2))
                # Allow one point of difference for distances that tie with the threshold in float32.
                err = max(abs(f[k]["precision"] - p_ref) * len(a), abs(f[k]["recall"] - r_ref) * len(b))
                add(f"fscore@{t2} (sq)", name, f[k]["f"], 2 * p_ref * r_ref / max(p_ref + r_ref, 1e-300) if p_ref + r_ref > 0 else 0.0,
                    err, 1.0, "")

        # EMD ----------------------------------------------------------------------
        sizes = [(100, "uniform vs uniform"), (500, "sphere vs gauss"), (1000, "chair-like vs box"),
                 (2000, "chair-like vs chair-like")]
        if args.quick:
            sizes = sizes[:3]
        for n, kind in sizes:
            if kind == "uniform vs uniform":
                a, b = uniform(rng, n), uniform(rng, n)
            elif kind == "sphere vs gauss":
                a, b = sphere_surface(rng, n), gaussian(rng, n)
            elif kind == "chair-like vs box":
                a, b = chair_like(rng, n), box_surface(rng, n)
            else:
                a, b = chair_like(rng, n), chair_like(rng, n) * np.float32(1.05)
            out = r.run("emd", a, b)
            t = time.perf_counter()
            c = cdist(a.astype(np.float64), b.astype(np.float64))
            ri, ci = linear_sum_assignment(c)
            exact = c[ri, ci].mean()
            ref_t = time.perf_counter() - t
            gap = (out["emd"] - exact) / exact
            lb_ok = out["lower_bound"] <= exact * (1 + 1e-6)
            add("emd", f"{kind} {n}", out["emd"], exact, gap, 0.01,
                f"{out['seconds'] * 1e3:.0f} ms (scipy {ref_t * 1e3:.0f} ms)", ok=(-1e-9 <= gap <= 0.01 and lb_ok))
            add("emd.lower_bound", f"{kind} {n}", out["lower_bound"], exact,
                (exact - out["lower_bound"]) / exact, 0.01, "", ok=lb_ok)

        # ICP ----------------------------------------------------------------------
        icp_cases = [
            ("box surface 5000, 0.2 rad", box_surface(rng, 5000), 0.2, 0.05, 1.0),
            ("chair-like 10000, 0.1 rad", chair_like(rng, 10000), 0.1, 0.03, 1.0),
            ("box 4000, 50% subset, 0.15 rad", box_surface(rng, 4000), 0.15, 0.04, 0.5),
        ]
        for name, target, angle, tnorm, frac in icp_cases:
            rot = random_rotation(rng, angle)
            tr = rng.normal(size=3)
            tr *= tnorm / np.linalg.norm(tr)
            idx = rng.permutation(len(target))[: int(frac * len(target))]
            # source = inverse motion of (a subset of) target, so ICP should return (rot, tr).
            src = ((target[idx].astype(np.float64) - tr) @ rot).astype(np.float32)
            out = r.run("icp", src, target, "--max-iter", "200")
            r_est, t_est = np.array(out["r"]), np.array(out["t"])
            rot_err = rot_angle(r_est.T @ rot)
            t_err = float(np.linalg.norm(t_est - tr))
            add("icp.rotation (rad)", name, rot_angle(r_est), angle, rot_err, 1e-3,
                f"{out['seconds'] * 1e3:.0f} ms, {out['iterations']} it")
            add("icp.translation", name, float(np.linalg.norm(t_est)), tnorm, t_err, 1e-4, "")

    # ------------------------------------------------------------------ table
    head = ("metric", "case", "rust", "reference", "error", "limit", "ok", "time")
    body = [(m, c, f"{x:.9g}", f"{y:.9g}", f"{e:.2e}", f"{l:g}", "yes" if ok else "NO", s)
            for (m, c, x, y, e, l, ok, s) in rows]
    widths = [max(len(str(row[i])) for row in [head] + body) for i in range(len(head))]
    line = lambda row: "| " + " | ".join(str(v).ljust(w) for v, w in zip(row, widths)) + " |"
    print(line(head))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in body:
        print(line(row))
    bad = [row for row in rows if not row[6]]
    print(f"\n{len(rows) - len(bad)}/{len(rows)} checks passed"
          " (chamfer: relative error; fscore: points of difference; emd: (rust - exact) / exact;"
          " icp: rotation angle / translation norm of the error)")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
