"""What can a stage-1 error estimator learn on a model's deformations? (PyTorch, CPU)

Reads the dumps of `cli/examples/dump_stage1.rs` (latent z, stage-1 vertices V1, GT points per
view), trains a stand-alone estimator MLP `[features(xyz); z] -> widths -> 1` (sigmoid) with the
authors' loss (MSE against each sample's unsquared distance to the GT), and scores it the way the
pipeline prunes: stage 1 only, 10 000 area-weighted samples, a face goes when the max of e^2 over
its samples exceeds tau / 10; then CD x1000 (readme protocol: 2048 points each side) per category.
`--input oracle` prunes by the true distances (the ceiling).

    cargo run --release -p tmnet-lite-cli --example dump_stage1 -- DATASET MODEL train 2 DIR/train.bin plane,bench,chair,table
    cargo run --release -p tmnet-lite-cli --example dump_stage1 -- DATASET MODEL val 1 DIR/val.bin plane,bench,chair,table
    python3 train/research/estimator_probe.py --dir DIR --input fourier --octaves 6 --steps 2000

The results (session 8) are in docs/training.md, "Estimators with Fourier features". Sampling here
is numpy's, not the core's SplitMix64 stream, so figures differ from `tmnet-lite eval` by a few
percent; compare runs of this script with each other.
"""
import argparse, json, math, os, pickle, time

import numpy as np
import torch
import torch.nn as nn


def load(d, name):
    idx = json.load(open(os.path.join(d, name + '.bin.json')))
    raw = np.fromfile(os.path.join(d, name + '.bin'), dtype='<f4')
    F = np.fromfile(os.path.join(d, name + '.bin.faces'), dtype='<u4').reshape(-1, 3).astype(np.int64)
    V0 = np.fromfile(os.path.join(d, name + '.bin.template'), dtype='<f4').reshape(-1, 3)
    Z, V, G, C, o = [], [], [], [], 0
    for it in idx:
        Z.append(raw[o:o + it['z']]); o += it['z']
        V.append(raw[o:o + 3 * it['v']].reshape(-1, 3)); o += 3 * it['v']
        G.append(raw[o:o + 3 * it['gt']].reshape(-1, 3)); o += 3 * it['gt']
        C.append(it['category'])
    return dict(Z=np.stack(Z), V=np.stack(V), G=G, C=C, F=F, V0=V0)


def areas(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def sample(V, F, n, rng, alive=None):
    w = areas(V, F) * (1.0 if alive is None else alive)
    fid = rng.choice(len(F), size=n, p=w / w.sum())
    r1, r2 = rng.random(n), rng.random(n)
    m = r1 + r2 > 1
    r1[m], r2[m] = 1 - r1[m], 1 - r2[m]
    a, b, c = V[F[fid, 0]], V[F[fid, 1]], V[F[fid, 2]]
    return (a + r1[:, None] * (b - a) + r2[:, None] * (c - a)).astype(np.float32), fid


def nn_dist(P, G):
    P, G = torch.from_numpy(P), torch.from_numpy(G)
    return torch.cat([torch.cdist(P[i:i + 4096], G).min(1).values for i in range(0, len(P), 4096)]).numpy()


def stretch(V, V0, F):
    return np.clip(np.log(np.maximum(areas(V, F) / areas(V0, F), 1e-12)), -8, 8).astype(np.float32)


def with_samples(data, n_per, seed):
    rng = np.random.default_rng(seed)
    P, D, S = [], [], []
    for i in range(len(data['Z'])):
        pts, fid = sample(data['V'][i], data['F'], n_per, rng)
        g = data['G'][i][rng.choice(len(data['G'][i]), 2048, replace=False)]
        P.append(pts); D.append(nn_dist(pts, g)); S.append(stretch(data['V'][i], data['V0'], data['F'])[fid])
    return dict(data, P=np.stack(P), D=np.stack(D), S=np.stack(S))


class Estimator(nn.Module):
    """`[xyz (+ stretch) (+ Fourier octaves); z] -> widths -> 1`, ReLU, sigmoid; the first layer
    split into a per-point and a per-shape part (the same function as one dense layer)."""

    def __init__(self, use_stretch, octaves, widths, latent):
        super().__init__()
        self.use_stretch, self.octaves = use_stretch, octaves
        fin = 3 + 6 * octaves + int(use_stretch)
        self.wz = nn.Linear(latent, widths[0])
        self.wx = nn.Linear(fin, widths[0], bias=False)
        layers = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.ReLU(), nn.Linear(a, b)]
        layers += [nn.ReLU(), nn.Linear(widths[-1], 1)]
        self.rest = nn.Sequential(*layers)
        with torch.no_grad():  # start at a typical distance, not 0.5 (see EST_INIT_MEAN in the trainer)
            self.rest[-1].bias.fill_(math.log(0.05 / 0.95))

    def forward(self, z, x, s):
        fs = [x]
        for k in range(self.octaves):
            fs += [torch.sin((2 ** k) * math.pi * x), torch.cos((2 ** k) * math.pi * x)]
        if self.use_stretch:
            fs.append(s[..., None] / 4)
        h = self.wz(z)[:, None, :] + self.wx(torch.cat(fs, -1))
        return torch.sigmoid(self.rest(h)).squeeze(-1)


def evaluate(est, val, taus):
    per = {t: [] for t in taus}
    with torch.no_grad():
        for i in range(len(val['Z'])):
            rng = np.random.default_rng(7 + i)
            V, F = val['V'][i], val['F']
            g = val['G'][i][rng.choice(len(val['G'][i]), 2048, replace=False)]
            pts, fid = sample(V, F, 10000, rng)
            if est is None:
                e = nn_dist(pts, g)
            else:
                s = stretch(V, val['V0'], F)[fid]
                e = est(torch.from_numpy(val['Z'][i][None]), torch.from_numpy(pts[None]), torch.from_numpy(s[None]))[0].numpy()
            fe = np.zeros(len(F), np.float32)
            np.maximum.at(fe, fid, e * e)
            for t in taus:
                alive = (fe <= t / 10).astype(np.float64)
                if alive.sum() == 0:
                    continue
                q, _ = sample(V, F, 2048, np.random.default_rng(1000 + i), alive)
                d = torch.cdist(torch.from_numpy(q), torch.from_numpy(g)) ** 2
                per[t].append((val['C'][i], 1000 * (d.min(1).values.mean().item() + d.min(0).values.mean().item())))
    return {t: {c: float(np.mean([v for cc, v in rows if cc == c])) for c in sorted({r[0] for r in rows})} for t, rows in per.items()}


def show(out):
    return ' | '.join(f'tau {t}: ' + ' '.join(f'{c} {v:.3f}' for c, v in o.items()) for t, o in out.items())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--dir', required=True, help='folder with train.bin* and val.bin* from dump_stage1')
    ap.add_argument('--input', choices=['xyz', 'stretch', 'fourier', 'stretch+fourier', 'oracle'], default='xyz')
    ap.add_argument('--octaves', type=int, default=6)
    ap.add_argument('--steps', type=int, default=2000)
    ap.add_argument('--lr', type=float, default=1e-3, help='Adam; x0.1 from half the steps')
    ap.add_argument('--widths', default='256,128,64')
    ap.add_argument('--taus', default='0.02,0.05,0.1')
    ap.add_argument('--threads', type=int, default=1)
    ap.add_argument('--eval-every', type=int, default=2000)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    taus = [float(t) for t in a.taus.split(',')]
    cache = os.path.join(a.dir, 'probe_samples.pkl')
    if os.path.exists(cache):
        tr, va = pickle.load(open(cache, 'rb'))
    else:
        tr, va = with_samples(load(a.dir, 'train'), 3000, 1), load(a.dir, 'val')
        pickle.dump((tr, va), open(cache, 'wb'), protocol=4)
    print('no pruning', show(evaluate(None, va, [1e9])), flush=True)
    if a.input == 'oracle':
        print('oracle', show(evaluate(None, va, taus)))
        return
    torch.manual_seed(0)
    octaves = a.octaves if 'fourier' in a.input else 0
    est = Estimator('stretch' in a.input, octaves, tuple(int(w) for w in a.widths.split(',')), tr['Z'].shape[1])
    opt = torch.optim.Adam(est.parameters(), lr=a.lr)
    Z, P, D, S = map(torch.from_numpy, (tr['Z'], tr['P'], tr['D'], tr['S']))
    rng, t0 = np.random.default_rng(3), time.time()
    for step in range(1, a.steps + 1):
        bi = torch.from_numpy(rng.choice(len(Z), 32, replace=False))
        pi = torch.from_numpy(rng.choice(P.shape[1], 1000, replace=False))
        e = est(Z[bi], P[bi][:, pi], S[bi][:, pi])
        loss = ((e - D[bi][:, pi]) ** 2).mean()
        opt.zero_grad(); loss.backward(); opt.step()
        if step == a.steps // 2:
            for g in opt.param_groups:
                g['lr'] = a.lr / 10
        if step % 500 == 0:
            print(f'step {step} loss {loss.item():.3e} mean estimate {e.mean().item():.3e} {time.time() - t0:.0f}s', flush=True)
        if step % a.eval_every == 0 or step == a.steps:
            print(f'  val step {step}:', show(evaluate(est, va, taus)), flush=True)


if __name__ == '__main__':
    main()
