//! The on-disk dataset (format `tmnet-lite-dataset`, version 1): builder and reader.
//!
//! ```text
//! DIR/manifest.json                 format, version, build parameters, categories, every shape
//! DIR/splits/{train,val,test}.txt   shape ids, one per line (same information as the manifest)
//! DIR/shapes/<id>/points.bin        GT: N x 6 little-endian f32 (x y z nx ny nz), N = 10 000
//! DIR/shapes/<id>/view_00.png ...   V views, RGBA8 PNG, size x size
//! DIR/shapes/<id>/meta.json         cameras (with world->camera matrices), materials, lights,
//!                                   framing per view, normalization, style, genus, stats
//! DIR/shapes/<id>/mesh.obj          procedural shapes only: the normalized union-of-parts mesh
//! ```
//! See `docs/dataset.md` for the full description.

use crate::camera::{Camera, R2N2_DISTANCE_SCALE, R2N2_FOV_DEG};
use crate::mesh::{Normalization, TriMesh};
use crate::parts::PartsShape;
use crate::procedural::{self, random_material};
use crate::real::{self, PrepareStats, RealMeshInfo};
use crate::render::{
    render_mesh, FramingStats, Lighting, Material, RenderMesh, RenderOptions, RgbaImage,
};
use crate::rng::{hash64, mix64, Rng};
use crate::sample::{sample_surface, PointCloud};
use crate::topology::{self, OrientStats, GENUS_RES};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Format name written to `manifest.json`.
pub const FORMAT_NAME: &str = "tmnet-lite-dataset";
/// Format version written to `manifest.json`; readers reject other versions.
pub const FORMAT_VERSION: u32 = 1;
/// GT points per shape.
pub const DEFAULT_POINTS: usize = 10_000;
/// Surface samples for the real-mesh genus estimate / normal orientation grid.
pub const GENUS_SAMPLES: usize = 300_000;

/// Dataset split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// 80 %.
    Train,
    /// 10 %.
    Val,
    /// 10 %.
    Test,
}

impl Split {
    /// All splits.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// The split of a shape id: `hash64("split:" + id) % 100` -> 0..80 train, 80..90 val,
    /// 90..100 test. Depends only on the id (not on seed, size or order).
    pub fn of_id(id: &str) -> Split {
        let h = hash64(format!("split:{id}").as_bytes()) % 100;
        if h < 80 {
            Split::Train
        } else if h < 90 {
            Split::Val
        } else {
            Split::Test
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    /// Parse a lower-case name.
    pub fn parse(s: &str) -> Option<Split> {
        match s {
            "train" => Some(Split::Train),
            "val" => Some(Split::Val),
            "test" => Some(Split::Test),
            _ => None,
        }
    }
}

/// Camera parameters of one view (the matrix is derived, see [`Camera::new`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewParams {
    /// Degrees.
    pub azimuth: f32,
    /// Degrees.
    pub elevation: f32,
    /// Object units.
    pub distance: f32,
    /// Full field of view, degrees.
    pub fov: f32,
}

impl ViewParams {
    /// The camera.
    pub fn camera(&self) -> Camera {
        Camera::new(self.azimuth, self.elevation, self.distance, self.fov)
    }
}

/// One shape in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeEntry {
    /// Unique id; also the folder name under `shapes/`.
    pub id: String,
    /// Category (`plane`, `bench`, `chair`, `table`, `firearm`, `mug`, `lamp`, or an extra one).
    pub category: String,
    /// `procedural`, `shapenet`, `parts-chairs`, `pix3d`.
    pub source: String,
    /// Category outside the seven main ones.
    pub extra: bool,
    /// Split.
    pub split: Split,
    /// Number of views.
    pub n_views: usize,
    /// Number of GT points.
    pub n_points: usize,
    /// Voxel genus estimate (tunnels at 64^3).
    pub genus: i64,
    /// For real meshes: path relative to the real-mesh root.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_path: Option<String>,
    /// Procedural style tags.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub style: Vec<String>,
    /// Camera of every view.
    pub views: Vec<ViewParams>,
}

impl ShapeEntry {
    /// True for real (non-procedural) shapes.
    pub fn is_real(&self) -> bool {
        self.source != "procedural"
    }
}

/// Build parameters (also recorded in the manifest).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BuildParams {
    /// Master seed.
    pub seed: u64,
    /// Procedural shapes per category.
    pub procedural_per_category: usize,
    /// Procedural categories to generate (and real categories to keep, when `filter_real`).
    pub categories: Vec<String>,
    /// Also restrict real meshes to `categories`.
    pub filter_real: bool,
    /// Views per shape.
    pub views: usize,
    /// Image side in pixels.
    pub size: u32,
    /// Supersampling factor per axis.
    pub supersample: u32,
    /// Elevation range, degrees.
    pub elevation: (f32, f32),
    /// Distance range (object units, bbox diagonal 1).
    pub distance: (f32, f32),
    /// Full field of view, degrees.
    pub fov: f32,
    /// GT points per shape.
    pub points: usize,
    /// Folder with real meshes (`None`: procedural only).
    pub real_meshes: Option<PathBuf>,
    /// Use at most this many real meshes (`None`: all), taken evenly from the sorted list.
    pub max_real: Option<usize>,
    /// Write `mesh.obj` for procedural shapes.
    pub write_meshes: bool,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            seed: 0,
            procedural_per_category: 10,
            categories: procedural::CATEGORIES
                .iter()
                .map(|s| s.to_string())
                .collect(),
            filter_real: false,
            views: 8,
            size: 137,
            supersample: 3,
            elevation: (25.0, 30.0),
            distance: (0.65 * R2N2_DISTANCE_SCALE, 0.95 * R2N2_DISTANCE_SCALE),
            fov: R2N2_FOV_DEG,
            points: DEFAULT_POINTS,
            real_meshes: None,
            max_real: None,
            write_meshes: true,
        }
    }
}

/// Per-category summary in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CategoryInfo {
    /// Name.
    pub name: String,
    /// Not one of the seven main categories.
    pub extra: bool,
    /// Procedural shapes.
    pub procedural: usize,
    /// Real shapes.
    pub real: usize,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT_NAME`].
    pub format: String,
    /// Always [`FORMAT_VERSION`] for this reader.
    pub version: u32,
    /// Generator (crate name and version).
    pub generator: String,
    /// Conventions, in words (axis, normalization, points layout).
    pub conventions: Conventions,
    /// How the dataset was built.
    pub params: BuildParams,
    /// Categories (main ones first, in the fixed order, then extras alphabetically).
    pub categories: Vec<CategoryInfo>,
    /// All shapes: procedural (by category, then index), then real (by relative path).
    pub shapes: Vec<ShapeEntry>,
}

/// Documented conventions stored in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Conventions {
    /// Axis convention.
    pub axes: String,
    /// Normalization.
    pub normalization: String,
    /// Layout of `points.bin`.
    pub points: String,
    /// Views.
    pub views: String,
    /// Camera model.
    pub camera: String,
}

impl Conventions {
    fn v1() -> Self {
        Conventions {
            axes: "+Y up; object front towards -Z (chair back and aeroplane tail at +Z, rifle muzzle at -Z, mug handle at +X)".into(),
            normalization: "bounding box of the referenced vertices centred at the origin, bounding-box diagonal scaled to 1 (all coordinates within +-0.5)".into(),
            points: "shapes/<id>/points.bin: n_points x 6 little-endian f32 rows (x, y, z, nx, ny, nz); unit normals".into(),
            views: "shapes/<id>/view_<vv>.png: RGBA8, straight alpha, RGB = 0 where alpha = 0".into(),
            camera: "R2N2/Pixel2Mesh: centre d*(cos e cos a, sin e, cos e sin a), looking at the origin, +Y up; OpenGL camera frame (looks along -z); pinhole with full fov (horizontal = vertical); world_to_camera in meta.json".into(),
        }
    }
}

/// Per-view record in `meta.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewMeta {
    /// Camera (including matrix).
    pub camera: Camera,
    /// Lights used.
    pub lighting: Lighting,
    /// Silhouette statistics.
    pub framing: FramingStats,
}

/// `meta.json` of one shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapeMeta {
    /// Id.
    pub id: String,
    /// Category.
    pub category: String,
    /// Source.
    pub source: String,
    /// Normalization applied to the source (generator units for procedural shapes).
    pub normalization: Normalization,
    /// Materials (procedural: per part slot; real: one).
    pub materials: Vec<Material>,
    /// Views.
    pub views: Vec<ViewMeta>,
    /// Genus estimate.
    pub genus: i64,
    /// Style tags (procedural).
    pub style: Vec<String>,
    /// Number of convex parts (procedural).
    pub parts: usize,
    /// Triangles rendered.
    pub triangles: usize,
    /// Real meshes: preparation statistics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prepare: Option<PrepareStats>,
    /// Real meshes: normal orientation statistics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<OrientStats>,
}

/// What a build did.
#[derive(Clone, Debug)]
pub struct BuildSummary {
    /// Shapes written.
    pub shapes: usize,
    /// Views written.
    pub views: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Time spent rendering+encoding views (summed over threads, wall clock), seconds.
    pub render_seconds: f64,
    /// CPU time of the process during the build (user + system), seconds, where the platform
    /// reports it (Linux `/proc/self/stat`).
    pub cpu_seconds: Option<f64>,
}

/// CPU time (user + system) of this process so far, seconds (Linux only).
pub fn process_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // fields after the parenthesised command name
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0) // USER_HZ is 100 on Linux
}

#[derive(Clone, Debug)]
enum Job {
    Procedural { category: String, index: usize },
    Real(RealMeshInfo),
}

impl Job {
    fn id(&self) -> String {
        match self {
            Job::Procedural { category, index } => format!("proc-{category}-{index:05}"),
            Job::Real(r) => r.id.clone(),
        }
    }
}

/// Geometry of one shape ready for GT and rendering.
struct Prepared {
    mesh: TriMesh,
    face_materials: Vec<u16>,
    materials: Vec<Material>,
    points: PointCloud,
    genus: i64,
    normalization: Normalization,
    style: Vec<String>,
    parts: usize,
    prepare: Option<PrepareStats>,
    orientation: Option<OrientStats>,
}

/// Build the procedural shape `index` of `category` for master seed `seed` (as the builder
/// does): returns the normalized parts and style tags.
pub fn procedural_shape(category: &str, index: usize, seed: u64) -> Result<procedural::Generated> {
    let id = format!("proc-{category}-{index:05}");
    procedural::generate(category, mix64(seed ^ hash64(id.as_bytes())))
}

fn prepare_job(job: &Job, p: &BuildParams) -> Result<Prepared> {
    let id = job.id();
    let sseed = mix64(p.seed ^ hash64(id.as_bytes()));
    match job {
        Job::Procedural { category, index } => {
            let g = procedural_shape(category, *index, p.seed)?;
            let shape: &PartsShape = &g.shape;
            let (mesh, face_materials, _) = shape.mesh();
            let (points, _) = shape.sample_outer(p.points, mix64(sseed ^ 0x5A11))?;
            let genus = shape.occupancy(GENUS_RES).genus();
            Ok(Prepared {
                mesh,
                face_materials,
                materials: shape.materials.clone(),
                points,
                genus,
                normalization: shape.normalization,
                style: g.style.clone(),
                parts: shape.parts.len(),
                prepare: None,
                orientation: None,
            })
        }
        Job::Real(info) => {
            let (mesh, normalization, stats) = real::prepare(info)?;
            let mut points = sample_surface(&mesh, p.points, mix64(sseed ^ 0x5A11));
            let (genus, grid) =
                topology::mesh_genus(&mesh, GENUS_RES, GENUS_SAMPLES, mix64(sseed ^ 0x6E05));
            let orientation = topology::orient_normals(&mut points, &grid);
            let mut r = Rng::derive(sseed, "material");
            let materials = vec![random_material(&mut r)];
            let face_materials = vec![0u16; mesh.faces.len()];
            Ok(Prepared {
                mesh,
                face_materials,
                materials,
                points,
                genus,
                normalization,
                style: Vec::new(),
                parts: 0,
                prepare: Some(stats),
                orientation: Some(orientation),
            })
        }
    }
}

/// Random per-view lighting around the defaults (the dataset's; the segmentation benchmark lights
/// its composites the same way).
pub fn jitter_lighting(r: &mut Rng) -> Lighting {
    let base = Lighting::default();
    let kd = [
        base.key_dir[0] + r.range(-0.35, 0.35),
        base.key_dir[1] + r.range(-0.25, 0.25),
        base.key_dir[2],
    ];
    Lighting {
        ambient: r.range(0.3, 0.46),
        key: r.range(0.6, 0.82),
        key_dir: kd,
        fill: r.range(0.1, 0.3),
        fill_dir: [-kd[0] * 0.8 + r.range(-0.2, 0.2), r.range(-0.3, 0.2), 0.8],
    }
}

fn build_one(
    job: &Job,
    p: &BuildParams,
    out: &Path,
    render_ns: &AtomicUsize,
) -> Result<ShapeEntry> {
    let id = job.id();
    let prep = prepare_job(job, p).map_err(|e| Error::new(format!("{id}: {}", e.0)))?;
    let dir = out.join("shapes").join(&id);
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join("points.bin"), prep.points.to_le_bytes())?;
    if p.write_meshes && matches!(job, Job::Procedural { .. }) {
        prep.mesh.save_obj(&dir.join("mesh.obj"))?;
    }
    let t0 = std::time::Instant::now();
    let rmesh = RenderMesh::new(&prep.mesh, &prep.face_materials, &prep.materials);
    let sseed = mix64(p.seed ^ hash64(id.as_bytes()));
    let mut vr = Rng::derive(sseed, "views");
    let mut views = Vec::with_capacity(p.views);
    let mut metas = Vec::with_capacity(p.views);
    for v in 0..p.views {
        let vp = ViewParams {
            azimuth: vr.range(0.0, 360.0),
            elevation: vr.range(p.elevation.0, p.elevation.1.max(p.elevation.0)),
            distance: vr.range(p.distance.0, p.distance.1.max(p.distance.0)),
            fov: p.fov,
        };
        let lighting = jitter_lighting(&mut vr);
        let cam = vp.camera();
        let opt = RenderOptions {
            size: p.size,
            supersample: p.supersample,
            lighting,
        };
        let img = render_mesh(&rmesh, &cam, &opt);
        std::fs::write(dir.join(format!("view_{v:02}.png")), img.to_png()?)?;
        metas.push(ViewMeta {
            camera: cam,
            lighting,
            framing: img.framing(),
        });
        views.push(vp);
    }
    render_ns.fetch_add(t0.elapsed().as_nanos() as usize, Ordering::Relaxed);
    let (category, source, extra, source_path) = match job {
        Job::Procedural { category, .. } => {
            (category.clone(), "procedural".to_string(), false, None)
        }
        Job::Real(r) => (
            r.category.clone(),
            r.source.clone(),
            r.extra,
            Some(r.rel.clone()),
        ),
    };
    let meta = ShapeMeta {
        id: id.clone(),
        category: category.clone(),
        source: source.clone(),
        normalization: prep.normalization,
        materials: prep.materials.clone(),
        views: metas,
        genus: prep.genus,
        style: prep.style.clone(),
        parts: prep.parts,
        triangles: rmesh.num_faces(),
        prepare: prep.prepare,
        orientation: prep.orientation,
    };
    std::fs::write(
        dir.join("meta.json"),
        serde_json::to_vec_pretty(&meta).map_err(|e| Error::new(e.to_string()))?,
    )?;
    Ok(ShapeEntry {
        split: Split::of_id(&id),
        id,
        category,
        source,
        extra,
        n_views: p.views,
        n_points: prep.points.len(),
        genus: prep.genus,
        source_path,
        style: prep.style,
        views,
    })
}

/// Jobs for a build, in manifest order.
fn jobs(p: &BuildParams) -> Result<Vec<Job>> {
    let mut jobs = Vec::new();
    for c in procedural::CATEGORIES {
        if !p.categories.iter().any(|x| x == c) {
            continue;
        }
        for index in 0..p.procedural_per_category {
            jobs.push(Job::Procedural {
                category: c.to_string(),
                index,
            });
        }
    }
    for c in &p.categories {
        if !procedural::CATEGORIES.contains(&c.as_str()) && !p.filter_real {
            return Err(Error::new(format!("unknown procedural category {c:?}")));
        }
    }
    if let Some(root) = &p.real_meshes {
        let mut all = real::discover(root)?;
        if p.filter_real {
            all.retain(|r| p.categories.contains(&r.category));
        }
        if let Some(m) = p.max_real {
            if m < all.len() {
                let n = all.len();
                all = (0..m).map(|k| all[k * n / m].clone()).collect();
            }
        }
        jobs.extend(all.into_iter().map(Job::Real));
    }
    Ok(jobs)
}

/// Build a dataset into `out` (which must not exist or be empty, unless `overwrite`).
pub fn build(p: &BuildParams, out: &Path, overwrite: bool, progress: bool) -> Result<BuildSummary> {
    let t0 = std::time::Instant::now();
    let cpu0 = process_cpu_seconds();
    if out.exists() {
        let nonempty = std::fs::read_dir(out)?.next().is_some();
        if nonempty {
            if !overwrite {
                return Err(Error::new(format!(
                    "{} exists and is not empty (use --overwrite)",
                    out.display()
                )));
            }
            for sub in ["shapes", "splits"] {
                let d = out.join(sub);
                if d.exists() {
                    std::fs::remove_dir_all(&d)?;
                }
            }
            let m = out.join("manifest.json");
            if m.exists() {
                std::fs::remove_file(m)?;
            }
        }
    }
    std::fs::create_dir_all(out.join("shapes"))?;
    let jobs = jobs(p)?;
    let bar = if progress {
        let b = indicatif::ProgressBar::new(jobs.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} shapes ({per_sec}, eta {eta}) {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let render_ns = AtomicUsize::new(0);
    let run = |job: &Job| -> Result<ShapeEntry> {
        let r = build_one(job, p, out, &render_ns);
        bar.inc(1);
        r
    };
    #[cfg(feature = "parallel")]
    let results: Vec<Result<ShapeEntry>> = {
        use rayon::prelude::*;
        jobs.par_iter().map(run).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let results: Vec<Result<ShapeEntry>> = jobs.iter().map(run).collect();
    bar.finish_and_clear();
    let mut shapes = Vec::with_capacity(results.len());
    for r in results {
        shapes.push(r?);
    }
    let manifest = make_manifest(p, shapes);
    write_manifest(out, &manifest)?;
    let views = manifest.shapes.iter().map(|s| s.n_views).sum();
    Ok(BuildSummary {
        shapes: manifest.shapes.len(),
        views,
        seconds: t0.elapsed().as_secs_f64(),
        render_seconds: render_ns.load(Ordering::Relaxed) as f64 * 1e-9,
        cpu_seconds: match (cpu0, process_cpu_seconds()) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        },
    })
}

fn make_manifest(p: &BuildParams, shapes: Vec<ShapeEntry>) -> Manifest {
    let mut cats: Vec<CategoryInfo> = Vec::new();
    for c in procedural::CATEGORIES {
        cats.push(CategoryInfo {
            name: c.to_string(),
            extra: false,
            procedural: 0,
            real: 0,
        });
    }
    let mut extras: Vec<String> = shapes
        .iter()
        .filter(|s| s.extra)
        .map(|s| s.category.clone())
        .collect();
    extras.sort();
    extras.dedup();
    for e in extras {
        cats.push(CategoryInfo {
            name: e,
            extra: true,
            procedural: 0,
            real: 0,
        });
    }
    for s in &shapes {
        if let Some(ci) = cats.iter_mut().find(|c| c.name == s.category) {
            if s.is_real() {
                ci.real += 1;
            } else {
                ci.procedural += 1;
            }
        }
    }
    cats.retain(|c| c.procedural + c.real > 0);
    Manifest {
        format: FORMAT_NAME.into(),
        version: FORMAT_VERSION,
        generator: format!("{} {}", env!("CARGO_PKG_NAME"), env!("CARGO_PKG_VERSION")),
        conventions: Conventions::v1(),
        params: p.clone(),
        categories: cats,
        shapes,
    }
}

fn write_manifest(out: &Path, m: &Manifest) -> Result<()> {
    let mut text = serde_json::to_string_pretty(m).map_err(|e| Error::new(e.to_string()))?;
    text.push('\n');
    std::fs::write(out.join("manifest.json"), text)?;
    std::fs::create_dir_all(out.join("splits"))?;
    for s in Split::ALL {
        let mut t = String::new();
        for e in m.shapes.iter().filter(|e| e.split == s) {
            t.push_str(&e.id);
            t.push('\n');
        }
        std::fs::write(out.join("splits").join(format!("{}.txt", s.name())), t)?;
    }
    Ok(())
}

/// A dataset opened for reading.
#[derive(Clone, Debug)]
pub struct Dataset {
    root: PathBuf,
    manifest: Manifest,
}

impl Dataset {
    /// Open `root/manifest.json` (checks format name and version).
    pub fn open(root: &Path) -> Result<Dataset> {
        let path = root.join("manifest.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
        let manifest: Manifest = serde_json::from_str(&text)
            .map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
        if manifest.format != FORMAT_NAME {
            return Err(Error::new(format!(
                "{}: not a {FORMAT_NAME} manifest",
                path.display()
            )));
        }
        if manifest.version != FORMAT_VERSION {
            return Err(Error::new(format!(
                "{}: format version {} (this reader supports {FORMAT_VERSION})",
                path.display(),
                manifest.version
            )));
        }
        Ok(Dataset {
            root: root.to_path_buf(),
            manifest,
        })
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Shapes of one split, in manifest order.
    pub fn shapes(&self, split: Split) -> Vec<&ShapeEntry> {
        self.manifest
            .shapes
            .iter()
            .filter(|s| s.split == split)
            .collect()
    }

    /// Every shape.
    pub fn all_shapes(&self) -> &[ShapeEntry] {
        &self.manifest.shapes
    }

    /// Look a shape up by id.
    pub fn shape(&self, id: &str) -> Option<&ShapeEntry> {
        self.manifest.shapes.iter().find(|s| s.id == id)
    }

    /// Folder of a shape.
    pub fn shape_dir(&self, e: &ShapeEntry) -> PathBuf {
        self.root.join("shapes").join(&e.id)
    }

    /// GT points and normals.
    pub fn load_points(&self, e: &ShapeEntry) -> Result<PointCloud> {
        let p = self.shape_dir(e).join("points.bin");
        let bytes =
            std::fs::read(&p).map_err(|err| Error::new(format!("{}: {err}", p.display())))?;
        let pc = PointCloud::from_le_bytes(&bytes).ok_or_else(|| {
            Error::new(format!(
                "{}: size {} is not a multiple of 24",
                p.display(),
                bytes.len()
            ))
        })?;
        if pc.len() != e.n_points {
            return Err(Error::new(format!(
                "{}: {} points, manifest says {}",
                p.display(),
                pc.len(),
                e.n_points
            )));
        }
        Ok(pc)
    }

    /// View `view` as RGBA8.
    pub fn load_view(&self, e: &ShapeEntry, view: usize) -> Result<RgbaImage> {
        if view >= e.n_views {
            return Err(Error::new(format!(
                "{}: view {view} out of range ({} views)",
                e.id, e.n_views
            )));
        }
        RgbaImage::load_png(&self.shape_dir(e).join(format!("view_{view:02}.png")))
    }

    /// Camera of view `view` (panics if out of range).
    pub fn camera(&self, e: &ShapeEntry, view: usize) -> Camera {
        e.views[view].camera()
    }

    /// The full per-shape metadata.
    pub fn load_meta(&self, e: &ShapeEntry) -> Result<ShapeMeta> {
        let p = self.shape_dir(e).join("meta.json");
        let text = std::fs::read_to_string(&p)
            .map_err(|err| Error::new(format!("{}: {err}", p.display())))?;
        serde_json::from_str(&text).map_err(|err| Error::new(format!("{}: {err}", p.display())))
    }
}
