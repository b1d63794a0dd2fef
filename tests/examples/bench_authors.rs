//! Per-stage timings of the whole pipeline in the authors' configuration (ResNet-18 at 224x224,
//! latent 1024, heads 1027-513-256, 10 000 samples per estimate, tau 0.1 / 0.05), with the
//! deterministic test weights (the arithmetic does not depend on the values).
//!
//! `cargo run --release -p tmnet-lite-tests --example bench_authors -- [--runs N] [--threads T] [--isa NAME]`

use tmnet_lite::{Engine, EngineOptions, Head, Isa, ReconstructOptions, Weights};
use tmnet_lite_tests::detweights::{svr_tmnet_state_dict, ArchCfg, TensorData, DEFAULT_SEED};
use tmnet_lite_tests::golden::Bundle;
use tmnet_lite_weights::{convert, ConvertOptions, SourceFormat, StateDict, Tensor};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| args.iter().position(|a| a == k).and_then(|i| args.get(i + 1)).cloned();
    let runs: usize = get("--runs").map(|v| v.parse().expect("--runs N")).unwrap_or(3);
    let threads: usize = get("--threads").map(|v| v.parse().expect("--threads T")).unwrap_or(1);
    let isa = get("--isa").map(|n| Isa::from_name(&n).expect("unknown --isa"));

    let mut sd = StateDict::new(SourceFormat::Safetensors);
    for t in svr_tmnet_state_dict(DEFAULT_SEED, &ArchCfg::FULL) {
        let tensor = match &t.data {
            TensorData::F32(v) => Tensor::from_f32(&t.shape, v),
            TensorData::I64(v) => Tensor::from_i64(&t.shape, v),
        };
        sd.push(t.name.clone(), tensor).unwrap();
    }
    let (bytes, _) = convert(&sd, &ConvertOptions::default()).unwrap();
    let engine = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { isa, threads, clock: None, ..Default::default() }).unwrap();
    let input = Bundle::load("encoder_full").f32("input");
    println!("isa {} ({}), threads {}, runs {} (best of)", engine.isa().name(), tmnet_lite::kernels::kernel_name(engine.isa()), engine.threads(), runs);

    let mut best: Option<tmnet_lite::Timings> = None;
    let mut stats = None;
    for _ in 0..runs {
        let t0 = std::time::Instant::now();
        let z = engine.encode_tensor(&input).unwrap();
        let enc = t0.elapsed().as_secs_f64() * 1e3;
        let r = engine.reconstruct_latent(&z, &ReconstructOptions::default()).unwrap();
        let mut t = r.timings;
        t.encoder_ms = enc;
        t.total_ms += enc;
        stats = Some((r.stats, r.mesh.faces.len(), r.mesh.positions.len()));
        best = Some(match best {
            Some(b) if b.total_ms <= t.total_ms => b,
            _ => t,
        });
    }
    let t = best.unwrap();
    let gf = |macs: f64, ms: f64| if ms > 0.0 { 2.0 * macs / (ms * 1e6) } else { 0.0 };
    let head = |h: Head, n: f64| engine.head_macs_per_point(h) as f64 * n;
    let nv = engine.template().0.len() as f64;
    let (st, faces, verts) = stats.unwrap();
    let rows = [
        ("encoder (ResNet-18 224)", t.encoder_ms, engine.encoder_macs() as f64),
        ("deform1 (2562 vertices)", t.deform1_ms, head(Head::Deform1, nv)),
        ("sample1 (10000)", t.sample1_ms, 0.0),
        ("estimate1 (10000)", t.estimate1_ms, head(Head::Estimate1, 10_000.0)),
        ("prune1 + cleanup", t.prune1_ms, 0.0),
        ("deform2 (2562 vertices)", t.deform2_ms, head(Head::Deform2, nv)),
        ("sample2 (10000)", t.sample2_ms, 0.0),
        ("estimate2 (10000)", t.estimate2_ms, head(Head::Estimate2, 10_000.0)),
        ("prune2 + cleanup", t.prune2_ms, 0.0),
        ("refine (boundary vertices)", t.refine_ms, head(Head::Refine, st.refined_vertices as f64)),
    ];
    println!("{:<28} {:>10} {:>10}", "stage", "ms", "GFLOP/s");
    for (name, ms, macs) in rows {
        println!("{:<28} {:>10.2} {:>10.1}", name, ms, gf(macs, ms));
    }
    println!("{:<28} {:>10.2}", "total", t.total_ms);
    println!("mesh: {verts} vertices, {faces} faces; pruned {} + {}; refined {} vertices", st.pruned1, st.pruned2, st.refined_vertices);
}
