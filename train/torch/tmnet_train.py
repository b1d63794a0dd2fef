#!/usr/bin/env python3
"""TMNet in PyTorch: the staged recipe of issue #22 (CPU or CUDA), exported to tmnet-lite's compact names.

Stages (each resumes from its run directory after any interruption: `state.pt` is written atomically):

  ae        PointNet (3-64-128-1024, max, fc + ReLU) -> deform1 on the sphere: TMNet-AE stage 1 on GT
            point clouds, every category of the dataset. No CNN in the step.
  latent    ResNet-18 regresses the frozen AE latent of each shape from its views (3D-LMNet's latent
            matching); targets are computed once per shape from a fixed cloud.
  finetune  image -> ResNet-18 -> deform1, end to end on the vertex Chamfer loss (+ edge), the AE's
            decoder as the start.
  estimate  estimate1 on the frozen image model: per-sample distance of stage 1's surface to the truth.
  deform2   the authors' subnet 2 on the frozen stage 1: stage 1 is pruned as the core prunes it
            (estimate1 on area-weighted samples, max e^2 > tau1/10, the authors' cleanup), then
            V2 = V1 + deform2([V1 ; z]) learns on the Chamfer loss of the kept surface's samples.
  estimate2 estimate2 (started from estimate1, or with --keep-estimate2 from the init's own) on the
            kept surface of V2.
  refine    the authors' subnet 3 on the frozen stages 1-2: both prunes as the core prunes, then each
            open-boundary vertex of the kept faces moves by alpha u1 + beta u2 in the plane of its two
            boundary edges ((alpha, beta) = tanh(refine([p_v ; z])), core::topology::refine); loss =
            Chamfer of the kept surface's samples + w_boundary L_boundary + w_disp L_disp
            (train_subnet3.py).
  export    writes safetensors with canonical names (batch norm folded) and the model metadata, for
            `tmnet-weights convert X.safetensors -o X.tmw` (docs/weights-tool.md).

The heads have no batch norm (they export as plain dense layers: the trained function is the shipped
one, no train/eval gap); the first head layer is split into xyz and latent parts (the latent part
once per shape), as in the Rust trainer and the engine. The PointNet's convolutions keep a batch norm
over points (statistics of batch x points values, stable in eval mode).

  python3 train/torch/tmnet_train.py ae --data ~/.cache/tmnet-lite/datasets/v1 --run ~/.cache/tmnet-lite/torch/ae1 --minutes 60
  python3 train/torch/tmnet_train.py export --run ~/.cache/tmnet-lite/torch/ae1 --out ae1.safetensors
  tmnet-weights convert ae1.safetensors -o ae1.tmw --dtype f16

Data: the tmnet-lite dataset format (docs/dataset.md): manifest.json, splits, shapes/<id>/points.bin
(n x 6 f32: xyz, normal), view_XX.png (RGBA). Images are preprocessed exactly as the core does
(Pillow bilinear resize of RGBA, alpha-0 pixels onto black, /255).
"""
import argparse
import json
import math
import os
import struct
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
SHARED = os.environ.get("TMNET_SHARED", os.path.join(HERE, "..", "..", "..", "shared"))


# ------------------------------------------------------------------------------------------------
# Template and data
# ------------------------------------------------------------------------------------------------

def load_sphere():
    path = os.path.join(SHARED, "reference", "sphere2562.obj")
    v, f = [], []
    for line in open(path):
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            f.append([int(x) - 1 for x in line.split()[1:4]])
    return np.asarray(v, np.float32), np.asarray(f, np.int64)


def mesh_edges(faces):
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0)


class Dataset:
    """Shapes of one split, their points in memory, views loaded (and cached) on demand."""

    def __init__(self, root, split, categories=None, input_size=128, max_views=0):
        self.root = os.path.expanduser(root)
        man = json.load(open(os.path.join(self.root, "manifest.json")))
        shapes = man["shapes"]
        ids = [l.strip() for l in open(os.path.join(self.root, "splits", split + ".txt")) if l.strip()]
        by_id = {s["id"]: s for s in shapes}
        self.shapes = [by_id[i] for i in ids if (not categories or by_id[i]["category"] in categories)]
        self.input_size = input_size
        self.max_views = max_views
        self.points = []
        for s in self.shapes:
            a = np.fromfile(os.path.join(self.root, "shapes", s["id"], "points.bin"), dtype="<f4").reshape(-1, 6)
            self.points.append(torch.from_numpy(a[:, :3].copy()))
        self.cache = {}

    def __len__(self):
        return len(self.shapes)

    def n_views(self, i):
        n = int(self.shapes[i]["n_views"])
        return min(n, self.max_views) if self.max_views else n

    def view(self, i, v):
        key = (i, v)
        t = self.cache.get(key)
        if t is None:
            from PIL import Image
            p = os.path.join(self.root, "shapes", self.shapes[i]["id"], "view_%02d.png" % v)
            im = Image.open(p).convert("RGBA").resize((self.input_size, self.input_size), Image.BILINEAR)
            a = np.asarray(im).copy()
            a[a[:, :, 3] == 0, :3] = 0
            t = torch.from_numpy(a[:, :, :3].transpose(2, 0, 1).copy())  # uint8 CHW
            self.cache[key] = t
        return t

    def cloud(self, i, n, gen):
        p = self.points[i]
        idx = torch.randint(0, p.shape[0], (n,), generator=gen)
        return p[idx]

    def fixed_cloud(self, i, n, seed=2019):
        g = torch.Generator().manual_seed(seed * 1000003 + i)
        return self.cloud(i, n, g)


# ------------------------------------------------------------------------------------------------
# Network (canonical layout of docs/weights-format.md section 6)
# ------------------------------------------------------------------------------------------------

class Head(nn.Module):
    """l1 on [xyz; z] (split: lx on xyz, lz on z), ReLU, l2, ReLU, l3, ReLU, l4, activation."""

    def __init__(self, latent, widths, k, act, zero_out=False, fourier=0):
        super().__init__()
        w1, w2, w3 = widths
        self.fourier = fourier
        self.lx = nn.Linear(3 + 6 * fourier, w1, bias=False)
        self.lz = nn.Linear(latent, w1)
        self.l2 = nn.Linear(w1, w2)
        self.l3 = nn.Linear(w2, w3)
        self.l4 = nn.Linear(w3, k)
        self.act = act
        if zero_out:
            nn.init.zeros_(self.l4.weight)
            nn.init.zeros_(self.l4.bias)
        if act == "sigmoid":
            # Start every estimate near 0.05 (the Rust trainer's EST_INIT_MEAN): a sigmoid that starts
            # at 0.5 saturates towards 0 within a few steps and stops learning.
            nn.init.zeros_(self.l4.weight)
            nn.init.constant_(self.l4.bias, math.log(0.05 / 0.95))

    def rows(self, pts):
        """Per-point input: xyz, then sin/cos(2^k pi x) per octave (core::topology::features)."""
        if not self.fourier:
            return pts
        feats = [pts]
        for k in range(self.fourier):
            a = pts * (math.pi * (1 << k))
            feats += [torch.sin(a), torch.cos(a)]
        return torch.cat(feats, dim=-1)

    def forward(self, pts, z):
        """pts [B,N,3], z [B,latent] -> [B,N,K]."""
        h = F.relu(self.lx(self.rows(pts)) + self.lz(z).unsqueeze(1))
        h = F.relu(self.l2(h))
        h = F.relu(self.l3(h))
        y = self.l4(h)
        return torch.tanh(y) if self.act == "tanh" else torch.sigmoid(y)

    def canonical(self, name):
        w1 = torch.cat([self.lx.weight, self.lz.weight], 1)
        out = {f"{name}.l1.weight": w1, f"{name}.l1.bias": self.lz.bias}
        for i, l in ((2, self.l2), (3, self.l3), (4, self.l4)):
            out[f"{name}.l{i}.weight"] = l.weight
            out[f"{name}.l{i}.bias"] = l.bias
        return out


class PointNet(nn.Module):
    def __init__(self, latent):
        super().__init__()
        self.c1, self.c2, self.c3 = nn.Linear(3, 64), nn.Linear(64, 128), nn.Linear(128, 1024)
        self.b1, self.b2, self.b3 = nn.BatchNorm1d(64), nn.BatchNorm1d(128), nn.BatchNorm1d(1024)
        self.fc = nn.Linear(1024, latent)

    @staticmethod
    def _bn(bn, x):
        b, n, c = x.shape
        return bn(x.reshape(b * n, c)).reshape(b, n, c)

    def forward(self, pts):
        x = F.relu(self._bn(self.b1, self.c1(pts)))
        x = F.relu(self._bn(self.b2, self.c2(x)))
        x = self._bn(self.b3, self.c3(x))
        x = x.max(dim=1).values
        return F.relu(self.fc(x))

    def canonical(self):
        out = {}
        for i, (l, bn) in enumerate(((self.c1, self.b1), (self.c2, self.b2), (self.c3, self.b3)), 1):
            w, b = fold(l.weight, l.bias, bn)
            out[f"pointnet.conv{i}.weight"] = w
            out[f"pointnet.conv{i}.bias"] = b
        out["pointnet.fc.weight"] = self.fc.weight
        out["pointnet.fc.bias"] = self.fc.bias
        return out


def fold(w, b, bn):
    w = w.detach().double()
    s = bn.weight.detach().double() / torch.sqrt(bn.running_var.double() + bn.eps)
    b0 = torch.zeros(w.shape[0], dtype=torch.float64) if b is None else b.detach().double()
    wf = w * s.reshape(-1, *([1] * (w.dim() - 1)))
    bf = s * (b0 - bn.running_mean.double()) + bn.bias.detach().double()
    return wf.float(), bf.float()


class BasicBlock(nn.Module):
    def __init__(self, cin, c, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, c, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, c, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c)
        self.down = None
        if stride != 1 or cin != c:
            self.down = nn.Sequential(nn.Conv2d(cin, c, 1, stride, bias=False), nn.BatchNorm2d(c))

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.down is None else self.down(x)))


class ResNet18(nn.Module):
    def __init__(self, latent, width=64):
        super().__init__()
        self.conv1 = nn.Conv2d(3, width, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        chans = [width, width * 2, width * 4, width * 8]
        layers, cin = [], width
        for li, c in enumerate(chans):
            blocks = [BasicBlock(cin, c, 1 if li == 0 else 2), BasicBlock(c, c, 1)]
            layers.append(nn.Sequential(*blocks))
            cin = c
        self.layers = nn.ModuleList(layers)
        self.fc = nn.Linear(width * 8, latent)
        self.width = width

    def features(self, x):
        """The pooled trunk features the last layer maps to the latent."""
        x = F.max_pool2d(F.relu(self.bn1(self.conv1(x))), 3, 2, 1)
        for l in self.layers:
            x = l(x)
        return x.mean(dim=(2, 3))

    def forward(self, x):
        return self.fc(self.features(x))

    def canonical(self):
        out = {}
        w, b = fold(self.conv1.weight, None, self.bn1)
        out["encoder.conv1.weight"], out["encoder.conv1.bias"] = w, b
        for li, layer in enumerate(self.layers, 1):
            for bi, blk in enumerate(layer):
                p = f"encoder.layer{li}.{bi}"
                out[f"{p}.conv1.weight"], out[f"{p}.conv1.bias"] = fold(blk.conv1.weight, None, blk.bn1)
                out[f"{p}.conv2.weight"], out[f"{p}.conv2.bias"] = fold(blk.conv2.weight, None, blk.bn2)
                if blk.down is not None:
                    out[f"{p}.downsample.weight"], out[f"{p}.downsample.bias"] = fold(blk.down[0].weight, None, blk.down[1])
        out["encoder.fc.weight"], out["encoder.fc.bias"] = self.fc.weight, self.fc.bias
        return out


HEADS = (("deform1", 3, "tanh"), ("estimate1", 1, "sigmoid"), ("deform2", 3, "tanh"),
         ("estimate2", 1, "sigmoid"), ("refine", 2, "tanh"))


class TmNet(nn.Module):
    def __init__(self, latent, widths, encoder, est_fourier=0):
        super().__init__()
        self.latent, self.widths = latent, tuple(widths)
        self.pointnet = PointNet(latent) if encoder in ("points", "both") else None
        self.resnet = ResNet18(latent) if encoder in ("image", "both") else None
        self.heads = nn.ModuleDict({n: Head(latent, widths, k, a, zero_out=(n in ("deform2", "refine")),
                                            fourier=est_fourier if a == "sigmoid" else 0)
                                    for n, k, a in HEADS})


# ------------------------------------------------------------------------------------------------
# Losses
# ------------------------------------------------------------------------------------------------

def nn_indices(a, b):
    """Nearest-neighbour indices both ways for a [B,N,3], b [B,M,3] (no gradient): k-d trees on the
    CPU, one dense distance matrix per item on a GPU (no host round trip)."""
    if a.is_cuda:
        with torch.no_grad():
            ia = torch.empty(a.shape[:2], dtype=torch.long, device=a.device)
            ib = torch.empty(b.shape[:2], dtype=torch.long, device=a.device)
            for i in range(a.shape[0]):
                d = torch.cdist(a[i], b[i])
                ia[i], ib[i] = d.argmin(dim=1), d.argmin(dim=0)
        return ia, ib
    from scipy.spatial import cKDTree
    an = a.detach().cpu().numpy()
    bn = b.detach().cpu().numpy()
    ia = np.empty(an.shape[:2], np.int64)
    ib = np.empty(bn.shape[:2], np.int64)
    for i in range(an.shape[0]):
        ia[i] = cKDTree(bn[i]).query(an[i], workers=-1)[1]
        ib[i] = cKDTree(an[i]).query(bn[i], workers=-1)[1]
    return torch.from_numpy(ia).to(a.device), torch.from_numpy(ib).to(a.device)


def gather_pts(p, idx):
    return torch.gather(p, 1, idx.unsqueeze(2).expand(-1, -1, 3))


def chamfer(pred, gt):
    """The authors' squared Chamfer, mean d1 + mean d2; gradient to both sides through the matched
    points (same value and gradient as the dense form)."""
    ia, ib = nn_indices(pred, gt)
    d1 = ((pred - gather_pts(gt, ia)) ** 2).sum(2)
    d2 = ((gt - gather_pts(pred, ib)) ** 2).sum(2)
    return d1.mean() + d2.mean()


def edge_loss(v, edges):
    e = v[:, edges[:, 0]] - v[:, edges[:, 1]]
    return (e ** 2).sum(2).mean()


def sample_surface(v, faces, n, gen=None):
    """Area-weighted samples on the mesh (v [B,V,3]): differentiable in v, areas fixed."""
    return sample_surface_alive(v, faces, None, n, gen)[0]


def sample_surface_alive(v, faces, alive, n, gen=None):
    """sample_surface on the live faces only (alive [B,F] bool, or None for every face): dead faces
    get weight 0. Returns the samples and each sample's face."""
    a, b, c = v[:, faces[:, 0]], v[:, faces[:, 1]], v[:, faces[:, 2]]
    with torch.no_grad():
        area = torch.linalg.norm(torch.cross(b - a, c - a, dim=2), dim=2)
        area = area + 1e-12 if alive is None else (area + 1e-30) * alive.float()
        fid = torch.multinomial(area, n, replacement=True, generator=gen)
        r1 = torch.rand(v.shape[0], n, 1, device=v.device, generator=gen)
        r2 = torch.rand(v.shape[0], n, 1, device=v.device, generator=gen)
        s = r1.sqrt()
        wa, wb, wc = 1 - s, s * (1 - r2), s * r2
    g = lambda t: torch.gather(t, 1, fid.unsqueeze(2).expand(-1, -1, 3))
    return wa * g(a) + wb * g(b) + wc * g(c), fid


def cleanup_np(faces, alive):
    """core::topology::prune::cleanup, one pass: faces on a pinch vertex (more than two boundary-edge
    ends), then faces on a vertex used once counting removed rows as [0, 0, 0]."""
    alive = alive.copy()
    live = faces[alive]
    if len(live):
        e = np.sort(np.concatenate([live[:, [0, 1]], live[:, [1, 2]], live[:, [2, 0]]]), axis=1)
        u, cnt = np.unique(e, axis=0, return_counts=True)
        ends = np.bincount(u[cnt == 1].ravel(), minlength=int(faces.max()) + 1)
        pinch = ends > 2
        if pinch.any():
            alive &= ~pinch[faces].any(axis=1)
    entries = np.where(alive[:, None], faces, 0)
    uses = np.bincount(entries.ravel(), minlength=int(faces.max()) + 1)
    single = uses == 1
    if single.any():
        alive &= ~single[faces].any(axis=1)
    return alive


def face_errors(shape, fid, e):
    """core::topology::prune::face_errors on a batch: per face max(0, max e^2 of its samples); a NaN
    estimate makes its face +inf (always pruned)."""
    sq = torch.nan_to_num(e * e, nan=float("inf"))
    return torch.zeros(shape, device=e.device).scatter_reduce(1, fid, sq, reduce="amax")


def prune_like_core(head, v, z, faces, faces_np, alive, tau, n, gen=None, chunk=4):
    """The core's estimate-and-prune step on a batch (no gradient): n area-weighted samples of the
    live surface, the estimator's error per sample, per face the max e^2, faces over tau / 10
    removed, then the cleanup. Returns the new alive mask [B,F] (an item that would lose every
    face keeps its previous mask: the core refuses such a mesh)."""
    with torch.no_grad():
        smp, fid = sample_surface_alive(v, faces, alive, n, gen)
        e = torch.cat([head(smp[i:i + chunk], z[i:i + chunk])[..., 0] for i in range(0, v.shape[0], chunk)])
        cut = prune_faces(face_errors(alive.shape, fid, e), alive, tau, faces_np)
        keep_all = ~cut.any(dim=1, keepdim=True)
        return torch.where(keep_all, alive, cut)


def prune_faces(face_err, alive, tau, faces_np):
    """core::topology::prune::{prune, cleanup} on a batch: live faces with face_err > tau / 10 go,
    then each item's cleanup. face_err, alive [B,F]; returns the new alive mask."""
    cut = (alive & ~(face_err > tau / 10.0)).cpu().numpy()
    return torch.from_numpy(np.stack([cleanup_np(faces_np, a) for a in cut])).to(alive.device)


def edge_loss_alive(v, edges, edge_face, alive):
    """Edge loss over the edges of live faces (edge_face [E,2]: the two faces of each edge)."""
    live = alive[:, edge_face[:, 0]] | alive[:, edge_face[:, 1]]
    e = v[:, edges[:, 0]] - v[:, edges[:, 1]]
    w = live.float()
    return ((e ** 2).sum(2) * w).sum() / w.sum().clamp(min=1)


def edge_faces(faces, edges):
    """For each edge of mesh_edges(faces), the (up to) two faces that contain it."""
    index = {(int(a), int(b)): i for i, (a, b) in enumerate(edges)}
    out = np.full((len(edges), 2), -1, np.int64)
    for f, tri in enumerate(faces):
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            k = index[(int(min(a, b)), int(max(a, b)))]
            out[k, 0 if out[k, 0] < 0 else 1] = f
    out[out[:, 1] < 0, 1] = out[out[:, 1] < 0, 0]
    return out


def boundary_pairs_np(faces, alive, last_only=True):
    """core::topology::boundary::boundary_pairs (rows (v, a, b), v ascending); with last_only only
    the last pair of each vertex, the one core::topology::refine::apply writes."""
    live = faces[alive]
    if not len(live):
        return np.zeros((0, 3), np.int64)
    e = np.sort(np.concatenate([live[:, [0, 1]], live[:, [1, 2]], live[:, [2, 0]]]), axis=1)
    u, cnt = np.unique(e, axis=0, return_counts=True)
    b = u[cnt == 1]
    if not len(b):
        return np.zeros((0, 3), np.int64)
    d = np.concatenate([b, b[:, ::-1]])
    d = d[np.lexsort((d[:, 1], d[:, 0]))]
    same = d[:-1, 0] == d[1:, 0]
    pairs = np.stack([d[:-1, 0][same], d[:-1, 1][same], d[1:, 1][same]], axis=1)
    if not len(pairs) or not last_only:
        return pairs.astype(np.int64).reshape(-1, 3)
    last = np.r_[pairs[1:, 0] != pairs[:-1, 0], True]
    return pairs[last]


def edge_unit(frm, to):
    """core::topology::refine::edge_unit: (to - frm) / ||(to - frm) + 1e-6|| (1e-6 per component)."""
    d = to - frm
    return d / torch.linalg.norm(d + 1e-6, dim=-1, keepdim=True)


def refine_batch(head, v, z, faces_np, alive):
    """Stage 3 on a batch: V3 = V2 with every boundary vertex of the live faces moved by
    alpha u1 + beta u2 (u1, u2 the unit vectors to its two boundary neighbours, no gradient;
    (alpha, beta) = refine([p_v ; z])). Returns V3, the pairs [B,P,3] (padded with 0) and their
    mask [B,P]."""
    al = alive.cpu().numpy()
    per = [boundary_pairs_np(faces_np, a) for a in al]
    p = max(1, max(len(x) for x in per))
    pairs = np.zeros((len(per), p, 3), np.int64)
    mask = np.zeros((len(per), p), bool)
    for i, x in enumerate(per):
        pairs[i, :len(x)] = x
        mask[i, :len(x)] = True
    pairs = torch.from_numpy(pairs).to(v.device)
    mask = torch.from_numpy(mask).to(v.device)
    pv, pa, pb = (gather_pts(v, pairs[..., k]) for k in range(3))
    with torch.no_grad():
        u1, u2 = edge_unit(pv, pa), edge_unit(pv, pb)
    ab = head(pv.detach(), z)
    disp = (ab[..., :1] * u1 + ab[..., 1:] * u2) * mask.unsqueeze(2).float()
    # v is unique per item, so adding the displacements is the core's "write in pair order".
    v3 = v + torch.zeros_like(v).scatter_add(1, pairs[..., :1].expand(-1, -1, 3), disp)
    return v3, pairs, mask


def boundary_loss(v3, pairs, mask):
    """The authors' L_boundary on the refined positions: per pair ||n(v - a) + n(v - b)||_1 with
    n(x) = x / ||x + 1e-6|| (wants a, v, b on a line), mean over pairs."""
    pv, pa, pb = (gather_pts(v3, pairs[..., k]) for k in range(3))
    t = (edge_unit(pa, pv) + edge_unit(pb, pv)).abs().sum(2)
    w = mask.float()
    return (t * w).sum() / w.sum().clamp(min=1)


def disp_loss(v3, v, pairs, mask):
    """The authors' L_disp: mean |p' - p| (L1, per coordinate) over the boundary vertices."""
    d = (gather_pts(v3, pairs[..., 0]) - gather_pts(v, pairs[..., 0])).abs()
    w = mask.float().unsqueeze(2).expand_as(d)
    return (d * w).sum() / w.sum().clamp(min=1)


# ------------------------------------------------------------------------------------------------
# Runs
# ------------------------------------------------------------------------------------------------

def save_state(run, state):
    tmp = os.path.join(run, "state.pt.tmp")
    torch.save(state, tmp)
    os.replace(tmp, os.path.join(run, "state.pt"))


def log_row(run, row):
    path = os.path.join(run, "log.csv")
    new = not os.path.exists(path)
    with open(path, "a") as f:
        if new:
            f.write(",".join(row.keys()) + "\n")
        f.write(",".join(str(v) for v in row.values()) + "\n")


def batch_images(ds, items, dev):
    return torch.stack([ds.view(i, v) for i, v in items]).to(dev).float().div_(255.0)


def augment(x, strength, gen):
    """Photo-like jitter of a batch [B,3,H,W] on its black background: scale and shift (the object
    stays inside the frame mostly), brightness and colour gains. Black stays black, as the core
    composites every transparent pixel onto the model's background."""
    if strength <= 0:
        return x
    b = x.shape[0]
    r = lambda *shape: torch.rand(*shape, generator=gen).to(x.device) * 2 - 1
    scale = 1 + 0.15 * strength * r(b)
    shift = 0.1 * strength * r(b, 2)
    theta = torch.zeros(b, 2, 3, device=x.device)
    theta[:, 0, 0] = 1 / scale
    theta[:, 1, 1] = 1 / scale
    theta[:, :, 2] = shift
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    x = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    gain = (1 + 0.25 * strength * r(b, 1, 1, 1)) * (1 + 0.1 * strength * r(b, 3, 1, 1))
    return (x * gain).clamp_(0, 1)


def spaced(n, k):
    """k indices spread evenly over range(n) (every category of a sorted split)."""
    k = min(k, n)
    return [int(i * n / k) for i in range(k)]


def evaluate(model, stage, ds, sphere, cfg, dev, limit=64, faces=None):
    """Mean vertex Chamfer (x1000) of the eval-mode stage-1 mesh on `limit` evenly spread shapes
    (view 0; for an AE run the fixed input cloud), and with `faces` also the Chamfer of 10 000
    area-weighted surface samples (fixed generator) to the GT points: the vertex term alone does
    not see triangles stretched across gaps, the evaluation's surface samples do."""
    model.eval()
    tot, k = 0.0, 0
    stot = 0.0
    sgen = torch.Generator().manual_seed(7)
    ids_all = spaced(len(ds), limit)
    with torch.no_grad():
        for s in range(0, len(ids_all), 16):
            ids = ids_all[s:s + 16]
            gt = torch.stack([ds.fixed_cloud(i, cfg["gt_points"], seed=7) for i in ids]).to(dev)
            if stage == "ae":
                z = model.pointnet(torch.stack([ds.fixed_cloud(i, cfg["input_points"]) for i in ids]).to(dev))
            else:
                z = model.resnet(batch_images(ds, [(i, 0) for i in ids], dev))
            v1 = model.heads["deform1"](sphere.expand(len(ids), -1, -1), z)
            smp = sample_surface(v1, faces, 10000, sgen) if faces is not None else None
            for j in range(len(ids)):
                tot += float(chamfer(v1[j:j + 1], gt[j:j + 1]))
                if smp is not None:
                    stot += float(chamfer(smp[j:j + 1], gt[j:j + 1]))
                k += 1
    model.train()
    if faces is None:
        return 1000.0 * tot / max(k, 1)
    return 1000.0 * tot / max(k, 1), 1000.0 * stot / max(k, 1)


ENCODER = {"ae": "points", "latent": "both", "finetune": "image", "estimate": "image", "deform2": "image",
           "estimate2": "image", "refine": "image"}


def evaluate_kept(model, ds, faces, cfg, dev, pair, limit=64):
    """Chamfer (x1000) of 10 000 samples of a kept surface to the GT points, on `limit` evenly
    spread validation shapes (view 0, fixed generator), for two vertex sets on the same faces:
    `pair(z, gen)` returns (va, vb, alive)."""
    model.eval()
    gen = torch.Generator(device=dev).manual_seed(7)
    ta = tb = 0.0
    ids_all = spaced(len(ds), limit)
    with torch.no_grad():
        for s in range(0, len(ids_all), 16):
            ids = ids_all[s:s + 16]
            gt = torch.stack([ds.fixed_cloud(i, cfg["gt_points"], seed=7) for i in ids]).to(dev)
            z = model.resnet(batch_images(ds, [(i, 0) for i in ids], dev))
            va, vb, alive = pair(z, gen)
            sa, _ = sample_surface_alive(va, faces, alive, 10000, gen)
            sb, _ = sample_surface_alive(vb, faces, alive, 10000, gen)
            for j in range(len(ids)):
                ta += float(chamfer(sa[j:j + 1], gt[j:j + 1]))
                tb += float(chamfer(sb[j:j + 1], gt[j:j + 1]))
    model.train()
    k = max(len(ids_all), 1)
    return 1000.0 * ta / k, 1000.0 * tb / k


def evaluate_stage2(model, ds, sphere, faces, faces_np, cfg, dev, limit=64):
    """Stage 2, pruned as the core prunes: the kept surface's Chamfer with the stage-1 positions
    and with V2 = V1 + deform2."""
    tau1 = float(str(cfg.get("tau", "0.1,0.05")).split(",")[0])

    def pair(z, gen):
        v1 = model.heads["deform1"](sphere.expand(z.shape[0], -1, -1), z)
        alive = torch.ones(z.shape[0], faces.shape[0], dtype=torch.bool, device=dev)
        alive = prune_like_core(model.heads["estimate1"], v1, z, faces, faces_np, alive, tau1,
                                cfg.get("prune_samples", 10000), gen)
        return v1, v1 + model.heads["deform2"](v1, z), alive
    return evaluate_kept(model, ds, faces, cfg, dev, pair, limit)


def evaluate_stage3(model, ds, sphere, faces, faces_np, cfg, dev, limit=64):
    """Stage 3, both prunes as the core runs them: the surface stage 2 keeps, with V2 and with
    the refined V3."""
    tau1, tau2 = (float(t) for t in str(cfg.get("tau", "0.1,0.05")).split(",")[:2])

    def pair(z, gen):
        v2, alive = stage2_pruned(model, sphere, faces, faces_np, z, tau1, tau2, cfg.get("prune_samples", 10000), gen)
        return v2, refine_batch(model.heads["refine"], v2, z, faces_np, alive)[0], alive
    return evaluate_kept(model, ds, faces, cfg, dev, pair, limit)


# Validation of the stages trained on a pruned surface: (function, what, first, second).
KEPT_VAL = {"deform2": (evaluate_stage2, "pruned-surface", "stage 1", "stage 2"),
            "refine": (evaluate_stage3, "stage-2 kept-surface", "V2", "refined V3")}


def stage2_pruned(model, sphere, faces, faces_np, z, tau1, tau2, n, gen=None):
    """Stages 1 and 2 with both prunes, as the core runs them (no gradient): V2 and the mask of the
    faces the second prune keeps."""
    with torch.no_grad():
        v1 = model.heads["deform1"](sphere.expand(z.shape[0], -1, -1), z)
        alive = torch.ones(z.shape[0], faces.shape[0], dtype=torch.bool, device=z.device)
        alive = prune_like_core(model.heads["estimate1"], v1, z, faces, faces_np, alive, tau1, n, gen)
        v2 = v1 + model.heads["deform2"](v1, z)
        alive = prune_like_core(model.heads["estimate2"], v2, z, faces, faces_np, alive, tau2, n, gen)
    return v2, alive


def build_model(cfg):
    return TmNet(cfg["latent"], [int(w) for w in str(cfg["widths"]).split(",")], ENCODER[cfg["stage"]],
                 est_fourier=cfg.get("est_fourier", 0))


def true_distance(points, ds, ids, trees):
    """Distance of each of points [B,N,3] to the nearest of its shape's GT points."""
    from scipy.spatial import cKDTree
    out = np.empty(points.shape[:2], np.float32)
    pn = points.detach().cpu().numpy()
    for j, i in enumerate(ids):
        t = trees.get(i)
        if t is None:
            t = trees[i] = cKDTree(ds.points[i].numpy())
        out[j] = t.query(pn[j], workers=-1)[0]
    return torch.from_numpy(out).to(points.device)


def read_safetensors(path):
    """{name: torch tensor} of a safetensors file (F32/F16/BF16/I64), and its __metadata__."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    meta = header.pop("__metadata__", {})
    out = {}
    for k, v in header.items():
        a, b = v["data_offsets"]
        raw = data[a:b]
        if v["dtype"] == "BF16":
            t = torch.frombuffer(bytearray(raw), dtype=torch.bfloat16).float()
        else:
            dt = {"F32": np.float32, "F16": np.float16, "I64": np.int64, "F64": np.float64}[v["dtype"]]
            t = torch.from_numpy(np.frombuffer(raw, dtype=dt).copy())
            if t.dtype in (torch.float16, torch.float64):
                t = t.float()
        out[k] = t.reshape(v["shape"])
    return out, meta


AUTHOR_HEADS = {"decoder.0": "deform1", "estimate": "estimate1", "decoder2.0": "deform2",
                "estimate2": "estimate2", "refine": "refine"}


def import_authors(model, sd, eps=1e-5):
    """Load a state dict in the authors' layout, as `tmnet-weights export MODEL.tmw` writes it
    (identity batch norms after folding), into `model`: restarting from a committed model file.
    Head batch norms are folded into the dense layers (the heads here have none)."""
    def bn_fold(w, b, pre):
        g, beta = sd[pre + ".weight"], sd[pre + ".bias"]
        s = g / torch.sqrt(sd[pre + ".running_var"] + eps)
        return w * s.reshape(-1, *([1] * (w.dim() - 1))), s * (b - sd[pre + ".running_mean"]) + beta
    taken = 0
    with torch.no_grad():
        for src, name in AUTHOR_HEADS.items():
            if src + ".conv1.weight" not in sd:
                continue
            h = model.heads[name]
            w1, b1 = bn_fold(sd[src + ".conv1.weight"][..., 0], sd[src + ".conv1.bias"], src + ".bn1")
            p = h.lx.weight.shape[1]
            if w1.shape[1] != p + h.lz.weight.shape[1]:
                raise SystemExit(f"{src}.conv1: {w1.shape[1]} inputs, this run's head has {p} + latent")
            h.lx.weight.copy_(w1[:, :p])
            h.lz.weight.copy_(w1[:, p:])
            h.lz.bias.copy_(b1)
            for i, l in ((2, h.l2), (3, h.l3)):
                w, b = bn_fold(sd[f"{src}.conv{i}.weight"][..., 0], sd[f"{src}.conv{i}.bias"], f"{src}.bn{i}")
                l.weight.copy_(w)
                l.bias.copy_(b)
            h.l4.weight.copy_(sd[src + ".conv4.weight"][..., 0])
            h.l4.bias.copy_(sd[src + ".conv4.bias"])
            taken += 1
        if model.pointnet is not None and "pc_encoder.0.conv1.weight" in sd:
            pn = model.pointnet
            for i, (l, bn) in enumerate(((pn.c1, pn.b1), (pn.c2, pn.b2), (pn.c3, pn.b3)), 1):
                l.weight.copy_(sd[f"pc_encoder.0.conv{i}.weight"][..., 0])
                l.bias.copy_(sd[f"pc_encoder.0.conv{i}.bias"])
                for k in ("weight", "bias", "running_mean", "running_var"):
                    getattr(bn, k).copy_(sd[f"pc_encoder.0.bn{i}.{k}"])
            w, b = bn_fold(sd["pc_encoder.1.weight"], sd["pc_encoder.1.bias"], "pc_encoder.2")
            pn.fc.weight.copy_(w)
            pn.fc.bias.copy_(b)
            taken += 1
        if model.resnet is not None and "encoder.conv1.weight" in sd:
            r = model.resnet
            def put_bn(bn, pre):
                for k in ("weight", "bias", "running_mean", "running_var"):
                    getattr(bn, k).copy_(sd[f"{pre}.{k}"])
            r.conv1.weight.copy_(sd["encoder.conv1.weight"])
            put_bn(r.bn1, "encoder.bn1")
            for li, layer in enumerate(r.layers, 1):
                for bi, blk in enumerate(layer):
                    p = f"encoder.layer{li}.{bi}"
                    blk.conv1.weight.copy_(sd[p + ".conv1.weight"])
                    put_bn(blk.bn1, p + ".bn1")
                    blk.conv2.weight.copy_(sd[p + ".conv2.weight"])
                    put_bn(blk.bn2, p + ".bn2")
                    if blk.down is not None:
                        blk.down[0].weight.copy_(sd[p + ".downsample.0.weight"])
                        put_bn(blk.down[1], p + ".downsample.1")
            r.fc.weight.copy_(sd["encoder.fc.weight"])
            r.fc.bias.copy_(sd["encoder.fc.bias"])
            taken += 1
    return taken


def init_from(model, path, dev):
    """Start from a run directory (its state.pt) or from `tmnet-weights export` safetensors."""
    path = os.path.expanduser(path)
    if os.path.isdir(path):
        ist = torch.load(os.path.join(path, "state.pt"), map_location=dev)
        own = model.state_dict()
        keep = {k: v for k, v in ist["model"].items() if k in own and own[k].shape == v.shape}
        model.load_state_dict(keep, strict=False)
        print(f"init from {path}: {len(keep)} tensors taken, {len(own) - len(keep)} fresh", flush=True)
    else:
        sd, _ = read_safetensors(path)
        n = import_authors(model, sd)
        print(f"init from {path}: {n} modules taken (authors' layout)", flush=True)


def init_encoder_from(model, path, dev):
    """Take only the image encoder (ResNet-18) from a run directory or exported safetensors: a latent
    run on a new autoencoder starts from an earlier image model's encoder (e.g. the shipped default)."""
    path = os.path.expanduser(path)
    if os.path.isdir(path):
        ist = torch.load(os.path.join(path, "state.pt"), map_location=dev)["model"]
        own = model.resnet.state_dict()
        keep = {k[len("resnet."):]: v for k, v in ist.items()
                if k.startswith("resnet.") and k[len("resnet."):] in own}
        if len(keep) != len(own):
            sys.exit(f"{path}: {len(keep)} of the encoder's {len(own)} tensors")
        model.resnet.load_state_dict(keep)
    else:
        sd, _ = read_safetensors(path)
        enc = {k: v for k, v in sd.items() if k.startswith("encoder.")}
        if not enc or import_authors(model, enc) != 1:
            sys.exit(f"{path}: no image encoder (encoder.*) in it")
    print(f"image encoder from {path}", flush=True)


def init_heads_from(model, path, heads, dev):
    """Take the named heads (e.g. `estimate1,deform2`) from a run directory or exported safetensors:
    a stage on a new stage 1 starts from an earlier model's head instead of a fresh one."""
    path = os.path.expanduser(path)
    if os.path.isdir(path):
        ist = torch.load(os.path.join(path, "state.pt"), map_location=dev)["model"]
        for h in heads:
            own = model.heads[h].state_dict()
            pre = f"heads.{h}."
            keep = {k[len(pre):]: v for k, v in ist.items() if k.startswith(pre) and k[len(pre):] in own}
            if len(keep) != len(own):
                sys.exit(f"{path}: {len(keep)} of head {h}'s {len(own)} tensors")
            model.heads[h].load_state_dict(keep)
    else:
        sd, _ = read_safetensors(path)
        src = {v: k for k, v in AUTHOR_HEADS.items()}
        for h in heads:
            part = {k: v for k, v in sd.items() if k.startswith(src[h] + ".")}
            if not part or import_authors(model, part) != 1:
                sys.exit(f"{path}: no head {h} ({src[h]}.*) in it")
    print(f"heads {','.join(heads)} from {path}", flush=True)


def refit_fc(resnet, train, targets, dev, views, ridge=1e-3):
    """Least-squares refit of the encoder's last layer to the latent targets, on the pooled features of
    `views` views of every training shape (eval mode, no augmentation): an encoder trained for an
    earlier autoencoder's latents starts on the new ones without relearning its trunk."""
    resnet.eval()
    feats, tgt = [], []
    with torch.no_grad():
        items = [(i, v) for i in range(len(train)) for v in range(min(views, train.n_views(i)))]
        for s in range(0, len(items), 64):
            chunk = items[s:s + 64]
            feats.append(resnet.features(batch_images(train, chunk, dev)).double())
            tgt.append(targets[[i for i, _ in chunk]].double())
        X = torch.cat(feats)
        X = torch.cat([X, torch.ones(X.shape[0], 1, dtype=X.dtype, device=X.device)], 1)
        T = torch.cat(tgt)
        before = float(((X[:, :-1].float() @ resnet.fc.weight.T + resnet.fc.bias - T.float()) ** 2).mean())
        A = X.T @ X
        A += ridge * float(A.diagonal().mean()) * torch.eye(A.shape[0], dtype=A.dtype, device=A.device)
        W = torch.linalg.solve(A, X.T @ T)
        after = float(((X @ W - T) ** 2).mean())
        resnet.fc.weight.copy_(W[:-1].T.float())
        resnet.fc.bias.copy_(W[-1].float())
    print(f"refit fc on {X.shape[0]} images: mse {before:.5f} -> {after:.5f}", flush=True)


def init_arch(path):
    """(latent, widths, input_size) of what `init_from` would load."""
    path = os.path.expanduser(path)
    if os.path.isdir(path):
        c = json.load(open(os.path.join(path, "config.json")))
        return c["latent"], c["widths"], c["input_size"], c.get("est_fourier", 0)
    sd, meta = read_safetensors(path)
    m = {k: v for k, _, v in json.loads(meta.get("tmnet_lite.metadata", "[]"))} if meta else {}
    w = [sd[f"decoder.0.conv{i}.weight"].shape[0] for i in (1, 2, 3)]
    latent = sd["decoder.0.conv1.weight"].shape[1] - 3
    ei = m.get("estimator_input", "xyz")
    fourier = int(ei.split("fourier")[1]) if "fourier" in ei else 0
    return latent, ",".join(map(str, w)), int(m.get("input_size", 128)), fourier


def cmd_train(args):
    torch.set_num_threads(args.threads)
    dev = torch.device(args.device)
    run = os.path.expanduser(args.run)
    os.makedirs(run, exist_ok=True)
    cfg_path = os.path.join(run, "config.json")
    if os.path.exists(cfg_path):
        cfg = json.load(open(cfg_path))
        if cfg["stage"] != args.cmd:
            sys.exit(f"{run} is a '{cfg['stage']}' run, not '{args.cmd}'")
    else:
        cfg = dict(stage=args.cmd, data=args.data, latent=args.latent, widths=args.widths, batch=args.batch,
                   input_points=args.input_points, gt_points=args.gt_points, samples=args.samples,
                   w_edge=args.w_edge, w_sample=args.w_sample, input_size=args.input_size,
                   categories=args.categories, seed=args.seed, init=args.init, max_views=args.max_views,
                   aug=args.aug, est_fourier=args.est_fourier, tau=args.tau, prune_samples=args.prune_samples,
                   init_encoder=args.init_encoder, init_heads=args.init_heads,
                   init_heads_from=args.init_heads_from)
        if args.init:
            # Architecture from the run or model file this one starts from.
            cfg["latent"], cfg["widths"], cfg["input_size"], f = init_arch(args.init)
            if args.cmd != "estimate":
                cfg["est_fourier"] = f
        json.dump(cfg, open(cfg_path, "w"), indent=1)
    cats = [c for c in (cfg["categories"] or "").split(",") if c]
    train = Dataset(cfg["data"], "train", cats, cfg["input_size"], cfg["max_views"])
    val = Dataset(cfg["data"], "val", cats, cfg["input_size"])
    print(f"{len(train)} train shapes, {len(val)} val shapes", flush=True)
    sv, sf = load_sphere()
    sphere = torch.from_numpy(sv).to(dev).unsqueeze(0)
    faces = torch.from_numpy(sf).to(dev)
    edges_np = mesh_edges(sf)
    edges = torch.from_numpy(edges_np).to(dev)
    stage = cfg["stage"]
    edge_face = torch.from_numpy(edge_faces(sf, edges_np)).to(dev) if stage == "deform2" else None
    tau1 = float(str(cfg.get("tau", "0.1,0.05")).split(",")[0])
    model = build_model(cfg).to(dev)
    state_path = os.path.join(run, "state.pt")
    step = 0
    st = None
    if os.path.exists(state_path):
        st = torch.load(state_path, map_location=dev)
        model.load_state_dict(st["model"])
        step = st["step"]
    elif cfg["init"]:
        init_from(model, cfg["init"], dev)
        if cfg.get("init_encoder"):
            init_encoder_from(model, cfg["init_encoder"], dev)
        if stage == "estimate2" and not args.keep_estimate2:
            # The authors alias estimate2 to estimate1 at the start of subnet 2: start from it.
            model.heads["estimate2"].load_state_dict(model.heads["estimate1"].state_dict())
        if cfg.get("init_heads"):
            heads = [h for h in cfg["init_heads"].split(",") if h]
            bad = [h for h in heads if h not in model.heads]
            if bad or not cfg.get("init_heads_from"):
                sys.exit(f"--init-heads {cfg['init_heads']}: needs --init-heads-from and heads of {list(model.heads)}")
            init_heads_from(model, cfg["init_heads_from"], heads, dev)
    if stage == "ae":
        params = list(model.pointnet.parameters()) + list(model.heads["deform1"].parameters())
    elif stage == "latent":
        params = list(model.resnet.parameters())
    elif stage == "finetune":
        params = [{"params": list(model.resnet.parameters())},
                  {"params": list(model.heads["deform1"].parameters()), "lr_scale": args.head_lr_scale}]
    elif stage in ("deform2", "estimate2", "refine"):
        params = list(model.heads[stage].parameters())
    else:
        params = list(model.heads["estimate1"].parameters())
    opt = torch.optim.Adam(params, lr=args.lr)
    if st is not None and "opt" in st:
        opt.load_state_dict(st["opt"])
    for g in opt.param_groups:
        g["lr"] = args.lr * g.get("lr_scale", 1.0)
    targets = None
    if stage == "latent":
        model.pointnet.eval()
        with torch.no_grad():
            targets = torch.cat([model.pointnet(torch.stack([train.fixed_cloud(i, cfg["input_points"])
                                                             for i in range(s, min(s + 32, len(train)))]).to(dev))
                                 for s in range(0, len(train), 32)])
        print(f"latent targets: {tuple(targets.shape)}, mean {float(targets.mean()):.4f}, "
              f"std {float(targets.std()):.4f}", flush=True)
        if st is None and args.refit_fc:
            refit_fc(model.resnet, train, targets, dev, args.refit_fc)
    frozen = {"estimate": [model.resnet, model.heads["deform1"]],
              "deform2": [model.resnet, model.heads["deform1"], model.heads["estimate1"]],
              "estimate2": [model.resnet, model.heads["deform1"], model.heads["estimate1"],
                            model.heads["deform2"]],
              "refine": [model.resnet, model.heads["deform1"], model.heads["estimate1"],
                         model.heads["deform2"], model.heads["estimate2"]]}.get(stage, [])
    trees = {}
    gen = torch.Generator().manual_seed(cfg["seed"] * 7919 + step)
    stop = []
    import signal
    for sig in (signal.SIGINT, signal.SIGTERM):
        # The first signal finishes the step and checkpoints; the loop then ends.
        signal.signal(sig, lambda *_: stop.append(1))
    t_start = time.time()
    t_ck = time.time()
    bsz = cfg["batch"]
    def train_mode():
        model.train()
        for m in frozen:
            m.eval()
        if args.freeze_bn:
            # Train the function that ships: batch norm uses its running statistics (eval mode) while its
            # affine parameters still learn, so train-mode and eval-mode losses are the same function.
            for m in model.modules():
                if isinstance(m, (nn.BatchNorm1d, nn.BatchNorm2d)):
                    m.eval()
    train_mode()
    while not stop:
        if args.steps and step >= args.steps:
            break
        if args.minutes and time.time() - t_start > args.minutes * 60:
            break
        t0 = time.time()
        ids = torch.randint(0, len(train), (bsz,), generator=gen).tolist()
        gt = torch.stack([train.cloud(i, cfg["gt_points"], gen) for i in ids]).to(dev)
        terms = {}
        if stage == "ae":
            cl = torch.stack([train.cloud(i, cfg["input_points"], gen) for i in ids]).to(dev)
            z = model.pointnet(cl)
        else:
            views = [(i, int(torch.randint(0, train.n_views(i), (1,), generator=gen))) for i in ids]
            x = augment(batch_images(train, views, dev), cfg.get("aug", 0.0), gen)
            if frozen:
                with torch.no_grad():
                    z = model.resnet(x)
            else:
                z = model.resnet(x)
        if stage == "latent":
            loss = F.mse_loss(z, targets[ids])
            terms["mse"] = float(loss.detach())
        elif stage == "refine":
            tau2 = float(str(cfg.get("tau", "0.1,0.05")).split(",")[1])
            v2, alive = stage2_pruned(model, sphere, faces, sf, z, tau1, tau2, cfg.get("prune_samples", 10000))
            v3, pairs, pmask = refine_batch(model.heads["refine"], v2, z, sf, alive)
            smp, _ = sample_surface_alive(v3, faces, alive, cfg["samples"])
            scd = chamfer(smp, gt)
            lb, ld = boundary_loss(v3, pairs, pmask), disp_loss(v3, v2, pairs, pmask)
            loss = scd + args.w_boundary * lb + args.w_disp * ld
            terms.update(scd=float(scd.detach()), bnd=float(lb.detach()), disp=float(ld.detach()),
                         pairs=float(pmask.float().sum(1).mean()))
        elif stage in ("deform2", "estimate2"):
            with torch.no_grad():
                v1 = model.heads["deform1"](sphere.expand(bsz, -1, -1), z)
                alive = torch.ones(bsz, faces.shape[0], dtype=torch.bool, device=dev)
                alive = prune_like_core(model.heads["estimate1"], v1, z, faces, sf, alive, tau1,
                                        cfg.get("prune_samples", 10000))
            if stage == "deform2":
                v2 = v1 + model.heads["deform2"](v1, z)
                smp, _ = sample_surface_alive(v2, faces, alive, cfg["samples"])
                scd = chamfer(smp, gt)
                loss = scd + cfg["w_edge"] * edge_loss_alive(v2, edges, edge_face, alive)
                terms["scd"] = float(scd.detach())
                terms["kept"] = float(alive.float().mean())
            else:
                with torch.no_grad():
                    v2 = v1 + model.heads["deform2"](v1, z)
                    smp, _ = sample_surface_alive(v2, faces, alive, cfg["samples"])
                    target = true_distance(smp, train, ids, trees)
                e = model.heads["estimate2"](smp, z)[..., 0]
                loss = F.mse_loss(e, target)
                terms["err"] = float(loss.detach())
        elif stage == "estimate":
            with torch.no_grad():
                v1 = model.heads["deform1"](sphere.expand(bsz, -1, -1), z)
                smp = sample_surface(v1, faces, cfg["samples"])
                target = true_distance(smp, train, ids, trees)
            e = model.heads["estimate1"](smp, z)[..., 0]
            loss = F.mse_loss(e, target)
            terms["err"] = float(loss.detach())
        else:
            v1 = model.heads["deform1"](sphere.expand(bsz, -1, -1), z)
            cd = chamfer(v1, gt)
            loss = cd + cfg["w_edge"] * edge_loss(v1, edges)
            terms["cd"] = float(cd.detach())
            if cfg["w_sample"] > 0:
                smp = sample_surface(v1, faces, cfg["samples"])
                scd = chamfer(smp, gt)
                loss = loss + cfg["w_sample"] * scd
                terms["scd"] = float(scd.detach())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        dt = time.time() - t0
        log_row(run, dict(step=step, loss=float(loss.detach()), **terms, lr=args.lr, sec=round(dt, 3)))
        if step % args.print_every == 0:
            print(f"step {step} loss {float(loss.detach()):.5f} " + " ".join(f"{k} {v:.5f}" for k, v in terms.items())
                  + f" {dt:.2f}s/step", flush=True)
        if step % args.val_every == 0 and stage in KEPT_VAL:
            evaluate_k, what, na, nb = KEPT_VAL[stage]
            ca, cb = evaluate_k(model, val, sphere, faces, sf, cfg, dev)
            train_mode()
            with open(os.path.join(run, "val.csv"), "a") as f:
                f.write(f"{step},{ca:.4f},{cb:.4f}\n")
            print(f"step {step} val {what} CD x1000: {na} {ca:.3f}, {nb} {cb:.3f}", flush=True)
        elif step % args.val_every == 0 and stage not in ("estimate", "estimate2"):
            v, vs = evaluate(model, stage, val, sphere, cfg, dev, faces=faces)
            train_mode()
            with open(os.path.join(run, "val.csv"), "a") as f:
                f.write(f"{step},{v:.4f},{vs:.4f}\n")
            print(f"step {step} val stage-1 CD x1000 {v:.3f} (vertices), {vs:.3f} (surface samples)", flush=True)
        if time.time() - t_ck > args.ckpt_seconds:
            save_state(run, dict(model=model.state_dict(), opt=opt.state_dict(), step=step))
            t_ck = time.time()
    save_state(run, dict(model=model.state_dict(), opt=opt.state_dict(), step=step))
    print(f"stopped at step {step}", flush=True)


def f32_bits(x):
    return struct.unpack("<I", struct.pack("<f", x))[0]


def write_safetensors(path, tensors, metadata):
    header, blobs, off = {}, [], 0
    for name, t in tensors.items():
        a = t.detach().cpu().contiguous()
        dt = {torch.float32: "F32", torch.int64: "I64", torch.int32: "I32"}[a.dtype]
        b = a.numpy().tobytes()
        header[name] = {"dtype": dt, "shape": list(a.shape), "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    header["__metadata__"] = metadata
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)
    os.replace(tmp, path)


def cmd_export(args):
    run = os.path.expanduser(args.run)
    cfg = json.load(open(os.path.join(run, "config.json")))
    st = torch.load(os.path.join(run, "state.pt"), map_location="cpu")
    widths = [int(w) for w in str(cfg["widths"]).split(",")]
    model = build_model(cfg)
    model.load_state_dict(st["model"])
    fourier = cfg.get("est_fourier", 0)
    arch = args.arch or ("tmnet-ae" if cfg["stage"] == "ae" else "tmnet-svr")
    tensors = {}
    if arch == "tmnet-ae":
        tensors.update(model.pointnet.canonical())
    else:
        tensors.update(model.resnet.canonical())
    heads = [h for h in args.heads.split(",") if h] if args.heads else [n for n, _, _ in HEADS]
    for n in heads:
        if n not in model.heads:
            sys.exit(f"--heads: unknown head '{n}'")
        tensors.update(model.heads[n].canonical(n))
    if args.estimate2_from_estimate1:
        # The authors alias estimate2 to estimate1 at the start of subnet 2; with an identity deform2
        # (zero output layer) the stage-2 estimate is the stage-1 one on the kept faces.
        for k, v in model.heads["estimate1"].canonical("estimate2").items():
            tensors[k] = v
    meta = [["arch", "str", arch], ["encoder", "str", "pointnet" if arch == "tmnet-ae" else "resnet18"],
            ["input_size", "u32", cfg["input_size"]], ["latent", "u32", cfg["latent"]],
            ["encoder_width", "u32", 64], ["head_widths", "u32s", widths], ["stages", "u32", args.stages],
            ["tau", "f32s", [f32_bits(float(t)) for t in args.tau.split(",")]],
            ["num_samples", "u32", 10000], ["template", "str", "sphere2562"],
            ["estimator_input", "str", f"xyz+fourier{fourier}" if fourier else "xyz"],
            ["name", "str", args.name or os.path.basename(run)],
            ["source", "str", f"train/torch/tmnet_train.py run {os.path.basename(run)} ({cfg['stage']}, step {st['step']})"]]
    write_safetensors(args.out, tensors, {"tmnet_lite.metadata": json.dumps(meta)})
    print(f"wrote {args.out}: {len(tensors)} tensors, step {st['step']}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("ae", "latent", "finetune", "estimate", "deform2", "estimate2", "refine"):
        p = sub.add_parser(name)
        p.add_argument("--run", required=True)
        p.add_argument("--data")
        p.add_argument("--init", default="", help="run directory whose weights start this one (e.g. the AE "
                       "run), or safetensors written by `tmnet-weights export MODEL.tmw` (a committed model)")
        p.add_argument("--init-encoder", default="", help="latent/finetune: take the image encoder from "
                       "this run directory or exported model instead (e.g. the shipped default)")
        p.add_argument("--init-heads", default="", help="heads to take from --init-heads-from instead of "
                       "--init (comma-separated, e.g. estimate1,deform2; after estimate2's copy of estimate1)")
        p.add_argument("--init-heads-from", default="", help="run directory or exported model for --init-heads")
        p.add_argument("--refit-fc", type=int, default=0, help="latent, fresh run: least-squares refit of "
                       "the encoder's last layer to the targets on this many views per shape first (0: off)")
        p.add_argument("--latent", type=int, default=512)
        p.add_argument("--widths", default="512,256,128")
        p.add_argument("--batch", type=int, default=32)
        p.add_argument("--input-points", type=int, default=2500)
        p.add_argument("--gt-points", type=int, default=2562)
        p.add_argument("--samples", type=int, default=2562)
        p.add_argument("--w-edge", type=float, default=0.05)
        p.add_argument("--w-sample", type=float, default=0.0)
        p.add_argument("--input-size", type=int, default=128)
        p.add_argument("--max-views", type=int, default=0)
        p.add_argument("--aug", type=float, default=0.0, help="image jitter strength (0: none; 1: scale +-15 %%, shift +-5 %%, gains)")
        p.add_argument("--est-fourier", type=int, default=0, help="estimate: Fourier octaves of the estimator input")
        p.add_argument("--categories", default="")
        p.add_argument("--tau", default="0.1,0.05", help="deform2/estimate2: the thresholds the core prunes with")
        p.add_argument("--prune-samples", type=int, default=10000,
                       help="deform2/estimate2: samples of stage 1's estimate (the exported num_samples)")
        p.add_argument("--keep-estimate2", action="store_true",
                       help="estimate2: start from the init's own estimate2 (a committed two-stage model), "
                       "not from its estimate1")
        p.add_argument("--w-boundary", type=float, default=0.5, help="refine: weight of L_boundary (authors: 0.5)")
        p.add_argument("--w-disp", type=float, default=0.2, help="refine: weight of L_disp (authors: 0.2)")
        p.add_argument("--seed", type=int, default=6185)
        p.add_argument("--lr", type=float, default=1e-3)
        p.add_argument("--head-lr-scale", type=float, default=0.1)
        p.add_argument("--freeze-bn", action="store_true", help="batch norm in eval mode while training "
                       "(running statistics fixed, affine parameters trainable): for fine-tunes")
        p.add_argument("--steps", type=int, default=0, help="stop at this global step (0: no limit)")
        p.add_argument("--minutes", type=float, default=0, help="stop after this many minutes (0: no limit)")
        p.add_argument("--threads", type=int, default=2)
        p.add_argument("--device", default="cpu")
        p.add_argument("--print-every", type=int, default=10)
        p.add_argument("--val-every", type=int, default=250)
        p.add_argument("--ckpt-seconds", type=float, default=300)
    p = sub.add_parser("export")
    p.add_argument("--run", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--arch", default="", help="tmnet-ae or tmnet-svr (default: by the run's stage)")
    p.add_argument("--stages", type=int, default=1)
    p.add_argument("--tau", default="0.1,0.05")
    p.add_argument("--name", default="")
    p.add_argument("--heads", default="", help="heads to write (default: all five); e.g. `deform1` for a "
                   "deform-only stage-1 file (no estimate1: the core then prunes nothing)")
    p.add_argument("--estimate2-from-estimate1", action="store_true",
                   help="write estimate1's weights as estimate2 too (a run without its own stage-2 estimator)")
    args = ap.parse_args()
    if args.cmd == "export":
        cmd_export(args)
    else:
        if args.data is None and not os.path.exists(os.path.join(os.path.expanduser(args.run), "config.json")):
            ap.error("--data is required for a new run")
        cmd_train(args)


if __name__ == "__main__":
    main()
