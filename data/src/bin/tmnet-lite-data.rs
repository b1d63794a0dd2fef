//! `tmnet-lite-data`: build, inspect and render tmnet-lite datasets.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use tmnet_lite_data::camera::{Camera, R2N2_FOV_DEG};
use tmnet_lite_data::dataset::{self, BuildParams, Dataset};
use tmnet_lite_data::mesh::{rotation_y, TriMesh};
use tmnet_lite_data::render::{render_mesh, Material, RenderMesh, RenderOptions};
use tmnet_lite_data::{contact, procedural, real, report, Result};

#[derive(Parser)]
#[command(
    name = "tmnet-lite-data",
    version,
    about = "Procedural + real-mesh datasets with R2N2-style renders for tmnet-lite"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

fn parse_range(s: &str) -> std::result::Result<(f32, f32), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("expected A..B, got {s:?}"))?;
    let a: f32 = a.trim().parse().map_err(|_| format!("bad number {a:?}"))?;
    let b: f32 = b.trim().parse().map_err(|_| format!("bad number {b:?}"))?;
    if b < a {
        return Err(format!("empty range {s:?}"));
    }
    Ok((a, b))
}

#[derive(Subcommand)]
enum Cmd {
    /// Build a dataset.
    Build {
        /// Output folder (must be empty or absent unless --overwrite).
        #[arg(long)]
        out: PathBuf,
        /// Master seed (same seed and options -> byte-identical dataset).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Procedural shapes per category.
        #[arg(long, default_value_t = 10)]
        procedural_per_category: usize,
        /// Views per shape.
        #[arg(long, default_value_t = 8)]
        views: usize,
        /// Image side in pixels.
        #[arg(long, default_value_t = 137)]
        size: u32,
        /// Elevation range in degrees (R2N2: 25..30).
        #[arg(long, default_value = "25..30", value_parser = parse_range)]
        elevation: (f32, f32),
        /// Camera distance range (object units; default = 1.75 x 0.65..0.95, R2N2).
        #[arg(long, value_parser = parse_range)]
        distance: Option<(f32, f32)>,
        /// Full field of view in degrees (default: 48.27, the geometry of the R2N2 renders).
        #[arg(long, default_value_t = R2N2_FOV_DEG)]
        fov: f32,
        /// Supersampling factor per axis (antialiasing).
        #[arg(long, default_value_t = 3)]
        supersample: u32,
        /// GT points per shape.
        #[arg(long, default_value_t = 10_000)]
        points: usize,
        /// Folder with real meshes (e.g. ../shared/data/meshes).
        #[arg(long)]
        real_meshes: Option<PathBuf>,
        /// Use at most N real meshes (evenly spaced in path order).
        #[arg(long)]
        max_real: Option<usize>,
        /// Comma-separated categories (procedural ones; real meshes are filtered too when given).
        #[arg(long, value_delimiter = ',')]
        categories: Option<Vec<String>>,
        /// Do not write mesh.obj for procedural shapes.
        #[arg(long)]
        no_meshes: bool,
        /// Replace an existing dataset in --out.
        #[arg(long)]
        overwrite: bool,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Per-category report (Markdown): counts, splits, genus > 0 fractions.
    Report {
        /// Dataset folder.
        dir: PathBuf,
        /// Also write the report to this file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Contact sheet(s): one PNG per category into a folder, or one category into a file.
    ContactSheet {
        /// Dataset folder.
        dir: PathBuf,
        /// Output PNG (with --category) or folder (one <category>.png each).
        #[arg(long)]
        out: PathBuf,
        /// Only this category.
        #[arg(long)]
        category: Option<String>,
        /// Columns.
        #[arg(long, default_value_t = 8)]
        cols: u32,
        /// Rows.
        #[arg(long, default_value_t = 4)]
        rows: u32,
        /// Thumbnail side in pixels (default: the dataset's image size).
        #[arg(long)]
        thumb: Option<u32>,
    },
    /// Render an OBJ (normalized with the dataset convention) to a PNG.
    Render {
        /// Mesh file.
        mesh: PathBuf,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// Image side.
        #[arg(long, default_value_t = 137)]
        size: u32,
        /// Azimuth, degrees.
        #[arg(long, default_value_t = 45.0)]
        azimuth: f32,
        /// Elevation, degrees.
        #[arg(long, default_value_t = 27.5)]
        elevation: f32,
        /// Distance (object units, bbox diagonal 1).
        #[arg(long, default_value_t = 1.4)]
        distance: f32,
        /// Full field of view, degrees.
        #[arg(long, default_value_t = R2N2_FOV_DEG)]
        fov: f32,
        /// Albedo as r,g,b in 0..1.
        #[arg(long, value_delimiter = ',', default_value = "0.75,0.75,0.75")]
        color: Vec<f32>,
        /// Rotate about +Y (degrees) before normalizing (e.g. 90 for parts-chairs).
        #[arg(long, default_value_t = 0.0)]
        rotate_y: f32,
        /// Do not normalize (render the raw coordinates).
        #[arg(long)]
        raw: bool,
        /// Supersampling factor.
        #[arg(long, default_value_t = 3)]
        supersample: u32,
    },
    /// Write one procedural shape as OBJ (normalized), e.g. for inspection.
    Generate {
        /// Category.
        category: String,
        /// Shape index.
        #[arg(long, default_value_t = 0)]
        index: usize,
        /// Master seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output OBJ.
        #[arg(long)]
        out: PathBuf,
    },
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Build {
            out,
            seed,
            procedural_per_category,
            views,
            size,
            elevation,
            distance,
            fov,
            supersample,
            points,
            real_meshes,
            max_real,
            categories,
            no_meshes,
            overwrite,
            threads,
            quiet,
        } => {
            if let Some(t) = threads {
                #[cfg(feature = "parallel")]
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build_global()
                    .map_err(|e| tmnet_lite_data::Error::new(e.to_string()))?;
                #[cfg(not(feature = "parallel"))]
                let _ = t;
            }
            let mut p = BuildParams {
                seed,
                procedural_per_category,
                views,
                size,
                supersample,
                elevation,
                fov,
                points,
                real_meshes,
                max_real,
                write_meshes: !no_meshes,
                ..BuildParams::default()
            };
            if let Some(d) = distance {
                p.distance = d;
            }
            if let Some(c) = categories {
                p.categories = c;
                p.filter_real = true;
            }
            let s = dataset::build(&p, &out, overwrite, !quiet)?;
            println!(
                "built {} shapes, {} views in {:.1} s ({:.1} views/s wall; rendering+PNG {:.1} ms/view per thread)",
                s.shapes,
                s.views,
                s.seconds,
                s.views as f64 / s.seconds,
                if s.views > 0 { s.render_seconds * 1e3 / s.views as f64 } else { 0.0 }
            );
            if let Some(cpu) = s.cpu_seconds {
                println!(
                    "CPU {:.1} s = {:.1} ms CPU per view including everything (GT, genus, rendering, PNG, I/O)",
                    cpu,
                    if s.views > 0 { cpu * 1e3 / s.views as f64 } else { 0.0 }
                );
            }
            println!("{}", out.display());
        }
        Cmd::Report { dir, out } => {
            let ds = Dataset::open(&dir)?;
            let md = report::markdown(&ds);
            print!("{md}");
            if let Some(o) = out {
                std::fs::write(o, &md)?;
            }
        }
        Cmd::ContactSheet {
            dir,
            out,
            category,
            cols,
            rows,
            thumb,
        } => {
            let ds = Dataset::open(&dir)?;
            let thumb = thumb.unwrap_or(ds.manifest().params.size);
            match category {
                Some(c) => {
                    contact::contact_sheet(&ds, &c, cols, rows, thumb)?.save_png(&out)?;
                    println!("{}", out.display());
                }
                None => {
                    std::fs::create_dir_all(&out)?;
                    for c in ds.manifest().categories.clone() {
                        let p = out.join(format!("{}.png", c.name));
                        contact::contact_sheet(&ds, &c.name, cols, rows, thumb)?.save_png(&p)?;
                        println!("{}", p.display());
                    }
                }
            }
        }
        Cmd::Render {
            mesh,
            out,
            size,
            azimuth,
            elevation,
            distance,
            fov,
            color,
            rotate_y: rot,
            raw,
            supersample,
        } => {
            let mut m = TriMesh::load_obj(&mesh)?;
            if !raw {
                real::prepare_mesh(&mut m, rotation_y(rot))?;
            }
            let c = [
                color.first().copied().unwrap_or(0.75),
                color.get(1).copied().unwrap_or(0.75),
                color.get(2).copied().unwrap_or(0.75),
            ];
            let mat = Material {
                color: c,
                ..Material::default()
            };
            let cam = Camera::new(azimuth, elevation, distance, fov);
            let mut opt = RenderOptions::new(size);
            opt.supersample = supersample;
            let t0 = std::time::Instant::now();
            let rm = RenderMesh::single(&m, &mat);
            let img = render_mesh(&rm, &cam, &opt);
            let dt = t0.elapsed().as_secs_f64();
            img.save_png(&out)?;
            let f = img.framing();
            println!(
                "{}: {} triangles, {:.1} ms, extent {:.3}, fill {:.3}",
                out.display(),
                rm.num_faces(),
                dt * 1e3,
                f.extent,
                f.fill
            );
        }
        Cmd::Generate {
            category,
            index,
            seed,
            out,
        } => {
            let g = dataset::procedural_shape(&category, index, seed)?;
            let (m, _, _) = g.shape.mesh();
            m.save_obj(&out)?;
            println!(
                "{}: {} parts, style {}",
                out.display(),
                g.shape.parts.len(),
                g.style.join(" ")
            );
            let _ = procedural::CATEGORIES;
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
