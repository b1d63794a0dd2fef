//! Per-category report (Markdown): counts per source and split, and the fraction of shapes
//! with genus > 0 (voxel estimate, 64^3).

use crate::dataset::{Dataset, Split};
use std::fmt::Write;

/// Counts for one category.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CategoryReport {
    /// Category name.
    pub name: String,
    /// Extra (non-main) category.
    pub extra: bool,
    /// Procedural shapes.
    pub procedural: usize,
    /// Real shapes.
    pub real: usize,
    /// Shapes per split (train, val, test).
    pub splits: [usize; 3],
    /// Real shapes per split.
    pub real_splits: [usize; 3],
    /// Procedural shapes with genus > 0.
    pub procedural_genus_pos: usize,
    /// Real shapes with genus > 0.
    pub real_genus_pos: usize,
    /// Sum of genus over all shapes.
    pub genus_sum: i64,
    /// Views.
    pub views: usize,
}

impl CategoryReport {
    /// Fraction of all shapes with genus > 0.
    pub fn genus_fraction(&self) -> f64 {
        let n = self.procedural + self.real;
        if n == 0 {
            0.0
        } else {
            (self.procedural_genus_pos + self.real_genus_pos) as f64 / n as f64
        }
    }
}

/// Compute the per-category report.
pub fn category_reports(ds: &Dataset) -> Vec<CategoryReport> {
    let mut out: Vec<CategoryReport> = ds
        .manifest()
        .categories
        .iter()
        .map(|c| CategoryReport {
            name: c.name.clone(),
            extra: c.extra,
            ..Default::default()
        })
        .collect();
    for s in ds.all_shapes() {
        let Some(r) = out.iter_mut().find(|r| r.name == s.category) else {
            continue;
        };
        let si = Split::ALL.iter().position(|x| *x == s.split).unwrap_or(0);
        r.splits[si] += 1;
        r.views += s.n_views;
        r.genus_sum += s.genus;
        if s.is_real() {
            r.real += 1;
            r.real_splits[si] += 1;
            if s.genus > 0 {
                r.real_genus_pos += 1;
            }
        } else {
            r.procedural += 1;
            if s.genus > 0 {
                r.procedural_genus_pos += 1;
            }
        }
    }
    out
}

fn frac(a: usize, n: usize) -> String {
    if n == 0 {
        "-".into()
    } else {
        format!("{:.2} ({a}/{n})", a as f64 / n as f64)
    }
}

/// Markdown report.
pub fn markdown(ds: &Dataset) -> String {
    let reps = category_reports(ds);
    let m = ds.manifest();
    let mut s = String::new();
    let _ = writeln!(s, "| category | procedural | real | train / val / test | real in train / val / test | views | genus>0 procedural | genus>0 real | genus>0 all | mean genus |");
    let _ = writeln!(s, "|---|---:|---:|---|---|---:|---|---|---|---:|");
    let mut tot = CategoryReport::default();
    for r in &reps {
        let n = r.procedural + r.real;
        let name = if r.extra {
            format!("{} (extra)", r.name)
        } else {
            r.name.clone()
        };
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} / {} / {} | {} / {} / {} | {} | {} | {} | {} | {:.2} |",
            r.procedural,
            r.real,
            r.splits[0],
            r.splits[1],
            r.splits[2],
            r.real_splits[0],
            r.real_splits[1],
            r.real_splits[2],
            r.views,
            frac(r.procedural_genus_pos, r.procedural),
            frac(r.real_genus_pos, r.real),
            frac(r.procedural_genus_pos + r.real_genus_pos, n),
            if n > 0 {
                r.genus_sum as f64 / n as f64
            } else {
                0.0
            },
        );
        tot.procedural += r.procedural;
        tot.real += r.real;
        tot.views += r.views;
        tot.genus_sum += r.genus_sum;
        tot.procedural_genus_pos += r.procedural_genus_pos;
        tot.real_genus_pos += r.real_genus_pos;
        for i in 0..3 {
            tot.splits[i] += r.splits[i];
            tot.real_splits[i] += r.real_splits[i];
        }
    }
    let n = tot.procedural + tot.real;
    let _ = writeln!(
        s,
        "| **all** | {} | {} | {} / {} / {} | {} / {} / {} | {} | {} | {} | {} | {:.2} |",
        tot.procedural,
        tot.real,
        tot.splits[0],
        tot.splits[1],
        tot.splits[2],
        tot.real_splits[0],
        tot.real_splits[1],
        tot.real_splits[2],
        tot.views,
        frac(tot.procedural_genus_pos, tot.procedural),
        frac(tot.real_genus_pos, tot.real),
        frac(tot.procedural_genus_pos + tot.real_genus_pos, n),
        if n > 0 {
            tot.genus_sum as f64 / n as f64
        } else {
            0.0
        },
    );
    let _ = writeln!(
        s,
        "\nseed {}, {} views/shape at {}x{}, {} GT points/shape, elevation {}..{} deg, distance {}..{}, fov {} deg.",
        m.params.seed,
        m.params.views,
        m.params.size,
        m.params.size,
        m.params.points,
        m.params.elevation.0,
        m.params.elevation.1,
        m.params.distance.0,
        m.params.distance.1,
        m.params.fov
    );
    s
}
