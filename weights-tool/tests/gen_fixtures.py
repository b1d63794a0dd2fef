"""Regenerate weights-tool/tests/fixtures/: tiny checkpoints written by real PyTorch, in the authors'
key layouts, plus expected.json (per-tensor sha256 of the little-endian bytes as torch.load gives
them, and PyTorch reference outputs for the folding checks).

    python3 weights-tool/tests/gen_fixtures.py        # needs torch (and safetensors for one file)

Architectures mirror jnypan/TMNet auxiliary/{model,resnet}.py (see
/work/shared/reference/tmnet-official-code.md sections 1, 2, 7), scaled down: ResNet base width 2
(layers 2/4/8/16), latent 5 (heads 8 -> 4 -> 2 -> K), PointNet 4/6/10. Module registration order
is the authors' (conv1..conv4 then bn1..bn3), so state_dict order matches Appendix A.
"""
import collections
import hashlib
import io
import json
import os

import torch
import torch.nn as nn
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "fixtures")
WIDTH, LATENT = 2, 5


class BasicBlock(nn.Module):
    def __init__(self, inplanes, planes, stride=1, downsample=None):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample


class ResNet(nn.Module):
    def __init__(self, w=WIDTH, num_classes=LATENT):
        super().__init__()
        self.inplanes = w
        self.conv1 = nn.Conv2d(3, w, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = self._make(w, 2)
        self.layer2 = self._make(2 * w, 2, 2)
        self.layer3 = self._make(4 * w, 2, 2)
        self.layer4 = self._make(8 * w, 2, 2)
        self.avgpool = nn.AvgPool2d(7)
        self.fc = nn.Linear(8 * w, num_classes)

    def _make(self, planes, blocks, stride=1):
        ds = None
        if stride != 1 or self.inplanes != planes:
            ds = nn.Sequential(nn.Conv2d(self.inplanes, planes, 1, stride, bias=False), nn.BatchNorm2d(planes))
        layers = [BasicBlock(self.inplanes, planes, stride, ds)]
        self.inplanes = planes
        layers.append(BasicBlock(planes, planes))
        return nn.Sequential(*layers)


class Head(nn.Module):
    """PointGenCon-style: conv1..conv4 registered before bn1..bn3 (the authors' order)."""

    def __init__(self, c, k, act):
        super().__init__()
        self.conv1 = nn.Conv1d(c, c, 1)
        self.conv2 = nn.Conv1d(c, c // 2, 1)
        self.conv3 = nn.Conv1d(c // 2, c // 4, 1)
        self.conv4 = nn.Conv1d(c // 4, k, 1)
        self.act = act
        self.bn1 = nn.BatchNorm1d(c)
        self.bn2 = nn.BatchNorm1d(c // 2)
        self.bn3 = nn.BatchNorm1d(c // 4)

    def forward(self, y):
        y = F.relu(self.bn1(self.conv1(y)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = F.relu(self.bn3(self.conv3(y)))
        return self.act(self.conv4(y))


class SVR(nn.Module):
    def __init__(self):
        super().__init__()
        c = 3 + LATENT
        self.encoder = ResNet()
        d1, d2 = Head(c, 3, torch.tanh), Head(c, 3, torch.tanh)
        self.decoder = nn.ModuleList([d1])
        self.decoder2 = nn.ModuleList([d2])
        self.estimate = Head(c, 1, torch.sigmoid)
        self.estimate2 = Head(c, 1, torch.sigmoid)
        self.refine = Head(c, 2, torch.tanh)


class STN3d(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1, self.conv2, self.conv3 = nn.Conv1d(3, 4, 1), nn.Conv1d(4, 6, 1), nn.Conv1d(6, 10, 1)
        self.fc1, self.fc2, self.fc3 = nn.Linear(10, 6), nn.Linear(6, 4), nn.Linear(4, 9)


class PointNetfeat(nn.Module):
    def __init__(self):
        super().__init__()
        self.stn = STN3d()
        self.conv1, self.conv2, self.conv3 = nn.Conv1d(3, 4, 1), nn.Conv1d(4, 6, 1), nn.Conv1d(6, 10, 1)
        self.bn1, self.bn2, self.bn3 = nn.BatchNorm1d(4), nn.BatchNorm1d(6), nn.BatchNorm1d(10)

    def forward(self, x):  # trans=False: the STN is never used; no ReLU after bn3
        x = F.relu(self.bn1(self.conv1(x)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = self.bn3(self.conv3(x))
        return torch.max(x, 2)[0]


class Pretrain(nn.Module):
    def __init__(self):
        super().__init__()
        self.pc_encoder = nn.Sequential(PointNetfeat(), nn.Linear(10, LATENT), nn.BatchNorm1d(LATENT), nn.ReLU())
        self.encoder = ResNet()
        self.decoder = nn.ModuleList([Head(3 + LATENT, 3, torch.tanh)])


def encoder_forward(e, x):
    x = e.maxpool(e.relu(e.bn1(e.conv1(x))))
    for layer in (e.layer1, e.layer2, e.layer3, e.layer4):
        for b in layer:
            r = x if b.downsample is None else b.downsample(x)
            x = F.relu(b.bn2(b.conv2(F.relu(b.bn1(b.conv1(x))))) + r)
    return e.fc(F.adaptive_avg_pool2d(x, 1).flatten(1))


def randomize(model, g, nbt=7):
    with torch.no_grad():
        for name, p in model.named_parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.5)
        for m in model.modules():
            if isinstance(m, (nn.BatchNorm1d, nn.BatchNorm2d)):
                m.weight.copy_(torch.rand(m.weight.shape, generator=g) + 0.5)
                m.running_mean.copy_(torch.randn(m.running_mean.shape, generator=g) * 0.3)
                m.running_var.copy_(torch.rand(m.running_var.shape, generator=g) * 1.5 + 0.25)
                m.num_batches_tracked.fill_(nbt)
    model.eval()


def reset_bn(module):
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, (nn.BatchNorm1d, nn.BatchNorm2d)):
                m.reset_running_stats()


def le(t):
    t = t.detach().contiguous().cpu()
    if t.dtype == torch.bfloat16:
        return t.view(torch.int16).numpy().astype("<i2").tobytes()
    return t.numpy().astype(t.numpy().dtype.newbyteorder("<")).tobytes()


def listing(sd):
    return [{"name": k, "shape": list(v.shape), "dtype": str(v.dtype).replace("torch.", ""), "sha256": hashlib.sha256(le(v)).hexdigest()}
            for k, v in sd.items()]


def save(obj, name, legacy):
    path = os.path.join(OUT, name)
    torch.save(obj, path, _use_new_zipfile_serialization=not legacy)
    back = torch.load(path, weights_only=True)
    return back


def main():
    os.makedirs(OUT, exist_ok=True)
    g = torch.Generator().manual_seed(6185)
    expected = {}

    svr = SVR()
    randomize(svr, g)
    svr.estimate2 = svr.estimate  # as train_subnet2.py does: one storage behind two keys
    sd = svr.state_dict()
    assert sd["estimate.conv1.weight"].data_ptr() == sd["estimate2.conv1.weight"].data_ptr()
    for legacy, name in [(True, "svr_tiny_legacy.pth"), (False, "svr_tiny_zip.pth")]:
        back = save(sd, name, legacy)
        expected[name] = listing(back)

    # PyTorch reference outputs: each head on a few points, and conv1+bn1 of the encoder on one patch.
    # Per-point inputs [xyz ; z] with one latent z for all points (as the pipeline feeds the heads).
    xyz = torch.randn(1, 3, 4, generator=g)
    zlat = torch.randn(1, LATENT, 1, generator=g)
    y = torch.cat([xyz, zlat.expand(1, LATENT, 4)], 1)
    heads = {"decoder.0": svr.decoder[0], "decoder2.0": svr.decoder2[0], "estimate": svr.estimate,
             "estimate2": svr.estimate2, "refine": svr.refine}
    with torch.no_grad():
        golden = {"head_input": y[0].t().tolist(), "heads": {k: h(y)[0].t().tolist() for k, h in heads.items()}}
        patch = torch.randn(1, 3, 7, 7, generator=g)
        e = svr.encoder
        golden["conv1_patch"] = patch[0].flatten().tolist()
        golden["conv1_bn1"] = e.bn1(F.conv2d(patch, e.conv1.weight))[0, :, 0, 0].tolist()
        # downsample of layer2 (1x1 conv, no bias) + BN on one pixel
        px = torch.randn(1, WIDTH, 1, 1, generator=g)
        ds = e.layer2[0].downsample
        golden["layer2_ds_input"] = px.flatten().tolist()
        golden["layer2_ds"] = ds[1](ds[0](px))[0, :, 0, 0].tolist()
        # The whole encoder on a 32x32 image (global average pool = AvgPool2d(7) at 224x224).
        img = torch.rand(1, 3, 32, 32, generator=g)
        golden["image32"] = img[0].flatten().tolist()
        golden["latent32"] = encoder_forward(e, img)[0].tolist()
    expected["svr_golden"] = golden

    # Subnet-1 style: decoder2, estimate2 and refine never trained (BN at init, nbt 0).
    s1 = SVR()
    randomize(s1, g)
    for m in (s1.decoder2, s1.estimate2, s1.refine):
        reset_bn(m)
    back = save(s1.state_dict(), "svr_tiny_subnet1.pth", True)
    expected["svr_tiny_subnet1.pth"] = listing(back)

    # Pretrain autoencoder (zip) and its PointNet reference output.
    pre = Pretrain()
    randomize(pre, g)
    back = save(pre.state_dict(), "pretrain_tiny.pth", False)
    expected["pretrain_tiny.pth"] = listing(back)
    pts = torch.randn(1, 3, 6, generator=g)
    with torch.no_grad():
        expected["pretrain_golden"] = {"points": pts[0].t().tolist(), "latent": pre.pc_encoder(pts)[0].tolist()}

    # AtlasNet v1 sphere SVR: encoder + decoder.0, without num_batches_tracked (pre-0.4.1 files).
    at = SVR()
    randomize(at, g)
    asd = collections.OrderedDict((k, v) for k, v in at.state_dict().items()
                                  if (k.startswith("encoder.") or k.startswith("decoder.0.")) and not k.endswith("num_batches_tracked"))
    back = save(asd, "atlas_tiny.pth", True)
    expected["atlas_tiny.pth"] = listing(back)

    # torchvision-style resnet18 keys (no prefix), classifier fc [10, 16]; as a training checkpoint dict.
    rn = ResNet(num_classes=10)
    randomize(rn, g)
    back = save({"state_dict": rn.state_dict(), "epoch": 90, "arch": "resnet18", "best_acc1": 69.76}, "resnet18_tiny.pth", False)
    expected["resnet18_tiny.pth"] = listing(back["state_dict"])

    # Views, offsets, dtypes.
    base = torch.arange(24, dtype=torch.float32).reshape(4, 6) * 0.5 - 3
    views = collections.OrderedDict([
        ("transposed", base.t()),                        # non-contiguous, shares base's storage
        ("sliced", base[1:3, 2:5]),                      # storage offset + strides
        ("base", base),
        ("half", (torch.randn(5, generator=g)).half()),
        ("bf16", torch.randn(3, generator=g).bfloat16()),
        ("double", torch.randn(2, 2, generator=g).double()),
        ("long", torch.tensor([1, -2, 3 << 40])),
        ("flag", torch.tensor([True, False, True])),
        ("scalar", torch.tensor(6185)),
        ("empty", torch.zeros(0, 3)),
    ])
    for legacy, name in [(True, "views_legacy.pth"), (False, "views_zip.pth")]:
        back = save(views, name, legacy)
        expected[name] = listing(back)

    # safetensors written by the reference implementation (shared tensors must be cloned there).
    try:
        from safetensors.torch import save_file
        ssd = {k: v.clone().contiguous() for k, v in sd.items()}
        save_file(ssd, os.path.join(OUT, "svr_tiny.safetensors"), metadata={"note": "written by safetensors.torch"})
        expected["svr_tiny.safetensors"] = listing(ssd)
    except ImportError:
        print("safetensors not installed: svr_tiny.safetensors not regenerated")

    with open(os.path.join(OUT, "expected.json"), "w") as f:
        json.dump(expected, f, separators=(",", ":"))
    print("wrote", sorted(os.listdir(OUT)), "torch", torch.__version__)


if __name__ == "__main__":
    main()
