//! Writes a tau-sweep PNG from synthetic per-shape measurements, to check the figure's look:
//! `cargo run -p tmnet-lite-eval --example tau_sweep_demo --release -- out.png`.
//!
//! The numbers are made up (they mimic the paper's trend: pruning more, i.e. a lower tau, removes
//! faces far from the GT, so prediction -> GT falls while GT -> prediction rises). Real sweeps come from
//! `tmnet-lite eval` with one column per tau, then [`tmnet_lite_eval::tau_points_from_shapes`].

use tmnet_lite_eval::{aggregate_tau_sweep, plot_tau_sweep, Chamfer, PlotOptions};

fn main() {
    let out = std::env::args().nth(1).unwrap_or_else(|| "tau_sweep.png".into());
    let taus: [f64; 7] = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0];
    let mut m = Vec::new();
    let mut r = tmnet_lite_eval::rng::SplitMix64::new(1);
    for shape in 0..50 {
        for &tau in &taus {
            let noise = 1.0 + 0.2 * (r.next_f64() - 0.5) + 0.01 * shape as f64 / 50.0;
            let a_to_b = (1.2 + 1.1 * (tau / 0.1).ln().max(-3.0) / 3.0 + 1.0) * 1e-3 * noise;
            let b_to_a = (1.3 + 2.5 * (0.05 / tau).powf(0.8)) * 1e-3 * noise;
            m.push((tau, Chamfer { a_to_b, b_to_a, cd: a_to_b + b_to_a }));
        }
    }
    let pts = aggregate_tau_sweep(&m);
    for p in &pts {
        println!(
            "tau {:<5} cd {:.3}  pred->gt {:.3}  gt->pred {:.3}  (n={})",
            p.tau,
            p.cd * 1e3,
            p.a_to_b * 1e3,
            p.b_to_a * 1e3,
            p.count
        );
    }
    plot_tau_sweep(&pts, std::path::Path::new(&out), &PlotOptions::default()).expect("write png");
    println!("wrote {out}");
}
