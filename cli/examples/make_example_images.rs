//! Regenerate `examples/images/*.png`: procedural shapes of the data crate rendered by its
//! R2N2-style renderer (137x137 RGBA, transparent background), as the training renders are made.
//! No ShapeNet data is involved.
//!
//! ```text
//! cargo run -p tmnet-lite-cli --example make_example_images [OUT_DIR]
//! ```

use std::path::PathBuf;

use tmnet_lite_data::camera::{Camera, R2N2_DISTANCE_SCALE, R2N2_FOV_DEG};
use tmnet_lite_data::dataset::procedural_shape;
use tmnet_lite_data::render::{render_mesh, RenderMesh, RenderOptions};

/// (file stem, category, shape index, azimuth deg, elevation deg, distance factor)
const EXAMPLES: [(&str, &str, usize, f32, f32, f32); 5] = [
    ("chair", "chair", 0, 45.0, 27.5, 0.8),
    ("table", "table", 0, 30.0, 28.0, 0.8),
    ("plane", "plane", 0, 135.0, 26.0, 0.8),
    ("bench", "bench", 0, 60.0, 27.0, 0.8),
    ("mug", "mug", 0, 20.0, 29.0, 0.75),
];

const SEED: u64 = 2019;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/images"));
    std::fs::create_dir_all(&out)?;
    for (stem, category, index, az, el, d) in EXAMPLES {
        let g = procedural_shape(category, index, SEED)?;
        let (mesh, face_materials, _) = g.shape.mesh();
        let rm = RenderMesh::new(&mesh, &face_materials, &g.shape.materials);
        let cam = Camera::new(az, el, d * R2N2_DISTANCE_SCALE, R2N2_FOV_DEG);
        let img = render_mesh(&rm, &cam, &RenderOptions::new(137));
        let p = out.join(format!("{stem}.png"));
        img.save_png(&p)?;
        println!("{} ({category} #{index}, styles {:?})", p.display(), g.style);
    }
    Ok(())
}
