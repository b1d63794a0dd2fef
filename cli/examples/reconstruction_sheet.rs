//! Contact sheet of test reconstructions: one row per shape with the input view, the deform-only
//! baseline, the full TMNet mesh and the ground truth, each rendered from the input view's camera.
//!
//! ```sh
//! cargo run --release -p tmnet-lite-cli --example reconstruction_sheet -- \
//!     DATASET MODEL.tmw OUT.png [--split test] [--categories chair,table,bench,plane] [--per 3] [--size 128] \
//!     [--renders DIR] [--azimuth 45]
//! ```
//!
//! Shapes are the first view of `--per` test shapes per category, evenly spaced over the split
//! (deterministic). The ground truth is drawn as its point cloud (small octahedra), because the
//! dataset stores points, not meshes.
//!
//! `--renders DIR` adds a row per image file of DIR (PNG / JPEG, sorted; `p2mgen_*`, 24 views of
//! one car, skipped): renders of real meshes made by other renderers, framed exactly as the CLI
//! frames them (`tmnet_lite::framing`, the image's alpha or the border estimate). They have no
//! camera or ground truth here, so both meshes are drawn from `--azimuth` (degrees, elevation 25,
//! the dataset's distance and field of view) and the ground-truth column stays empty.

use std::path::PathBuf;

use tmnet_lite::{Engine, ImageView, ReconstructOptions, Weights};
use tmnet_lite_data::contact::resize;
use tmnet_lite_data::render::render_mesh;
use tmnet_lite_data::{Dataset, Material, RenderMesh, RenderOptions, RgbaImage, Split, TriMesh};

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned())
}

fn octahedra(points: &[[f32; 3]], r: f32) -> TriMesh {
    let mut m = TriMesh { vertices: Vec::with_capacity(points.len() * 6), faces: Vec::with_capacity(points.len() * 8) };
    for p in points {
        let b = m.vertices.len() as u32;
        for (ax, s) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)] {
            let mut v = *p;
            v[ax] += s * r;
            m.vertices.push(v);
        }
        // +x -x +y -y +z -z = 0..6
        for f in [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]] {
            m.faces.push([b + f[0], b + f[1], b + f[2]]);
        }
    }
    m
}

fn blit(sheet: &mut RgbaImage, img: &RgbaImage, ox: u32, oy: u32) {
    for y in 0..img.height {
        for x in 0..img.width {
            let s = img.pixel(x, y);
            let a = s[3] as u32;
            let i = ((oy + y) * sheet.width + ox + x) as usize * 4;
            for (dst, &src) in sheet.data[i..i + 3].iter_mut().zip(&s[..3]) {
                *dst = ((src as u32 * a + *dst as u32 * (255 - a)) / 255) as u8;
            }
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        eprintln!("usage: reconstruction_sheet DATASET MODEL.tmw OUT.png [--split test] [--categories a,b] [--per 3] [--size 128]");
        std::process::exit(2);
    }
    let (ds_path, model_path, out) = (PathBuf::from(&args[0]), PathBuf::from(&args[1]), PathBuf::from(&args[2]));
    let split = Split::parse(&arg(&args, "--split").unwrap_or_else(|| "test".into())).ok_or("bad --split")?;
    let cats: Vec<String> = arg(&args, "--categories").unwrap_or_else(|| "chair,table,bench,plane".into()).split(',').map(str::to_string).collect();
    let per: usize = arg(&args, "--per").map(|s| s.parse()).transpose()?.unwrap_or(3);
    let size: u32 = arg(&args, "--size").map(|s| s.parse()).transpose()?.unwrap_or(128);

    let renders: Vec<PathBuf> = match arg(&args, "--renders") {
        Some(d) => {
            let mut v: Vec<PathBuf> = std::fs::read_dir(&d)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                    let ext = p.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
                    matches!(ext.as_str(), "png" | "jpg" | "jpeg") && !name.starts_with("p2mgen_")
                })
                .collect();
            v.sort();
            v
        }
        None => Vec::new(),
    };
    let azimuth: f32 = arg(&args, "--azimuth").map(|s| s.parse()).transpose()?.unwrap_or(45.0);
    let ds = Dataset::open(&ds_path)?;
    let bytes = std::fs::read(&model_path)?;
    let engine = Engine::new(Weights::from_bytes(&bytes)?, Default::default())?;
    let stages = engine.config().stages;
    let mut rows = Vec::new();
    for c in &cats {
        let shapes: Vec<_> = ds.shapes(split).into_iter().filter(|s| &s.category == c).collect();
        let k = per.min(shapes.len());
        rows.extend((0..k).map(|i| shapes[i * shapes.len() / k]));
    }
    let gap = 2u32;
    let cols = 4u32;
    let n_rows = rows.len() + renders.len();
    let (w, h) = (cols * size + (cols + 1) * gap, n_rows as u32 * (size + gap) + gap);
    let mut sheet = RgbaImage::new(w, h);
    for px in sheet.data.chunks_mut(4) {
        px.copy_from_slice(&[40, 40, 40, 255]);
    }
    let ro = RenderOptions::new(size);
    let mat = |rgb: [f32; 3]| Material { color: rgb, ..Material::default() };
    for (r, s) in rows.iter().enumerate() {
        let view = ds.load_view(s, 0)?;
        let cam = ds.camera(s, 0);
        let iv = ImageView::rgba(&view.data, view.width as usize, view.height as usize);
        let z = engine.encode_image(&iv)?;
        let base = engine.reconstruct_latent(&z, &ReconstructOptions { stages: Some(1), prune: false, ..Default::default() })?;
        let full = engine.reconstruct_latent(&z, &ReconstructOptions { stages: Some(stages), ..Default::default() })?;
        let gt = ds.load_points(s)?;
        let tm = |m: &tmnet_lite::Mesh| TriMesh { vertices: m.positions.clone(), faces: m.faces.clone() };
        let gt_pts: Vec<[f32; 3]> = gt.points.iter().step_by(2).copied().collect();
        let tiles = [
            resize(&view, size),
            render_mesh(&RenderMesh::single(&tm(&base.mesh), &mat([0.55, 0.65, 0.85])), &cam, &ro),
            render_mesh(&RenderMesh::single(&tm(&full.mesh), &mat([0.85, 0.65, 0.45])), &cam, &ro),
            render_mesh(&RenderMesh::single(&octahedra(&gt_pts, 0.006), &mat([0.6, 0.8, 0.6])), &cam, &ro),
        ];
        let oy = gap + r as u32 * (size + gap);
        for (c, t) in tiles.iter().enumerate() {
            blit(&mut sheet, t, gap + c as u32 * (size + gap), oy);
        }
        eprintln!("{} {}: baseline {} faces, TMNet {} faces", s.category, s.id, base.mesh.faces.len(), full.mesh.faces.len());
    }
    if !renders.is_empty() {
        let c0 = rows.first().map(|s| ds.camera(s, 0)).ok_or("the split has no shape of these categories (the renders take its camera)")?;
        let cam = tmnet_lite_data::Camera::new(azimuth, 25.0, c0.distance, c0.fov);
        let fo = tmnet_lite::framing::FramingOptions::for_model(engine.config());
        for (k, p) in renders.iter().enumerate() {
            let img = image::open(p)?.into_rgba8();
            let (iw, ih) = img.dimensions();
            let framed = tmnet_lite::framing::frame(&ImageView::rgba(img.as_raw(), iw as usize, ih as usize), None, &fo)?;
            let z = engine.encode_image(&framed.view())?;
            let base = engine.reconstruct_latent(&z, &ReconstructOptions { stages: Some(1), prune: false, ..Default::default() })?;
            let full = engine.reconstruct_latent(&z, &ReconstructOptions { stages: Some(stages), ..Default::default() })?;
            let tm = |m: &tmnet_lite::Mesh| TriMesh { vertices: m.positions.clone(), faces: m.faces.clone() };
            let n = framed.size;
            let input = RgbaImage { width: n, height: n, data: framed.rgb.chunks(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect() };
            let tiles = [
                resize(&input, size),
                render_mesh(&RenderMesh::single(&tm(&base.mesh), &mat([0.55, 0.65, 0.85])), &cam, &ro),
                render_mesh(&RenderMesh::single(&tm(&full.mesh), &mat([0.85, 0.65, 0.45])), &cam, &ro),
            ];
            let oy = gap + (rows.len() + k) as u32 * (size + gap);
            for (c, t) in tiles.iter().enumerate() {
                blit(&mut sheet, t, gap + c as u32 * (size + gap), oy);
            }
            eprintln!("{} ({}): baseline {} faces, TMNet {} faces", p.display(), framed.mask_source.as_str(), base.mesh.faces.len(), full.mesh.faces.len());
        }
    }
    let tmp = out.with_extension("png.partial");
    sheet.save_png(&tmp)?;
    std::fs::rename(&tmp, &out)?;
    eprintln!("wrote {} ({n_rows} rows: input | baseline (deform only) | TMNet | ground truth; {} rows of renders without ground truth)", out.display(), renders.len());
    Ok(())
}
