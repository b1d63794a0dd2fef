//! Mesh files: the format from the extension, the bytes, and atomic writes.

use std::fs;
use std::path::{Path, PathBuf};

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

/// Write `bytes` to `path` atomically ([`tmnet_lite_fsio::write_atomic`]: a temporary file in the
/// same directory, synced, renamed over `path`; a symlink at `path` is replaced, never written
/// through). On any error (exit 6) the temporary file is removed and `path` is untouched.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> CliResult<()> {
    tmnet_lite_fsio::write_atomic(path, bytes).map_err(|e| CliError::msg(Code::Output, format!("{}: {}", path.display(), e.kind)))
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

    /// The write itself is tested in `tmnet-lite-fsio`; here, its errors are exit 6 with the path first.
    #[test]
    fn atomic_write_errors_are_output_errors() {
        let dir = std::env::temp_dir().join(format!("tmnet-cli-unit-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let blocker = dir.join("file");
        fs::write(&blocker, b"x").unwrap();
        let bad = blocker.join("out.obj");
        let e = write_atomic(&bad, b"data").unwrap_err();
        assert_eq!(e.code, Code::Output);
        assert!(e.to_string().starts_with(&format!("{}: cannot create a file in this directory: ", bad.display())), "{e}");
        let e = write_atomic(&dir, b"data").unwrap_err();
        assert_eq!((e.code, e.to_string()), (Code::Output, format!("{}: is a directory", dir.display())));
        let ok = dir.join("ok.obj");
        write_atomic(&ok, b"data").unwrap();
        assert_eq!(fs::read(&ok).unwrap(), b"data");
        fs::remove_dir_all(&dir).unwrap();
    }
}
