//! Timings of the metrics on synthetic data: `cargo run -p tmnet-lite-eval --example bench_metrics --release`.
//!
//! Points are sampled on a sphere and on a slightly deformed sphere (a realistic CD/EMD regime: nearby
//! surfaces, not independent uniform clouds). Prints median wall time over a few repetitions.

use std::time::Instant;

use tmnet_lite_eval as ev;

fn sphere(n: usize, seed: u64, bump: f32) -> Vec<[f32; 3]> {
    let mut r = ev::rng::SplitMix64::new(seed);
    (0..n)
        .map(|_| loop {
            let p = [r.next_f64() as f32 * 2.0 - 1.0, r.next_f64() as f32 * 2.0 - 1.0, r.next_f64() as f32 * 2.0 - 1.0];
            let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            if l > 1e-3 && l <= 1.0 {
                let s = (1.0 + bump * (3.0 * p[0] / l).sin()) / l * 0.5;
                break [p[0] * s, p[1] * s, p[2] * s];
            }
        })
        .collect()
}

/// CPU time of the calling thread in seconds (Linux `/proc/thread-self/schedstat`; NaN elsewhere).
/// On a shared machine this is a steadier figure than wall time; with the `parallel` feature it
/// misses the work done on rayon's threads.
fn thread_cpu() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse::<f64>().ok()))
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// Median wall time and mean calling-thread CPU time over `reps` runs.
fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, f64, T) {
    let mut ts = Vec::new();
    let mut last = None;
    let c0 = thread_cpu();
    for _ in 0..reps {
        let t = Instant::now();
        last = Some(f());
        ts.push(t.elapsed().as_secs_f64());
    }
    let cpu = (thread_cpu() - c0) / reps as f64;
    ts.sort_by(f64::total_cmp);
    (ts[ts.len() / 2], cpu, last.unwrap())
}

fn main() {
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    println!("threads available: {threads} (parallel feature: {})", cfg!(feature = "parallel"));
    for &n in &[2048usize, 10_000] {
        let a = sphere(n, 1, 0.05);
        let b = sphere(n, 2, 0.0);
        let (t, cpu, c) = time(31, || ev::chamfer(&a, &b));
        println!("chamfer {n} x {n}: wall {:.2} ms, cpu {:.2} ms  (cd x1000 = {:.4})", t * 1e3, cpu * 1e3, c.cd * 1e3);
        let (t, cpu, _) = time(31, || ev::KdTree::new(&b));
        println!("  kd-tree build {n}: wall {:.2} ms, cpu {:.2} ms", t * 1e3, cpu * 1e3);
    }
    for &n in &[2048usize, 5000, 10_000] {
        let a = sphere(n, 3, 0.05);
        let b = sphere(n, 4, 0.0);
        let reps = if n > 5000 { 1 } else { 3 };
        let (t, cpu, r) = time(reps, || ev::emd_assignment(&a, &b, &ev::EmdOptions::default()).unwrap());
        println!(
            "emd {n} x {n}: wall {:.3} s, cpu {:.3} s  (emd x100 = {:.4}, bound {:.3}%, measured gap {:.4}%, phases {}, bids {}, rescans {})",
            t,
            cpu,
            r.mean * 100.0,
            100.0 * r.gap_bound / r.mean,
            100.0 * (r.mean - r.lower_bound) / r.lower_bound,
            r.phases,
            r.bids,
            r.rescans
        );
    }
    // ICP on 10k points with a small known motion.
    let tgt = sphere(10_000, 7, 0.2);
    let src: Vec<[f32; 3]> =
        tgt.iter().map(|p| [p[0] * 0.995 - p[1] * 0.0998 + 0.02, p[0] * 0.0998 + p[1] * 0.995, p[2] - 0.01]).collect();
    let (t, cpu, fit) = time(3, || ev::icp(&src, &tgt, &ev::IcpOptions::default()));
    println!(
        "icp 10000 -> 10000: wall {:.1} ms, cpu {:.1} ms, {} iterations, rmse {:.2e}",
        t * 1e3,
        cpu * 1e3,
        fit.iterations,
        fit.rmse
    );
    // Surface sampling.
    let sphere = tmnet_lite::mesh::template::icosphere(4).expect("level 4 is valid");
    let (pos, faces) = (sphere.positions, sphere.faces);
    let (t, cpu, s) = time(31, || ev::sample_mesh(&pos, &faces, 10_000, 1));
    println!(
        "sample_mesh 10000 on {} faces: wall {:.2} ms, cpu {:.2} ms ({} points)",
        faces.len(),
        t * 1e3,
        cpu * 1e3,
        s.len()
    );
    // One shape through the driver, both presets: a slightly squashed and shifted sphere mesh vs GT
    // points on the unit sphere.
    let gt = ev::sample_mesh(&pos, &faces, 10_000, 99);
    let pred: Vec<[f32; 3]> = pos.iter().map(|p| [p[0] * 1.02 + 0.01, p[1] * 0.97, p[2]]).collect();
    let item =
        ev::EvalItem { category: "sphere".into(), id: "s0".into(), column: "demo".into(), positions: pred, faces };
    for cfg in [ev::EvalConfig::readme(), ev::EvalConfig::paper()] {
        let name = cfg.protocol.clone();
        let e = ev::Evaluator::new(cfg);
        let (t, cpu, r) = time(1, || e.evaluate_item(&item, &gt));
        println!(
            "driver, {name} protocol, one shape: wall {:.3} s, cpu {:.3} s (cd x1000 {:.3}, emd x100 {:.3}, f@0.002 {:.1}%)",
            t,
            cpu,
            r.chamfer.unwrap().cd * 1e3,
            r.emd.unwrap() * 100.0,
            r.fscore[0].f * 100.0
        );
    }
}
