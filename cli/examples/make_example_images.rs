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

/// (file stem, category, a style tag the shape must have, azimuth deg, elevation deg, distance factor).
/// The first procedural shape (index 0, 1, ...) of the category with that tag is used.
const EXAMPLES: [(&str, &str, &str, f32, f32, f32); 5] = [
    ("chair", "chair", "back:vslats", 45.0, 27.5, 0.8),
    ("table", "table", "base:four-legs", 30.0, 28.0, 0.8),
    ("plane", "plane", "type:", 135.0, 26.0, 0.7),
    ("bench", "bench", "seat:slats", 60.0, 27.0, 0.8),
    ("mug", "mug", "handle:ring", 20.0, 29.0, 0.75),
];

const SEED: u64 = 2019;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/images"));
    std::fs::create_dir_all(&out)?;
    for (stem, category, tag, az, el, d) in EXAMPLES {
        let (index, g) = (0..200)
            .map(|i| (i, procedural_shape(category, i, SEED)))
            .find(|(_, g)| g.as_ref().is_ok_and(|g| g.style.iter().any(|s| s.starts_with(tag))))
            .ok_or_else(|| format!("no {category} with style {tag} in the first 200 shapes"))?;
        let g = g?;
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
