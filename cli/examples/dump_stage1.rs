//! Dump what a model's stage-1 error estimator has to learn, for estimator experiments outside the
//! trainer (`train/research/estimator_probe.py`): for every shape view of a dataset split, the
//! latent `z`, the stage-1 vertices `V1` (the template deformed by `deform1`) and the shape's
//! ground-truth points, as raw little-endian f32 in `OUT`, with an index `OUT.json`, the template
//! faces `OUT.faces` (u32) and vertices `OUT.template` (f32).
//!
//! ```sh
//! cargo run --release -p tmnet-lite-cli --example dump_stage1 -- \
//!     ~/.cache/tmnet-lite/datasets/v1 MODEL.tmw train 2 OUT.bin plane,bench,chair,table
//! ```
//! Images go to the engine as the dataset stores them (RGBA renders, the core's preprocessing).

use std::io::Write;

use tmnet_lite::{Engine, EngineOptions, ImageView, ReconstructOptions, Weights};
use tmnet_lite_data::dataset::{Dataset, Split};

fn le(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() != 7 {
        return Err("usage: dump_stage1 DATASET MODEL.tmw SPLIT VIEWS OUT.bin CATEGORIES".into());
    }
    let (ds, model, split, views, out, cats) = (&a[1], &a[2], &a[3], a[4].parse::<usize>()?, &a[5], &a[6]);
    let cats: Vec<&str> = cats.split(',').collect();
    let ds = Dataset::open(std::path::Path::new(ds))?;
    let bytes = std::fs::read(model)?;
    let engine = Engine::new(Weights::from_bytes(&bytes)?, EngineOptions::default())?;
    let split = Split::parse(split).ok_or("split: train, val or test")?;
    let (v0, faces) = engine.template();
    std::fs::write(format!("{out}.template"), le(v0.as_flattened()))?;
    std::fs::write(format!("{out}.faces"), faces.as_flattened().iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>())?;
    let mut f = std::io::BufWriter::new(std::fs::File::create(out)?);
    let mut index = Vec::new();
    let opts = ReconstructOptions { stages: Some(1), prune: false, ..Default::default() };
    for s in ds.shapes(split).into_iter().filter(|s| cats.contains(&s.category.as_str())) {
        let pc = ds.load_points(s)?;
        for v in 0..views.min(s.n_views) {
            let img = ds.load_view(s, v)?;
            let z = engine.encode_image(&ImageView::rgba(&img.data, img.width as usize, img.height as usize))?;
            let r = engine.reconstruct_latent(&z, &opts)?;
            f.write_all(&le(&z))?;
            f.write_all(&le(r.template_positions.as_flattened()))?;
            f.write_all(&le(pc.points.as_flattened()))?;
            index.push(format!(
                "{{\"category\":\"{}\",\"id\":\"{}\",\"view\":{v},\"z\":{},\"v\":{},\"gt\":{}}}",
                s.category,
                s.id,
                z.len(),
                r.template_positions.len(),
                pc.points.len()
            ));
        }
    }
    f.flush()?;
    std::fs::write(format!("{out}.json"), format!("[{}]", index.join(",\n")))?;
    eprintln!("{} items -> {out}", index.len());
    Ok(())
}
