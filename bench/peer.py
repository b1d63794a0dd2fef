"""The ONNX Runtime side of the harness: export the authors' network with the deterministic test
weights to ONNX, and a straightforward ONNX Runtime + numpy peer of the authors' generate.py.

* `export(out_dir)`: SVR_TMNet (tests/gen/tmnet_torch.py) with detweights (tests/gen/detweights.py,
  bit-identical to the Rust detweights that bench_engine converts to .tmw) ->
  - encoder.onnx: image [1,3,224,224] -> z [1,1024] (batch norm left in; ORT folds it),
  - head_<name>.onnx: the authors' head call, points [N,3] and z [1,1024] -> [N,K]: concat
    [xyz ; z] per point, Conv1d stack, tanh/sigmoid (what generate.py runs, 1027 input channels),
  - mlp_deform1_folded.onnx: the stage-1 deformation head with batch norm folded and the latent
    part of layer 1 given as a per-image bias input (the arithmetic our engine does), points [N,3]
    and bias1 [1027] -> [N,3], in the row-major N x C layout ORT's GEMMs prefer.
* `OrtPeer`: sessions on 1 (or 2) intra-op threads, and `pipeline(image)`: encoder, then
  tests/gen/reference_pipeline.py's numpy sampling / pruning / cleanup / refinement with the ORT
  heads (the authors' generate.py order).
"""
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GEN = os.path.join(ROOT, "tests", "gen")
sys.path.insert(0, GEN)

HEADS = ("decoder.0", "estimate", "decoder2.0", "estimate2", "refine")
OPSET = 17


def export(out_dir):
    import torch
    import torch.nn as nn

    import detweights as D
    import tmnet_torch as T

    os.makedirs(out_dir, exist_ok=True)
    torch.set_num_threads(1)
    model = T.SVR_TMNet(T.FULL).eval()
    model.load_state_dict({k: torch.from_numpy(v) for k, v in D.state_dict(D.DEFAULT_SEED, T.FULL)})

    class Enc(nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, img):
            return self.m.encode(img)

    class HeadCall(nn.Module):
        """generate.py's call: y = cat(points^T, z expanded) -> head -> [N,K]."""

        def __init__(self, m, name):
            super().__init__()
            self.h = m.head(name)

        def forward(self, points, z):
            n = points.shape[0]
            y = torch.cat((points.t().unsqueeze(0), z.unsqueeze(2).expand(1, z.shape[1], n)), 1)
            return self.h(y)[0].t()

    class Folded(nn.Module):
        """Batch norm folded, latent part of layer 1 precomputed: x [N,3], bias1 [C1] -> [N,K]."""

        def __init__(self, h):
            super().__init__()
            ws, bs = [], []
            for conv, bn in ((h.conv1, h.bn1), (h.conv2, h.bn2), (h.conv3, h.bn3), (h.conv4, None)):
                w = conv.weight.detach()[:, :, 0].double()
                b = conv.bias.detach().double()
                if bn is not None:
                    s = bn.weight.detach().double() / torch.sqrt(bn.running_var.detach().double() + bn.eps)
                    w = w * s[:, None]
                    b = (b - bn.running_mean.detach().double()) * s + bn.bias.detach().double()
                ws.append(w.float())
                bs.append(b.float())
            self.w1 = nn.Parameter(ws[0][:, :3].t().contiguous(), requires_grad=False)
            self.rest = nn.ParameterList([nn.Parameter(w.t().contiguous(), requires_grad=False) for w in ws[1:]])
            self.brest = nn.ParameterList([nn.Parameter(b, requires_grad=False) for b in bs[1:]])
            self.act = h.act
            # For the bias input: W1[:, 3:] z + b1 (computed by the caller once per image).
            self.w1_latent = ws[0][:, 3:].numpy()
            self.b1 = bs[0].numpy()

        def forward(self, x, bias1):
            y = torch.relu(x @ self.w1 + bias1)
            for i, (w, b) in enumerate(zip(self.rest, self.brest)):
                y = y @ w + b
                if i < len(self.rest) - 1:
                    y = torch.relu(y)
            return torch.tanh(y) if self.act == "tanh" else torch.sigmoid(y)

    img = torch.zeros(1, 3, 224, 224)
    with torch.no_grad():
        torch.onnx.export(Enc(model), (img,), os.path.join(out_dir, "encoder.onnx"), input_names=["image"],
                          output_names=["z"], opset_version=OPSET, dynamo=False)
        z = torch.zeros(1, T.FULL.latent)
        pts = torch.zeros(100, 3)
        for name in HEADS:
            torch.onnx.export(HeadCall(model, name), (pts, z), os.path.join(out_dir, "head_%s.onnx" % name),
                              input_names=["points", "z"], output_names=["out"],
                              dynamic_axes={"points": {0: "n"}, "out": {0: "n"}}, opset_version=OPSET, dynamo=False)
        f = Folded(model.head("decoder.0"))
        torch.onnx.export(f, (pts, torch.zeros(f.b1.shape[0])), os.path.join(out_dir, "mlp_deform1_folded.onnx"),
                          input_names=["points", "bias1"], output_names=["out"],
                          dynamic_axes={"points": {0: "n"}, "out": {0: "n"}}, opset_version=OPSET, dynamo=False)
        np.save(os.path.join(out_dir, "deform1_w1_latent.npy"), f.w1_latent)
        np.save(os.path.join(out_dir, "deform1_b1.npy"), f.b1)


class OrtPeer:
    def __init__(self, out_dir, threads=1):
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        prov = ["CPUExecutionProvider"]
        p = lambda n: os.path.join(out_dir, n)  # noqa: E731
        self.enc = ort.InferenceSession(p("encoder.onnx"), so, providers=prov)
        self.heads = {n: ort.InferenceSession(p("head_%s.onnx" % n), so, providers=prov) for n in HEADS}
        self.folded = ort.InferenceSession(p("mlp_deform1_folded.onnx"), so, providers=prov)
        self.w1_latent = np.load(p("deform1_w1_latent.npy"))
        self.b1 = np.load(p("deform1_b1.npy"))

    def encode(self, img):
        return self.enc.run(None, {"image": img})[0][0]

    def head(self, name, z, pts):
        return self.heads[name].run(None, {"points": np.ascontiguousarray(pts, dtype=np.float32),
                                           "z": z.reshape(1, -1).astype(np.float32)})[0]

    def deform1_folded(self, z, pts):
        bias1 = (self.w1_latent @ z + self.b1).astype(np.float32)
        return self.folded.run(None, {"points": pts, "bias1": bias1})[0]

    def pipeline(self, img):
        """The authors' generate.py order (tests/gen/reference_pipeline.run_pipeline) on ORT heads."""
        import reference_pipeline as R

        z = self.encode(img)
        V0, F0 = self.template
        n = R.N_SAMPLES
        live0 = np.ones(len(F0), dtype=bool)
        V1 = self.head("decoder.0", z, V0)
        P1, fid1 = R.sample_points(V1, F0, live0, n, R.DEFAULT_SAMPLING_SEED, 1)
        e1 = self.head("estimate", z, P1)[:, 0]
        fe1, nan1 = R.face_errors(e1, fid1, len(F0))
        F1, _ = R.prune(F0, fe1, nan1, R.TAU)
        V2 = self.head("decoder2.0", z, V1) + V1
        P2, fid2 = R.sample_points(V2, F1, R.live_rows(F1), n, R.DEFAULT_SAMPLING_SEED, 2)
        e2 = self.head("estimate2", z, P2)[:, 0]
        fe2, nan2 = R.face_errors(e2, fid2, len(F0))
        F2, _ = R.prune(F1, fe2, nan2, R.TAU / R.TAU_DECAY)
        _, _, pairs, _ = R.boundary_info(F2)
        ab = self.head("refine", z, V2[pairs[:, 0]]) if len(pairs) else np.zeros((0, 2), np.float32)
        V3 = R.refine(V2, pairs, ab)
        return V3, F2

    def load_template(self, path):
        """V0 [2562,3] f32, F0 [5120,3] i64 from the golden template bundle."""
        import json

        meta = json.load(open(path + ".json"))
        blob = open(path + ".bin", "rb").read()
        dts = {"f32": "<f4", "i32": "<i4", "i64": "<i8", "u8": "u1"}
        arrs = {}
        for t in meta["tensors"]:
            arrs[t["name"]] = np.frombuffer(blob, dts[t["dtype"]], count=int(np.prod(t["shape"])),
                                            offset=t["offset"]).reshape(t["shape"])
        self.template = (arrs["V0"].astype(np.float32), arrs["F0"].astype(np.int64))


if __name__ == "__main__":
    export(sys.argv[1])
