//! Single-threaded render timing (wall and process CPU) at 137x137, 3x3 supersampling,
//! including PNG encoding: `cargo run --release --example render_bench -- [MESH.obj ...]`.
use std::time::Instant;
use tmnet_lite_data::camera::{Camera, R2N2_FOV_DEG};
use tmnet_lite_data::dataset::{process_cpu_seconds, procedural_shape};
use tmnet_lite_data::render::{render_mesh, Material, RenderMesh, RenderOptions};
use tmnet_lite_data::rng::Rng;
use tmnet_lite_data::{real, TriMesh};

fn bench(name: &str, rm: &RenderMesh) {
    let n = 40;
    let mut r = Rng::new(1);
    let (t0, c0) = (Instant::now(), process_cpu_seconds());
    let mut bytes = 0;
    for _ in 0..n {
        let cam = Camera::new(r.range(0.0, 360.0), r.range(25.0, 30.0), r.range(1.14, 1.66), R2N2_FOV_DEG);
        bytes += render_mesh(rm, &cam, &RenderOptions::new(137)).to_png().unwrap().len();
    }
    let wall = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
    let cpu = match (c0, process_cpu_seconds()) {
        (Some(a), Some(b)) => format!("{:.1}", (b - a) * 1e3 / n as f64),
        _ => "?".into(),
    };
    println!("{name}: {} triangles, {wall:.1} ms wall, {cpu} ms CPU per view (render + PNG, {} B/view)", rm.num_faces(), bytes / n);
}

fn main() {
    for cat in ["chair", "plane", "lamp"] {
        let g = procedural_shape(cat, 0, 2019).unwrap();
        let (m, fm, _) = g.shape.mesh();
        bench(&format!("procedural {cat}"), &RenderMesh::new(&m, &fm, &g.shape.materials));
    }
    for p in std::env::args().skip(1) {
        let mut m = TriMesh::load_obj(std::path::Path::new(&p)).unwrap();
        real::prepare_mesh(&mut m, tmnet_lite_data::Normalization::IDENTITY_ROTATION).unwrap();
        bench(&p, &RenderMesh::single(&m, &Material::default()));
    }
}
