#!/usr/bin/env python3
"""Training step times, ours (`tmnet-lite train`, the burn trainer) against PyTorch, side by side.

Issue #23's benchmark. For each step kind and thread count it runs a short `tmnet-lite train start`
on the built-in procedural data (`--data synthetic:64`) and reads the per-step seconds from the
run's `log.csv` (median after the warm-up steps), then times the same step of the same network in
PyTorch (train/torch/tmnet_train.py's modules, CPU, `torch.set_num_threads`), and prints both, the
ratio ours / PyTorch and the achieved GFLOP/s (forward + backward FLOPs of the PyTorch step counted
by `torch.utils.flop_counter`, the same network for both).

Step kinds (batch 16, 128 px, latent 512, heads 256-128-64 unless told otherwise):
  image     subnet 1: ResNet-18 + deform1 + estimate1 (2500 samples), Chamfer + regularisers + MSE
  ae        the `ae` stage: PointNet on 2562 GT points + deform1 on 2562 random sphere points,
            Chamfer; ours once per `--backends` entry (`burn`: autodiff, `fast`: the hand-written
            step of issue #23, `tmnet-lite train start --backend fast`)
  aeimage   subnet 1 with `--input points`: PointNet on 2500 GT points + deform1 on the template
  estimate  the `estimate` stage: frozen encoder and deformations, estimate1 + estimate2 trained
  subnet3   the refinement head on the stage-2 mesh's boundary vertices + sample Chamfer

Differences that make the comparison approximate (printed with the table): the burn trainer's
heads have batch norm, PyTorch's here do not; our subnet3 trains only boundary vertices (how many
depends on the pruning of an untrained model), PyTorch's refinement here runs on 10 % of the
vertices; our step time includes the trainer's geometry (k-d trees, sampling) and data loading,
PyTorch's includes its nearest-neighbour search (scipy k-d trees) but not data loading. For `ae`,
PyTorch's step deforms the 2562 template vertices and adds the edge loss, ours deforms 2562 random
sphere points without it (the `ae` stage's loss); the dense layers, which dominate, are the same.

  python3 bench/train_steps.py --cli target/release/tmnet-lite --threads 1,2 [--kinds image,ae] [--steps 5] [--backends burn,fast]
"""
import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "train", "torch"))

SCHEDULE = {
    "image": ("subnet1:{n}", "subnet1", []),
    "ae": ("ae:{n}", "ae", ["--input", "points", "--input-points", "2562", "--gt-points", "2562"]),
    "aeimage": ("subnet1:{n}", "subnet1", ["--input", "points", "--input-points", "2500"]),
    "estimate": ("subnet1:1,estimate:{n}", "estimate", []),
    "subnet3": ("subnet1:1,subnet2:1,subnet3:{n}", "subnet3", []),
}


def ours(cli, kind, threads, a, backend="burn"):
    sched, stage, extra = SCHEDULE[kind]
    if backend != "burn":
        extra = extra + ["--backend", backend]
    n = a.warmup + a.steps
    with tempfile.TemporaryDirectory() as d:
        run = os.path.join(d, "run")
        cmd = [cli, "train", "start", "--run-dir", run, "--data", "synthetic:64", "--schedule", sched.format(n=n),
               "--batch", str(a.batch), "--input-size", str(a.size), "--latent", str(a.latent),
               "--head-widths", a.widths, "--threads", str(threads), "--ckpt-every", "100000",
               "--val-every", "100000", "--val-shapes", "1", "--recalibrate-at-subnet2", "0"] + extra
        r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
        rows = [row for row in csv.DictReader(open(os.path.join(run, "log.csv"))) if row["stage"] == stage]
    secs = [float(row["step_s"]) for row in rows][a.warmup:]
    return statistics.median(secs)


def torch_step(kind, threads, a):
    import torch
    import torch.nn.functional as F
    from torch.utils.flop_counter import FlopCounterMode
    import tmnet_train as T

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    widths = [int(w) for w in a.widths.split(",")]
    model = T.TmNet(a.latent, widths, "points" if kind in ("ae", "aeimage") else "image")
    sv, sf = T.load_sphere()
    sphere = torch.from_numpy(sv).unsqueeze(0).expand(a.batch, -1, -1)
    faces = torch.from_numpy(sf)
    edges = torch.from_numpy(T.mesh_edges(sf))
    b = a.batch
    x = torch.rand(b, 3, a.size, a.size)
    cloud = torch.rand(b, 2500, 3) - 0.5
    gt = torch.rand(b, 2562, 3) - 0.5
    heads = model.heads
    if kind == "image":
        params = list(model.resnet.parameters()) + list(heads["deform1"].parameters()) + list(heads["estimate1"].parameters())
    elif kind in ("ae", "aeimage"):
        params = list(model.pointnet.parameters()) + list(heads["deform1"].parameters())
    elif kind == "estimate":
        params = list(heads["estimate1"].parameters()) + list(heads["estimate2"].parameters())
    else:
        params = list(heads["refine"].parameters())
    opt = torch.optim.Adam(params, lr=1e-4)

    def step():
        if kind in ("image", "ae", "aeimage"):
            z = model.pointnet(cloud) if kind != "image" else model.resnet(x)
            v1 = heads["deform1"](sphere, z)
            loss = T.chamfer(v1, gt) + 0.05 * T.edge_loss(v1, edges)
            if kind == "image":
                smp = T.sample_surface(v1.detach(), faces, 2500)
                loss = loss + F.mse_loss(heads["estimate1"](smp, z)[..., 0], torch.rand(b, 2500))
        else:
            with torch.no_grad():
                z = model.resnet(x)
                v1 = heads["deform1"](sphere, z)
                v2 = v1 + heads["deform2"](sphere, z)
            if kind == "estimate":
                s1 = T.sample_surface(v1, faces, 2500)
                s2 = T.sample_surface(v2, faces, 2500)
                loss = F.mse_loss(heads["estimate1"](s1, z)[..., 0], torch.rand(b, 2500)) + \
                    F.mse_loss(heads["estimate2"](s2, z)[..., 0], torch.rand(b, 2500))
            else:
                nb = sv.shape[0] // 10
                ab = heads["refine"](v2[:, :nb], z)
                v3 = torch.cat([v2[:, :nb] + 0.01 * ab.sum(2, keepdim=True), v2[:, nb:]], 1)
                loss = T.chamfer(T.sample_surface(v3, faces, 2500), gt)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    with FlopCounterMode(display=False) as fc:
        step()
    flops = fc.get_total_flops()
    for _ in range(a.warmup):
        step()
    secs = []
    for _ in range(a.steps):
        t = time.perf_counter()
        step()
        secs.append(time.perf_counter() - t)
    return statistics.median(secs), flops


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default=os.path.join(HERE, "..", "target", "release", "tmnet-lite"),
                    help="tmnet-lite built with --features train")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--kinds", default="image,ae,estimate,subnet3")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--latent", type=int, default=512)
    ap.add_argument("--widths", default="256,128,64")
    ap.add_argument("--steps", type=int, default=5, help="timed steps (median)")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--backends", default="burn,fast", help="our backends timed for the `ae` kind")
    a = ap.parse_args()
    print(f"batch {a.batch}, {a.size} px, latent {a.latent}, heads {a.widths}; median of {a.steps} steps "
          f"after {a.warmup} warm-up; FLOPs: PyTorch's step, forward + backward\n")
    print("| step | threads | ours (backend) | ours s/step | PyTorch s/step | ours / PyTorch | burn / ours | GFLOP/step | ours GFLOP/s | PyTorch GFLOP/s |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for kind in a.kinds.split(","):
        for t in [int(x) for x in a.threads.split(",")]:
            backends = a.backends.split(",") if kind == "ae" else ["burn"]
            times = {b: ours(a.cli, kind, t, a, b) for b in backends}
            p, flops = torch_step(kind, t, a)
            g = flops / 1e9
            for b, o in times.items():
                vs = f"{times['burn'] / o:.2f}" if "burn" in times else "-"
                print(f"| {kind} | {t} | {b} | {o:.3f} | {p:.3f} | {o / p:.2f} | {vs} | {g:.1f} | {g / o:.1f} | {g / p:.1f} |", flush=True)


if __name__ == "__main__":
    main()
