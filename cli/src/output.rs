//! Mesh files: the format from the extension, the bytes, and atomic writes.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use tmnet_lite::mesh::Mesh;

use crate::exit::{CliError, CliResult, Code};

/// An output mesh format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Wavefront OBJ (text).
    Obj,
    /// Binary little-endian PLY.
    Ply,
    /// Binary glTF 2.0.
    Glb,
}

impl Format {
    pub fn ext(self) -> &'static str {
        match self {
            Format::Obj => "obj",
            Format::Ply => "ply",
            Format::Glb => "glb",
        }
    }

    /// The format named by a path's extension (case-insensitive).
    pub fn from_path(p: &Path) -> Option<Format> {
        match p.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "obj" => Some(Format::Obj),
            "ply" => Some(Format::Ply),
            "glb" => Some(Format::Glb),
            _ => None,
        }
    }

    /// Encode `mesh`.
    pub fn encode(self, mesh: &Mesh) -> CliResult<Vec<u8>> {
        Ok(match self {
            Format::Obj => tmnet_lite::mesh::obj::write(mesh),
            Format::Ply => tmnet_lite::mesh::ply::write_binary(mesh),
            Format::Glb => crate::glb::write(mesh).map_err(|e| CliError::new(Code::Failure, e))?,
        })
    }
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Write `bytes` to `path` atomically: a temporary file in the same directory, flushed and synced,
/// then renamed over `path`. On any error the temporary file is removed and `path` is untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> CliResult<()> {
    let fail = |what: &str, e: std::io::Error| CliError::msg(Code::Output, format!("{}: {what}: {e}", path.display()));
    let name = path.file_name().ok_or_else(|| CliError::msg(Code::Output, format!("{}: not a file path", path.display())))?;
    if path.is_dir() {
        return Err(CliError::msg(Code::Output, format!("{}: is a directory", path.display())));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let mut f = fs::OpenOptions::new().write(true).create_new(true).open(&tmp).map_err(|e| fail("cannot create a file in this directory", e))?;
        f.write_all(bytes).map_err(|e| fail("write failed", e))?;
        f.sync_all().map_err(|e| fail("sync failed", e))?;
        drop(f);
        fs::rename(&tmp, path).map_err(|e| fail("cannot move the finished file into place", e))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// `out.obj` + `stage1` -> `out.stage1.obj`.
pub fn sibling(path: &Path, tag: &str) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|s| s.to_string_lossy().into_owned());
    let name = match ext {
        Some(e) => format!("{stem}.{tag}.{e}"),
        None => format!("{stem}.{tag}"),
    };
    path.with_file_name(name)
}

/// Where each input's mesh goes.
///
/// * `OUT` containing `{stem}` or `{index}`: a template, expanded per input;
/// * one input and `OUT` not an existing directory and not ending in `/`: the file itself;
/// * otherwise `OUT` is a directory (created if missing) and each mesh is `<stem>.<format>`.
pub fn plan_outputs(inputs: &[PathBuf], out: &Path, format: Option<Format>) -> CliResult<Vec<(PathBuf, Format)>> {
    let usage = |m: String| CliError::msg(Code::Usage, m);
    let s = out.to_string_lossy();
    let template = s.contains("{stem}") || s.contains("{index}");
    let dir_mode = !template && (inputs.len() > 1 || out.is_dir() || s.ends_with('/') || s.ends_with(std::path::MAIN_SEPARATOR));
    let stem = |p: &Path| p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "mesh".into());
    let mut plan = Vec::with_capacity(inputs.len());
    for (i, input) in inputs.iter().enumerate() {
        let path = if template {
            PathBuf::from(s.replace("{stem}", &stem(input)).replace("{index}", &i.to_string()))
        } else if dir_mode {
            out.join(format!("{}.{}", stem(input), format.unwrap_or(Format::Obj).ext()))
        } else {
            out.to_path_buf()
        };
        let fmt = match (format, Format::from_path(&path)) {
            (_, Some(f)) if dir_mode => f,
            (Some(f), Some(g)) if f != g => {
                return Err(usage(format!("--format {} conflicts with the extension of {}", f.ext(), path.display())))
            }
            (_, Some(f)) => f,
            (Some(f), None) if !dir_mode => {
                return Err(usage(format!("{}: the output needs the extension .{} for --format {}", path.display(), f.ext(), f.ext())))
            }
            _ => {
                return Err(usage(format!(
                    "{}: unknown output format: use the extension .obj, .ply or .glb",
                    path.display()
                )))
            }
        };
        plan.push((path, fmt));
    }
    let mut seen: Vec<&PathBuf> = plan.iter().map(|(p, _)| p).collect();
    seen.sort();
    if let Some(w) = seen.windows(2).find(|w| w[0] == w[1]) {
        return Err(usage(format!(
            "two inputs would be written to {}; use a template such as -o 'out/{{index}}-{{stem}}.obj'",
            w[0].display()
        )));
    }
    if dir_mode && !out.is_dir() {
        fs::create_dir_all(out).map_err(|e| CliError::msg(Code::Output, format!("{}: cannot create the output directory: {e}", out.display())))?;
    }
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn siblings_and_plans() {
        assert_eq!(sibling(Path::new("a/b/out.glb"), "stage1"), PathBuf::from("a/b/out.stage1.glb"));
        let ins = vec![PathBuf::from("x/chair.png"), PathBuf::from("y/table.jpg")];
        let p = plan_outputs(&ins, Path::new("/tmp/o/{stem}.ply"), None).unwrap();
        assert_eq!(p[1], (PathBuf::from("/tmp/o/table.ply"), Format::Ply));
        let one = plan_outputs(&ins[..1], Path::new("m.GLB"), None).unwrap();
        assert_eq!(one[0].1, Format::Glb);
        assert_eq!(plan_outputs(&ins[..1], Path::new("m.stl"), None).unwrap_err().code, Code::Usage);
        let dup = vec![PathBuf::from("a/c.png"), PathBuf::from("b/c.png")];
        assert_eq!(plan_outputs(&dup, Path::new("/tmp/o/{stem}.obj"), None).unwrap_err().code, Code::Usage);
    }

    #[test]
    fn atomic_write_leaves_nothing_on_error() {
        let dir = std::env::temp_dir().join(format!("tmnet-cli-unit-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let blocker = dir.join("file");
        fs::write(&blocker, b"x").unwrap();
        let e = write_atomic(&blocker.join("out.obj"), b"data").unwrap_err();
        assert_eq!(e.code, Code::Output);
        let ok = dir.join("ok.obj");
        write_atomic(&ok, b"data").unwrap();
        assert_eq!(fs::read(&ok).unwrap(), b"data");
        let names: Vec<_> = fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
