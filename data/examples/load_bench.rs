//! Time `Dataset::load_points` + `Dataset::load_view` on a built dataset:
//! `cargo run --release --example load_bench -- DIR [N]`.
use std::time::Instant;
use tmnet_lite_data::{Dataset, Split};

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = args.next().expect("usage: load_bench DIR [N]");
    let n: usize = args.next().map(|s| s.parse().unwrap()).unwrap_or(200);
    let t0 = Instant::now();
    let ds = Dataset::open(std::path::Path::new(&dir)).unwrap();
    println!(
        "open: {:.1} ms ({} shapes)",
        t0.elapsed().as_secs_f64() * 1e3,
        ds.all_shapes().len()
    );
    let train = ds.shapes(Split::Train);
    let (mut tp, mut tv) = (0.0, 0.0);
    for k in 0..n {
        let e = train[(k * 7919) % train.len()];
        let t = Instant::now();
        let pc = ds.load_points(e).unwrap();
        tp += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let img = ds.load_view(e, k % e.n_views).unwrap();
        tv += t.elapsed().as_secs_f64();
        assert_eq!(pc.len(), e.n_points);
        assert_eq!(img.data.len(), (img.width * img.height * 4) as usize);
    }
    println!(
        "load_points {:.3} ms, load_view {:.3} ms per sample (n = {n})",
        tp * 1e3 / n as f64,
        tv * 1e3 / n as f64
    );
}
