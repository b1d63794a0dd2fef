#!/usr/bin/env python3
"""Check an exported model against the PyTorch network it came from, through the product.

Runs `tmnet-lite reconstruct --no-prune --stages S` on a fixed input (a GT cloud for a TMNet-AE
run, view 0 for an image run) and compares the vertices with the run's eval-mode forward pass:
stage 1's `deform1(V0)`, or with `--stages 2` also stage 2's `V1 + deform2(V1)` (a `deform2` run). Prints the largest vertex difference; exits 1 above the tolerance.

  python3 train/torch/check_export.py --run RUN --model X.tmw --data DATASET [--cli tmnet-lite] [--stages 2]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tmnet_train as T  # noqa: E402


def read_obj_vertices(path):
    return np.array([[float(x) for x in l.split()[1:4]] for l in open(path) if l.startswith("v ")], np.float32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", required=True, help="run directory, or safetensors from `tmnet-weights export` "
                    "(then the check is of the import: --model the .tmw it was exported from)")
    ap.add_argument("--model", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--cli", default="tmnet-lite")
    ap.add_argument("--shape", type=int, default=0, help="index into the val split")
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--stages", type=int, default=1, choices=(1, 2))
    a = ap.parse_args()
    run = os.path.expanduser(a.run)
    if os.path.isdir(run):
        cfg = json.load(open(os.path.join(run, "config.json")))
        st = torch.load(os.path.join(run, "state.pt"), map_location="cpu")
        model = T.build_model(cfg)
        model.load_state_dict(st["model"])
    else:
        latent, widths, size, fourier = T.init_arch(run)
        sd, _ = T.read_safetensors(run)
        stage = "ae" if "pc_encoder.0.conv1.weight" in sd else "finetune"
        cfg = dict(stage=stage, latent=latent, widths=widths, input_size=size, est_fourier=fourier, input_points=2500)
        model = T.build_model(cfg)
        T.import_authors(model, sd)
    model.eval()
    ds = T.Dataset(a.data, "val", None, cfg["input_size"])
    sv, _ = T.load_sphere()
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "m.obj")
        cmd = [a.cli, "reconstruct", "-m", a.model, "--no-prune", "--stages", str(a.stages), "-o", out, "-q"]
        with torch.no_grad():
            if cfg["stage"] == "ae":
                cloud = ds.fixed_cloud(a.shape, cfg["input_points"])
                ply = os.path.join(tmp, "c.ply")
                with open(ply, "w") as f:
                    f.write("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
                            "property float z\nend_header\n" % len(cloud))
                    for p in cloud.numpy():
                        f.write("%.9g %.9g %.9g\n" % tuple(p))
                z = model.pointnet(cloud.unsqueeze(0))
                cmd += ["--points", ply]
            else:
                # The network is checked on the pixels the CLI fed it (--save-input), so that the
                # CLI's framing of the file does not enter the comparison.
                img = os.path.join(ds.root, "shapes", ds.shapes[a.shape]["id"], "view_00.png")
                seen = os.path.join(tmp, "seen.png")
                subprocess.run(cmd + [img, "--no-crop", "--save-input", seen], check=True)
                from PIL import Image
                px = np.asarray(Image.open(seen).convert("RGB")).transpose(2, 0, 1).copy()
                z = model.resnet(torch.from_numpy(px).float().div(255.0).unsqueeze(0))
                cmd = None
            v1 = model.heads["deform1"](torch.from_numpy(sv).unsqueeze(0), z)
            if a.stages == 2:
                v1 = v1 + model.heads["deform2"](v1, z)
            v1 = v1[0].numpy()
        if cmd is not None:
            subprocess.run(cmd, check=True)
        got = read_obj_vertices(out)
    if got.shape != v1.shape:
        sys.exit(f"vertex count {got.shape} vs {v1.shape}")
    err = float(np.abs(got - v1).max())
    print(f"stage-{a.stages} vertices: max |core - torch| = {err:.3e} over {len(v1)} vertices (tolerance {a.tol:g})")
    sys.exit(0 if err <= a.tol else 1)


if __name__ == "__main__":
    main()
