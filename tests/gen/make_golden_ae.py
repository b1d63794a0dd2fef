"""Golden outputs of the authors' point-cloud autoencoder (`Pretrain`, model.py:180-206; reference
section 7) for the core's PointNet encoder: eval mode, float32, CPU.

Writes tests/fixtures/golden/ae_small.{json,bin} (bundle format: tests/gen/bundle.py) with
  * the state_dict tensors of `pc_encoder.*` (PointNetfeat 3-64-128-1024 + Linear(1024, latent) +
    BatchNorm1d + ReLU) and `decoder.0.*` (DeformNet(3 + latent)) under the authors' key names, with
    seeded random weights and batch-norm statistics. The STN (built, never used: trans=False) and the
    ResNet (`encoder.*`, SVR pretraining only) are left out: the converter ignores the first and a
    point-cloud model does not use the second;
  * `points` [2500, 3] (the paper's input size): a noisy torus-and-bar cloud, seeded;
  * `feat` [1024] (max over points of bn3(conv3 ...)), `z` [latent];
  * `V1` [2562, 3] = tanh(decoder.0([V0; z])) on the template sphere2562.obj (file order).
Usage: python3 tests/gen/make_golden_ae.py   (tests/tests/pointnet_golden.rs reads the bundle)
"""
import os
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import tmnet_torch as T  # noqa: E402
from bundle import write_bundle  # noqa: E402

GOLDEN = os.path.join(HERE, "..", "fixtures", "golden")
GEN = "tests/gen/make_golden_ae.py"
LATENT = 32
SEED = 20191027


class PointNetfeat(nn.Module):
    """model.py:41-74 with trans=False (the STN is omitted here): no ReLU after bn3, max over points."""

    def __init__(self):
        super().__init__()
        self.conv1, self.conv2, self.conv3 = nn.Conv1d(3, 64, 1), nn.Conv1d(64, 128, 1), nn.Conv1d(128, 1024, 1)
        self.bn1, self.bn2, self.bn3 = nn.BatchNorm1d(64), nn.BatchNorm1d(128), nn.BatchNorm1d(1024)

    def forward(self, x):
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = self.bn3(self.conv3(x))
        return torch.max(x, 2)[0]


class Pretrain(nn.Module):
    def __init__(self, latent):
        super().__init__()
        self.pc_encoder = nn.Sequential(PointNetfeat(), nn.Linear(1024, latent), nn.BatchNorm1d(latent), nn.ReLU())
        c = 3 + latent
        self.decoder = nn.ModuleList([T.Head((c, c // 2, c // 4), 3, "tanh")])


def randomize(m, g):
    with torch.no_grad():
        for name, p in m.named_parameters():
            if p.dim() >= 2:
                fan_in = int(np.prod(p.shape[1:]))
                gain = 0.15 if name.startswith("decoder.0.conv4") else 1.6
                p.copy_(torch.randn(p.shape, generator=g) * (gain / fan_in ** 0.5))
            else:
                p.copy_(torch.randn(p.shape, generator=g) * 0.2)
        for mod in m.modules():
            if isinstance(mod, nn.BatchNorm1d):
                mod.weight.copy_(torch.rand(mod.weight.shape, generator=g) * 0.6 + 0.7)
                mod.bias.copy_(torch.randn(mod.bias.shape, generator=g) * 0.2)
                mod.running_mean.copy_(torch.randn(mod.running_mean.shape, generator=g) * 0.2)
                mod.running_var.copy_(torch.rand(mod.running_var.shape, generator=g) * 0.6 + 0.6)
                mod.num_batches_tracked.fill_(6185)
    m.eval()


def cloud(g, n=2500):
    """A torus (ring of a mug-like handle) and a bar through it, with noise: a shape with a hole."""
    k = n * 3 // 5
    a = torch.rand(k, generator=g) * 2 * np.pi
    b = torch.rand(k, generator=g) * 2 * np.pi
    R, r = 0.45, 0.12
    torus = torch.stack(((R + r * torch.cos(b)) * torch.cos(a), (R + r * torch.cos(b)) * torch.sin(a), r * torch.sin(b)), 1)
    bar = (torch.rand(n - k, 3, generator=g) - 0.5) * torch.tensor([0.15, 1.3, 0.15])
    p = torch.cat((torus, bar), 0) + torch.randn(n, 3, generator=g) * 0.005
    return p[torch.randperm(n, generator=g)].contiguous().float()


def template():
    v = []
    with open(os.path.join(T.REF, "sphere2562.obj")) as f:
        for line in f:
            if line.startswith("v "):
                v.append([float(x) for x in line.split()[1:4]])
    return np.asarray(v, dtype=np.float32)


def main():
    torch.set_num_threads(max(1, min(2, os.cpu_count() or 1)))
    g = torch.Generator().manual_seed(SEED)
    m = Pretrain(LATENT)
    randomize(m, g)
    pts = cloud(g)
    v0 = torch.from_numpy(template())
    with torch.no_grad():
        x = pts.t().unsqueeze(0)  # [1, 3, N], as the authors feed points
        feat = m.pc_encoder[0](x)
        z = m.pc_encoder(x)[0]
        y = torch.cat((v0.t().unsqueeze(0), z.view(1, -1, 1).expand(1, LATENT, v0.shape[0])), 1).contiguous()
        v1 = m.decoder[0](y)[0].t().contiguous()
    sd = m.state_dict()
    arrays = [(k, t.numpy()) for k, t in sd.items()]
    arrays += [("points", pts.numpy()), ("feat", feat[0].numpy()), ("z", z.numpy()), ("V1", v1.numpy())]
    meta = {"latent": LATENT, "seed": SEED, "state_dict_keys": list(sd.keys()),
            "notes": "authors' Pretrain (pc_encoder + decoder.0) without the unused STN and the ResNet; eval mode; "
                     "z = relu(bn(fc(max_points(bn3(conv3(relu(bn2(conv2(relu(bn1(conv1 x)))))))))); "
                     "V1 = tanh(decoder.0(cat(V0^T, z))) on sphere2562.obj",
            "z_nonzero": int((z > 0).sum()), "v1_abs_max": float(v1.abs().max())}
    idx = write_bundle(GOLDEN, "ae_small", arrays, meta, GEN)
    print("ae_small: z nonzero %d/%d, |z|max %.4f, |V1|max %.4f, V1 std %.4f, %d bytes, sha256 %s"
          % (meta["z_nonzero"], LATENT, float(z.abs().max()), meta["v1_abs_max"], float(v1.std()),
             idx["blob_bytes"], idx["blob_sha256"][:16]))


if __name__ == "__main__":
    main()
