//! Write PyTorch's golden final mesh (`pipeline_full`: V3 on the template faces kept after prune 2,
//! from tests/gen/reference_pipeline.py) as an OBJ, e.g. as the `--target` of
//! `tmnet-weights compare`:
//!
//! ```sh
//! cargo run --release -p tmnet-lite-tests --example golden_mesh_obj -- /tmp/golden_full.obj
//! ```

use std::fmt::Write;

use tmnet_lite_tests::golden::Bundle;

fn main() {
    let out = std::env::args().nth(1).unwrap_or_else(|| "golden_full.obj".into());
    let p = Bundle::load("pipeline_full");
    let f0 = Bundle::load("template").idx3("F0");
    let mut s = String::from("# tmnet-lite golden reconstruction (PyTorch reference pipeline, pipeline_full: V3, faces kept after prune 2)\n");
    for v in p.f32x3("V3") {
        let _ = writeln!(s, "v {} {} {}", v[0], v[1], v[2]);
    }
    let mut n = 0;
    for (f, k) in f0.iter().zip(p.u8("kept2")) {
        if k == 1 {
            let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
            n += 1;
        }
    }
    std::fs::write(&out, s).unwrap_or_else(|e| panic!("writing {out}: {e}"));
    println!("wrote {out}: 2562 vertices, {n} faces");
}
