"""SVR_TMNet (jnypan/TMNet auxiliary/model.py + auxiliary/resnet.py) in PyTorch, for golden references.

Faithful to the authors' modules (see /work/shared/reference/tmnet-official-code.md sections 1-2):
  * encoder = their custom resnet18(num_classes=latent): conv1 7x7/2 -> bn1 -> relu -> maxpool 3/2 ->
    layer1..layer4 (BasicBlock x2 each, downsample conv1x1+BN on the first block of layer2..4) ->
    AvgPool2d(7) -> flatten -> fc (no activation).
  * heads = PointGenCon-style 1x1 Conv1d stacks C -> C -> C//2 -> C//4 -> K with BN + ReLU, C = 3 + latent;
    decoder.0 / decoder2.0: K=3 tanh, estimate / estimate2: K=1 sigmoid, refine: K=2 tanh.
Module registration order (and so state_dict order) is the authors': conv1..conv4 then bn1..bn3.

Generalisations (same key names in every configuration):
  * ArchCfg.enc_width scales the ResNet channel widths (64 in the original: 64/128/256/512),
  * ArchCfg.latent is the latent size (1024 in the original); head widths follow the authors' rule,
  * ArchCfg.pool = "fixed7" (nn.AvgPool2d(7), the original: input must be 224x224) or
    "adaptive" (global average, nn.AdaptiveAvgPool2d(1), any input size). Identical at 224x224.
"""
import os
from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
REF = os.environ.get("TMNET_SHARED", "/work/shared") + "/reference"


@dataclass(frozen=True)
class ArchCfg:
    enc_width: int = 64
    latent: int = 1024
    pool: str = "fixed7"

    @property
    def head(self):
        c = 3 + self.latent
        return (c, c // 2, c // 4)


FULL = ArchCfg()
SMALL = ArchCfg(enc_width=16, latent=64)


def conv3x3(i, o, stride=1):
    return nn.Conv2d(i, o, kernel_size=3, stride=stride, padding=1, bias=False)


class BasicBlock(nn.Module):
    def __init__(self, inplanes, planes, stride=1, downsample=None):
        super().__init__()
        self.conv1 = conv3x3(inplanes, planes, stride)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = conv3x3(planes, planes)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x):
        residual = x
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        if self.downsample is not None:
            residual = self.downsample(x)
        out = out + residual
        return self.relu(out)


class ResNet18(nn.Module):
    def __init__(self, width=64, num_classes=1024, pool="fixed7"):
        super().__init__()
        self.inplanes = width
        self.conv1 = nn.Conv2d(3, width, kernel_size=7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        self.layer1 = self._make_layer(width, 2)
        self.layer2 = self._make_layer(width * 2, 2, stride=2)
        self.layer3 = self._make_layer(width * 4, 2, stride=2)
        self.layer4 = self._make_layer(width * 8, 2, stride=2)
        if pool == "fixed7":
            self.avgpool = nn.AvgPool2d(7)
        elif pool == "adaptive":
            self.avgpool = nn.AdaptiveAvgPool2d(1)
        else:
            raise ValueError(pool)
        self.fc = nn.Linear(width * 8, num_classes)

    def _make_layer(self, planes, blocks, stride=1):
        downsample = None
        if stride != 1 or self.inplanes != planes:
            downsample = nn.Sequential(
                nn.Conv2d(self.inplanes, planes, kernel_size=1, stride=stride, bias=False),
                nn.BatchNorm2d(planes),
            )
        layers = [BasicBlock(self.inplanes, planes, stride, downsample)]
        self.inplanes = planes
        for _ in range(1, blocks):
            layers.append(BasicBlock(self.inplanes, planes))
        return nn.Sequential(*layers)

    def forward(self, x, taps=None):
        """taps: optional dict filled with intermediate activations (stem, layer1..4, pooled)."""
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        if taps is not None:
            taps["stem"] = x
        for name in ("layer1", "layer2", "layer3", "layer4"):
            x = getattr(self, name)(x)
            if taps is not None:
                taps[name] = x
        x = self.avgpool(x)
        x = x.view(x.size(0), -1)
        if taps is not None:
            taps["pooled"] = x
        return self.fc(x)


class Head(nn.Module):
    """DeformNet / Estimator / Refiner: identical layer stacks, different K and activation."""

    def __init__(self, widths, k, act):
        super().__init__()
        c1, c2, c3 = widths
        self.conv1 = nn.Conv1d(c1, c1, 1)
        self.conv2 = nn.Conv1d(c1, c2, 1)
        self.conv3 = nn.Conv1d(c2, c3, 1)
        self.conv4 = nn.Conv1d(c3, k, 1)
        self.bn1 = nn.BatchNorm1d(c1)
        self.bn2 = nn.BatchNorm1d(c2)
        self.bn3 = nn.BatchNorm1d(c3)
        self.act = act  # "tanh" | "sigmoid" (not a module, so no state_dict entry)

    def pre_activation(self, y):
        y = F.relu(self.bn1(self.conv1(y)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = F.relu(self.bn3(self.conv3(y)))
        return self.conv4(y)

    def forward(self, y):
        p = self.pre_activation(y)
        return torch.tanh(p) if self.act == "tanh" else torch.sigmoid(p)


HEADS = ("decoder.0", "decoder2.0", "estimate", "estimate2", "refine")


class SVR_TMNet(nn.Module):
    def __init__(self, cfg: ArchCfg = FULL):
        super().__init__()
        self.cfg = cfg
        self.encoder = ResNet18(cfg.enc_width, cfg.latent, cfg.pool)
        self.decoder = nn.ModuleList([Head(cfg.head, 3, "tanh")])
        self.decoder2 = nn.ModuleList([Head(cfg.head, 3, "tanh")])
        self.estimate = Head(cfg.head, 1, "sigmoid")
        self.estimate2 = Head(cfg.head, 1, "sigmoid")
        self.refine = Head(cfg.head, 2, "tanh")

    def head(self, name) -> Head:
        return {
            "decoder.0": self.decoder[0],
            "decoder2.0": self.decoder2[0],
            "estimate": self.estimate,
            "estimate2": self.estimate2,
            "refine": self.refine,
        }[name]

    def encode(self, img, taps=None):
        """img [B,3|4,H,W] -> z [B,latent] (alpha dropped as in SVR_TMNet.forward)."""
        return self.encoder(img[:, :3].contiguous(), taps)

    def run_head(self, name, z, points, pre=False):
        """z [latent] or [1,latent], points [N,3] -> [N,K] (activation applied unless pre=True).

        Builds y = cat(points^T, z expanded) along channels exactly like SVR_TMNet.forward
        (channels 0..2 = xyz, 3.. = latent); the authors' points.size(1) != 3 transpose quirk is
        not replicated (points are always [N,3] here)."""
        z = z.reshape(1, -1)
        n = points.shape[0]
        y = torch.cat((points.t().unsqueeze(0), z.unsqueeze(2).expand(1, z.shape[1], n)), 1).contiguous()
        h = self.head(name)
        out = h.pre_activation(y) if pre else h(y)
        return out[0].t().contiguous()


def read_key_list(path=None):
    """[(name, shape tuple, dtype str)] from svr_tmnet_keys.txt (Appendix A)."""
    path = path or os.path.join(REF, "svr_tmnet_keys.txt")
    out = []
    for line in open(path):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        name, rest = line.split(" ", 1)
        shape_s, dtype = rest.rsplit(" ", 1)
        shape = tuple(int(s) for s in shape_s.strip("[]").split(",") if s.strip())
        out.append((name, shape, dtype))
    return out


def key_list(model: nn.Module):
    return [(k, tuple(v.shape), str(v.dtype).replace("torch.", "")) for k, v in model.state_dict().items()]


def assert_official_keys(model: nn.Module):
    got = key_list(model)
    want = read_key_list()
    assert got == want, "state_dict keys/shapes/dtypes differ from svr_tmnet_keys.txt"
    assert len(got) == 237


if __name__ == "__main__":
    m = SVR_TMNet(FULL)
    assert_official_keys(m)
    s = SVR_TMNet(SMALL)
    assert [k for k, _, _ in key_list(s)] == [k for k, _, _ in read_key_list()]
    print("SVR_TMNet: 237 keys match svr_tmnet_keys.txt; small variant has the same key names")
    print("params full:", sum(v.numel() for v in m.state_dict().values()),
          "small:", sum(v.numel() for v in s.state_dict().values()))
