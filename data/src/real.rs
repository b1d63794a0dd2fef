//! Real meshes (`shared/data/meshes`): discovery, category mapping, axis convention and
//! preparation.
//!
//! * `shapenet/<cat>/<id>.obj` — ShapeNetCore v2 `model_normalized` (+Y up, front -Z
//!   already). `aeroplane` -> plane, `cup` -> mug, `rifle` -> firearm, `bench`, `chair`; other
//!   folders (bathtub, bottle, piano, toilet, vase) keep their name and are marked *extra*.
//! * `parts-chairs/<name>.obj` — Gonzalez & van Kaick chairs/tables: +Y up but the front
//!   faces +X; rotated by +90 deg about Y (x' = z, z' = -x) so the front faces -Z.
//!   `Chair*` -> chair, `Table*` -> table.
//! * `pix3d-scanned/<cat>__<name>.obj` — Pix3D scans (+Y up, front -Z): `chair` -> chair,
//!   `misc`, `tool` extra.
//!
//! Preparation (the same for every real mesh, see [`prepare`]): unused vertices dropped,
//! duplicated faces (same three corner positions in any order, e.g. ShapeNet's flipped back
//! faces) and zero-area faces removed, then [`crate::mesh::Normalization`] (rotation, bbox
//! centre to the origin, bbox diagonal 1).

use crate::mesh::{rotation_y, Normalization, TriMesh};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// A real mesh found on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct RealMeshInfo {
    /// Absolute (or as given) path.
    pub path: PathBuf,
    /// Path relative to the root, with `/` separators.
    pub rel: String,
    /// Dataset shape id, e.g. `shapenet-chair-341c9b05...`, `partschairs-ChairArms1`.
    pub id: String,
    /// Source collection: `shapenet`, `parts-chairs`, `pix3d` (or the first folder name).
    pub source: String,
    /// Dataset category.
    pub category: String,
    /// True for categories outside the seven procedural ones.
    pub extra: bool,
    /// Source-to-dataset axis rotation (row-major).
    pub rotation: [[f32; 3]; 3],
}

/// (id, source, category, extra, rotation) of a mesh path.
pub type Classified = (String, String, String, bool, [[f32; 3]; 3]);

/// Map a mesh path relative to the root to its metadata (`None` for non-OBJ files).
pub fn classify(rel: &str) -> Option<Classified> {
    if !rel.ends_with(".obj") {
        return None;
    }
    let parts: Vec<&str> = rel.split('/').collect();
    let stem = parts.last()?.trim_end_matches(".obj");
    let main = |c: &str| crate::procedural::CATEGORIES.contains(&c);
    let ident = Normalization::IDENTITY_ROTATION;
    match parts.as_slice() {
        ["shapenet", cat, _] => {
            let c = match *cat {
                "aeroplane" | "airplane" => "plane",
                "cup" | "mug" => "mug",
                "rifle" => "firearm",
                other => other,
            };
            Some((
                format!("shapenet-{c}-{stem}"),
                "shapenet".into(),
                c.into(),
                !main(c),
                ident,
            ))
        }
        ["parts-chairs", _] => {
            let c = if stem.starts_with("Table") {
                "table"
            } else {
                "chair"
            };
            Some((
                format!("partschairs-{stem}"),
                "parts-chairs".into(),
                c.into(),
                false,
                rotation_y(90.0),
            ))
        }
        ["pix3d-scanned", _] => {
            let (cat, name) = stem.split_once("__").unwrap_or(("misc", stem));
            Some((
                format!("pix3d-{cat}-{name}"),
                "pix3d".into(),
                cat.into(),
                !main(cat),
                ident,
            ))
        }
        [first, .., parent, _] => {
            let c = parent.to_string();
            let extra = !main(&c);
            Some((
                format!("{first}-{c}-{stem}"),
                first.to_string(),
                c,
                extra,
                ident,
            ))
        }
        [_] => Some((
            format!("mesh-{stem}"),
            "other".into(),
            "misc".into(),
            true,
            ident,
        )),
        _ => None,
    }
}

/// All OBJ files under `root`, sorted by relative path (deterministic).
pub fn discover(root: &Path) -> Result<Vec<RealMeshInfo>> {
    let mut files = Vec::new();
    walk(root, root, &mut files)?;
    files.sort();
    let mut out = Vec::new();
    for rel in files {
        if let Some((id, source, category, extra, rotation)) = classify(&rel) {
            out.push(RealMeshInfo {
                path: root.join(&rel),
                rel,
                id,
                source,
                category,
                extra,
                rotation,
            });
        }
    }
    Ok(out)
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<()> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::new(format!("{}: {e}", dir.display())))?;
    for ent in rd {
        let ent = ent?;
        let p = ent.path();
        if p.is_dir() {
            walk(root, &p, out)?;
        } else if p.extension().is_some_and(|e| e == "obj") {
            let rel = p.strip_prefix(root).unwrap_or(&p);
            out.push(
                rel.components()
                    .map(|c| c.as_os_str().to_string_lossy().into_owned())
                    .collect::<Vec<_>>()
                    .join("/"),
            );
        }
    }
    Ok(())
}

/// Statistics of [`prepare`].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrepareStats {
    /// Faces in the file.
    pub faces_in: usize,
    /// Faces removed as duplicates / zero area.
    pub faces_removed: usize,
    /// Vertices no face referenced.
    pub unused_vertices: usize,
}

/// Load and prepare a real mesh: drop unused vertices, remove duplicated and zero-area faces,
/// normalize with the mesh's axis rotation.
pub fn prepare(info: &RealMeshInfo) -> Result<(TriMesh, Normalization, PrepareStats)> {
    let mut m = TriMesh::load_obj(&info.path)?;
    prepare_mesh(&mut m, info.rotation).map(|(n, s)| (m, n, s))
}

/// In-place version of [`prepare`] for an already loaded mesh.
pub fn prepare_mesh(
    m: &mut TriMesh,
    rotation: [[f32; 3]; 3],
) -> Result<(Normalization, PrepareStats)> {
    let nv = m.vertices.len();
    let faces_in = m.faces.len();
    m.remove_unused_vertices();
    let unused = nv - m.vertices.len();
    let removed = m.dedupe_faces();
    m.remove_unused_vertices();
    if m.faces.is_empty() {
        return Err(Error::new("mesh has no faces"));
    }
    let n = m.normalize(rotation);
    Ok((
        n,
        PrepareStats {
            faces_in,
            faces_removed: removed,
            unused_vertices: unused,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classification() {
        let c = classify("shapenet/aeroplane/abc.obj").unwrap();
        assert_eq!(
            (c.0.as_str(), c.2.as_str(), c.3),
            ("shapenet-plane-abc", "plane", false)
        );
        let c = classify("shapenet/vase/x.obj").unwrap();
        assert_eq!((c.2.as_str(), c.3), ("vase", true));
        let c = classify("parts-chairs/Table3.obj").unwrap();
        assert_eq!(
            (c.0.as_str(), c.2.as_str()),
            ("partschairs-Table3", "table")
        );
        let c = classify("pix3d-scanned/chair__SS_001.obj").unwrap();
        assert_eq!(
            (c.0.as_str(), c.2.as_str(), c.3),
            ("pix3d-chair-SS_001", "chair", false)
        );
        assert!(classify("pix3d-scanned/decimation.tsv").is_none());
    }
}
