//! Where the time of one `ae` step goes (issue #23), burn's autodiff against the hand-written
//! fast path, phase by phase, on the same weights and batch (`synthetic:16` shapes).
//!
//! ```text
//! cargo run --profile test -p tmnet-lite-train --example ae_step_profile -- [--batch 16] [--points 2562] \
//!     [--latent 512] [--widths 256,128,64] [--threads 2] [--steps 3] [--frozen-bn]
//! ```
//!
//! Prints the median seconds of each phase over `--steps` steps (after one warm-up step) and
//! the achieved GFLOP/s of the GEMM-bound phases (forward + backward multiply-adds of the dense
//! layers counted from the shapes, 2 FLOPs each).

use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Device;
use tmnet_lite_train::config::{self, InputKind, RunConfig, StageKind, TemplateChoice, Weights};
use tmnet_lite_train::data::{Batch, Shapes};
use tmnet_lite_train::fast::ae::{self, AeNet};
use tmnet_lite_train::fast::{points_cm, transpose, Kern};
use tmnet_lite_train::loss::{nn_term, scalar, t_pts, to_pts, to_vec};
use tmnet_lite_train::model::{Arch, HeadId, TmNet};
use tmnet_lite_train::steps;

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned().unwrap_or_else(|| default.to_string())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let bsz: usize = arg(&args, "--batch", "16").parse().unwrap();
    let pts: usize = arg(&args, "--points", "2562").parse().unwrap();
    let latent: usize = arg(&args, "--latent", "512").parse().unwrap();
    let widths: Vec<usize> = arg(&args, "--widths", "256,128,64").split(',').map(|w| w.parse().unwrap()).collect();
    let threads: usize = arg(&args, "--threads", "2").parse().unwrap();
    let steps_n: usize = arg(&args, "--steps", "3").parse().unwrap();
    let frozen_bn = args.iter().any(|a| a == "--frozen-bn");
    let _ = rayon::ThreadPoolBuilder::new().num_threads(threads).build_global();
    let cfg = RunConfig {
        arch: Arch { input_size: 128, latent, head_widths: widths.clone(), enc_widths: [64, 128, 256, 512], est_stretch: false, est_fourier: 0 },
        schedule: config::parse_schedule("ae:10", 1e-3).unwrap(),
        weights: Weights::default(),
        batch: bsz,
        gt_points: pts,
        samples: 2500,
        prune_samples: 10000,
        tau: [0.1, 0.05],
        seed: 6185,
        data: "synthetic:16".into(),
        categories: vec![],
        max_views: 0,
        ckpt_every: 100,
        val_every: 0,
        val_shapes: 1,
        log_every: 1,
        recalibrate_at_subnet2: 0,
        input: InputKind::Points,
        input_points: pts,
        template: TemplateChoice::Sphere,
        init: None,
        frozen_bn,
    };
    let dev = Device::flex().autodiff();
    let shapes = Shapes::new(tmnet_lite_train::train::open_source(&cfg, "train").unwrap());
    let batch = |step: usize| Batch { step, items: (0..bsz).map(|i| (i % 16, 0)).collect(), images: Vec::new(), shapes: (0..bsz).map(|i| shapes.get(i % 16).unwrap()).collect() };
    let mut model = steps::configure(TmNet::with_pointnet(&cfg.arch, cfg.seed, true, &dev), StageKind::Ae, true, frozen_bn);
    let mut optim = AdamConfig::new().init();

    // FLOPs of the dense layers (forward; backward is twice that, less the first layers' input
    // gradients).
    let r = (bsz * pts) as f64;
    let pn_macs = r * (3.0 * 64.0 + 64.0 * 128.0 + 128.0 * 1024.0) + bsz as f64 * 1024.0 * latent as f64;
    let mut head_macs = r * 3.0 * widths[0] as f64 + bsz as f64 * latent as f64 * widths[0] as f64;
    for w in widths.windows(2) {
        head_macs += r * (w[0] * w[1]) as f64;
    }
    head_macs += r * *widths.last().unwrap() as f64 * 3.0;
    let gflop = |macs: f64| 2.0 * macs / 1e9;
    println!("ae step: batch {bsz}, {pts} points, latent {latent}, heads {widths:?}, {threads} threads, frozen_bn {frozen_bn}");
    println!("dense-layer FLOPs: PointNet {:.1} GFLOP forward, deform1 {:.1} GFLOP forward (backward about 2x)\n", gflop(pn_macs), gflop(head_macs));

    // burn.
    let mut tb: Vec<[f64; 6]> = Vec::new();
    for s in 0..=steps_n {
        let b = batch(s);
        let t = Instant::now();
        let (inputs, sphere) = steps::ae_inputs(&b, &cfg);
        let t0 = t.elapsed().as_secs_f64();
        let pn = model.pointnet.as_ref().unwrap();
        let n = inputs[0].len();
        let flat: Vec<[f32; 3]> = inputs.iter().flatten().copied().collect();
        let z = pn.forward(t_pts(&flat, &dev).reshape([bsz, n, 3]));
        let _ = to_vec(z.clone().detach());
        let t1 = t.elapsed().as_secs_f64();
        let d1 = model.head(HeadId::Deform1);
        let sflat: Vec<[f32; 3]> = sphere.iter().flatten().copied().collect();
        let out = d1.forward(t_pts(&sflat, &dev).reshape([bsz, pts, 3]), d1.latent_term(z)).tanh();
        let outc = to_pts(out.clone().detach());
        let t2 = t.elapsed().as_secs_f64();
        let (gp, p2g, g2p) = steps::ae_targets(&outc, &b, &cfg);
        let gt = t_pts(&gp, &dev);
        let cd = nn_term(out.clone(), gt.clone(), &p2g, &dev) + nn_term(gt, out, &g2p, &dev);
        let _ = scalar(&cd);
        let t3 = t.elapsed().as_secs_f64();
        let grads = GradientsParams::from_grads(cd.backward(), &model);
        let t4 = t.elapsed().as_secs_f64();
        model = optim.step(1e-4, model, grads);
        let _ = to_vec(model.head(HeadId::Deform1).bo.val());
        let t5 = t.elapsed().as_secs_f64();
        if s > 0 {
            tb.push([t0, t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4]);
        }
    }
    let col = |v: &[[f64; 6]], i: usize| median(v.iter().map(|r| r[i]).collect());
    let total_b = median(tb.iter().map(|r| r.iter().sum()).collect());
    println!("burn (autodiff, Flex), median of {steps_n}:");
    println!("  inputs {:.3}s, PointNet fwd {:.3}s ({:.1} GFLOP/s), deform1 fwd {:.3}s ({:.1} GFLOP/s), Chamfer targets + loss {:.3}s",
        col(&tb, 0), col(&tb, 1), gflop(pn_macs) / col(&tb, 1), col(&tb, 2), gflop(head_macs) / col(&tb, 2), col(&tb, 3));
    println!("  backward {:.3}s ({:.1} GFLOP/s), Adam {:.3}s; total {total_b:.3}s", col(&tb, 4), 2.0 * gflop(pn_macs + head_macs) / col(&tb, 4), col(&tb, 5));

    // fast.
    let mut k = Kern::new(threads);
    let mut tf: Vec<[f64; 8]> = Vec::new();
    for s in 0..=steps_n {
        let b = batch(s);
        let t = Instant::now();
        let mut net = AeNet::from_model(&model);
        let (inputs, sphere) = steps::ae_inputs(&b, &cfg);
        let t0 = t.elapsed().as_secs_f64();
        let n = inputs[0].len();
        let (z, pc) = net.pointnet.forward(&mut k, points_cm(&inputs), bsz, n);
        let t1 = t.elapsed().as_secs_f64();
        let (out, hc) = net.head.forward(&mut k, points_cm(&sphere), z, bsz, pts);
        let t2 = t.elapsed().as_secs_f64();
        let rows = transpose(&out, 3, bsz * pts);
        let outc: Vec<[f32; 3]> = rows.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let (gp, p2g, g2p) = steps::ae_targets(&outc, &b, &cfg);
        let (_loss, d) = ae::chamfer(&outc, &gp, &p2g, &g2p);
        let dflat: Vec<f32> = d.iter().flatten().copied().collect();
        let dout = transpose(&dflat, bsz * pts, 3);
        let t3 = t.elapsed().as_secs_f64();
        let (hg, dz) = net.head.backward(&mut k, hc, dout);
        let t4 = t.elapsed().as_secs_f64();
        let pg = net.pointnet.backward(&mut k, pc, &dz);
        let t5 = t.elapsed().as_secs_f64();
        let g = AeNet { pointnet: pg, head: hg };
        net.store_statistics(&model);
        let grads = g.to_gradients(&model);
        let t6 = t.elapsed().as_secs_f64();
        model = optim.step(1e-4, model, grads);
        let _ = to_vec(model.head(HeadId::Deform1).bo.val());
        let t7 = t.elapsed().as_secs_f64();
        if s > 0 {
            tf.push([t0, t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6]);
        }
    }
    let colf = |i: usize| median(tf.iter().map(|r| r[i]).collect());
    let total_f = median(tf.iter().map(|r| r.iter().sum()).collect());
    println!("fast (core GEMMs), median of {steps_n}:");
    println!("  weights in + inputs {:.3}s, PointNet fwd {:.3}s ({:.1} GFLOP/s), deform1 fwd {:.3}s ({:.1} GFLOP/s), Chamfer targets + loss {:.3}s",
        colf(0), colf(1), gflop(pn_macs) / colf(1), colf(2), gflop(head_macs) / colf(2), colf(3));
    println!("  deform1 bwd {:.3}s ({:.1} GFLOP/s), PointNet bwd {:.3}s ({:.1} GFLOP/s), gradients out {:.3}s, burn Adam {:.3}s; total {total_f:.3}s",
        colf(4), 2.0 * gflop(head_macs) / colf(4), colf(5), 2.0 * gflop(pn_macs) / colf(5), colf(6), colf(7));
    println!("\nburn / fast: {:.2}x", total_b / total_f);
    let _ = model.valid();
}
