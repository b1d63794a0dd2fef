//! Point-cloud input for `reconstruct --points`: PLY (ASCII and binary, either byte order), XYZ-like
//! text (`.xyz`, `.txt`, `.pts`, `.csv`: the first three numbers of each line) and the vertices of an
//! OBJ file. Every count read from a file is checked against the file's length and `max_points`
//! before anything is allocated from it.

use std::path::Path;

use crate::exit::{CliError, CliResult, Code};

/// The point formats, chosen by extension (else by the file's first bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointFormat {
    Ply,
    Xyz,
    Obj,
}

impl PointFormat {
    pub fn name(self) -> &'static str {
        match self {
            PointFormat::Ply => "ply",
            PointFormat::Xyz => "xyz",
            PointFormat::Obj => "obj",
        }
    }
}

/// A point cloud read from a file.
#[derive(Debug, Clone)]
pub struct Cloud {
    pub points: Vec<[f32; 3]>,
    pub format: PointFormat,
}

fn bad(msg: impl std::fmt::Display) -> CliError {
    CliError::msg(Code::Input, msg)
}

/// Read a point cloud file (at most `max_points` points).
pub fn load(path: &Path, max_points: usize) -> CliResult<Cloud> {
    let bytes = tmnet_lite_fsio::read_bounded(path, crate::files::POINTS_LIMIT).map_err(|e| {
        let code = crate::files::input_code(&e.kind);
        CliError::msg(code, format!("{}: cannot read the point cloud: {}", path.display(), e.kind))
    })?;
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    parse(&bytes, &ext, max_points).map_err(|e| CliError { code: e.code, error: e.error.context(path.display().to_string()) })
}

/// [`load`] on bytes in memory; `ext` is the lower-case file extension ("" when unknown).
pub fn parse(bytes: &[u8], ext: &str, max_points: usize) -> CliResult<Cloud> {
    if bytes.is_empty() {
        return Err(bad("the file is empty (0 bytes), not a point cloud"));
    }
    let format = match ext {
        "ply" => PointFormat::Ply,
        "obj" => PointFormat::Obj,
        "xyz" | "txt" | "pts" | "csv" => PointFormat::Xyz,
        _ if bytes.starts_with(b"ply") => PointFormat::Ply,
        _ => return Err(bad(format!("unknown point cloud format '.{ext}' (use .ply, .xyz, .txt, .pts, .csv or .obj)"))),
    };
    let points = match format {
        PointFormat::Ply => ply(bytes, max_points)?,
        PointFormat::Xyz => text(bytes, max_points, false)?,
        PointFormat::Obj => text(bytes, max_points, true)?,
    };
    if points.is_empty() {
        return Err(bad(format!("the {} file holds no points", format.name())));
    }
    if let Some(i) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(bad(format!("point {i} is not finite: {:?}", points[i])));
    }
    Ok(Cloud { points, format })
}

fn push_checked(points: &mut Vec<[f32; 3]>, p: [f32; 3], max_points: usize) -> CliResult<()> {
    if points.len() == max_points {
        return Err(CliError::msg(Code::Limit, format!("more than {max_points} points (raise the limit with --max-points)")));
    }
    points.push(p);
    Ok(())
}

/// Text formats: `v x y z` lines of an OBJ (`obj`), or the first three numbers of every non-empty,
/// non-comment line (separated by spaces, tabs, commas or semicolons).
fn text(bytes: &[u8], max_points: usize, obj: bool) -> CliResult<Vec<[f32; 3]>> {
    let s = std::str::from_utf8(bytes).map_err(|e| bad(format!("not UTF-8 text: {e}")))?;
    let mut points = Vec::new();
    for (ln, line) in s.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let rest = if obj {
            match line.strip_prefix("v ").or_else(|| line.strip_prefix("v\t")) {
                Some(r) => r,
                None => continue,
            }
        } else {
            line
        };
        let mut it = rest.split(|c: char| c.is_whitespace() || c == ',' || c == ';').filter(|t| !t.is_empty());
        let mut p = [0f32; 3];
        for (k, c) in p.iter_mut().enumerate() {
            let t = it.next().ok_or_else(|| bad(format!("line {}: expected 3 coordinates, found {k}", ln + 1)))?;
            *c = t.parse::<f32>().map_err(|_| bad(format!("line {}: '{t}' is not a number", ln + 1)))?;
        }
        push_checked(&mut points, p, max_points)?;
    }
    Ok(points)
}

#[derive(Debug, Clone, Copy)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(t: &str) -> Option<Scalar> {
        Some(match t {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    fn read(self, b: &[u8], le: bool) -> f64 {
        macro_rules! rd {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if le {
                    <$t>::from_le_bytes(a) as f64
                } else {
                    <$t>::from_be_bytes(a) as f64
                }
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => rd!(i16, 2),
            Scalar::U16 => rd!(u16, 2),
            Scalar::I32 => rd!(i32, 4),
            Scalar::U32 => rd!(u32, 4),
            Scalar::F32 => rd!(f32, 4),
            Scalar::F64 => rd!(f64, 8),
        }
    }
}

struct Element {
    name: String,
    count: usize,
    /// (name, type); list properties are rejected in binary elements that must be skipped.
    props: Vec<(String, Option<Scalar>)>,
}

/// PLY with a `vertex` element holding `x`, `y`, `z`. Elements before `vertex` may be skipped only
/// when their size is known (ASCII, or binary without list properties).
fn ply(bytes: &[u8], max_points: usize) -> CliResult<Vec<[f32; 3]>> {
    const END: &[u8] = b"end_header";
    let head_end = bytes.windows(END.len()).take(64 * 1024).position(|w| w == END).ok_or_else(|| bad("PLY: no 'end_header' in the first 64 KiB"))?;
    let mut body = head_end + END.len();
    // The header line ends with \n or \r\n.
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) != Some(&b'\n') {
        return Err(bad("PLY: 'end_header' is not followed by a line break"));
    }
    body += 1;
    let header = std::str::from_utf8(&bytes[..head_end]).map_err(|_| bad("PLY: the header is not text"))?;
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad("PLY: the file does not start with 'ply'"));
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    for (ln, line) in lines.enumerate() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => format = t.get(1).map(|s| s.to_string()),
            Some("element") => {
                let (name, count) = match (t.get(1), t.get(2).and_then(|c| c.parse::<usize>().ok())) {
                    (Some(n), Some(c)) => (n.to_string(), c),
                    _ => return Err(bad(format!("PLY header line {}: bad element line '{line}'", ln + 2))),
                };
                elements.push(Element { name, count, props: Vec::new() });
            }
            Some("property") => {
                let e = elements.last_mut().ok_or_else(|| bad(format!("PLY header line {}: property before any element", ln + 2)))?;
                if t.get(1) == Some(&"list") {
                    e.props.push((t.get(4).unwrap_or(&"").to_string(), None));
                } else {
                    let ty = t.get(1).and_then(|s| Scalar::parse(s)).ok_or_else(|| bad(format!("PLY header line {}: unknown property type in '{line}'", ln + 2)))?;
                    e.props.push((t.get(2).unwrap_or(&"").to_string(), Some(ty)));
                }
            }
            Some(other) => return Err(bad(format!("PLY header line {}: unknown keyword '{other}'", ln + 2))),
        }
    }
    let format = format.ok_or_else(|| bad("PLY: no 'format' line"))?;
    let vi = elements.iter().position(|e| e.name == "vertex").ok_or_else(|| bad("PLY: no 'vertex' element"))?;
    let v = &elements[vi];
    let col = |n: &str| v.props.iter().position(|p| p.0 == n).ok_or_else(|| bad(format!("PLY: the vertex element has no '{n}' property")));
    let (cx, cy, cz) = (col("x")?, col("y")?, col("z")?);
    if v.count > max_points {
        return Err(CliError::msg(Code::Limit, format!("PLY declares {} points, above the limit of {max_points} (raise it with --max-points)", v.count)));
    }
    let data = &bytes[body..];
    match format.as_str() {
        "ascii" => {
            let s = std::str::from_utf8(data).map_err(|_| bad("PLY: the ASCII body is not text"))?;
            let mut rows = s.lines().map(str::trim).filter(|l| !l.is_empty());
            for e in &elements[..vi] {
                for _ in 0..e.count {
                    rows.next().ok_or_else(|| bad(format!("PLY: the file ends inside element '{}'", e.name)))?;
                }
            }
            let mut points = Vec::with_capacity(v.count.min(data.len() / 6 + 1));
            for i in 0..v.count {
                let row = rows.next().ok_or_else(|| bad(format!("PLY: the file ends after {i} of {} vertices", v.count)))?;
                let vals: Vec<&str> = row.split_whitespace().collect();
                let get = |c: usize| -> CliResult<f32> {
                    let t = vals.get(c).ok_or_else(|| bad(format!("PLY vertex {i}: {} values, need at least {}", vals.len(), c + 1)))?;
                    t.parse::<f32>().map_err(|_| bad(format!("PLY vertex {i}: '{t}' is not a number")))
                };
                if v.props.iter().any(|p| p.1.is_none()) {
                    return Err(bad("PLY: list properties in the vertex element are not supported"));
                }
                points.push([get(cx)?, get(cy)?, get(cz)?]);
            }
            Ok(points)
        }
        "binary_little_endian" | "binary_big_endian" => {
            let le = format == "binary_little_endian";
            let stride = |e: &Element| -> CliResult<usize> {
                e.props.iter().map(|p| p.1.map(Scalar::size).ok_or_else(|| bad(format!("PLY: cannot skip element '{}' with list properties in a binary file", e.name)))).sum()
            };
            let mut off = 0usize;
            for e in &elements[..vi] {
                let n = stride(e)?.checked_mul(e.count).ok_or_else(|| bad("PLY: element size overflows"))?;
                off = off.checked_add(n).filter(|o| *o <= data.len()).ok_or_else(|| bad(format!("PLY: element '{}' runs past the end of the file", e.name)))?;
            }
            let vs = stride(v)?;
            let need = vs.checked_mul(v.count).ok_or_else(|| bad("PLY: vertex data size overflows"))?;
            if off + need > data.len() {
                return Err(bad(format!("PLY: {} vertices of {vs} bytes need {need} bytes, the file has {} after the header", v.count, data.len() - off)));
            }
            let offs: Vec<usize> = v.props.iter().scan(0usize, |a, p| {
                let o = *a;
                *a += p.1.map(Scalar::size).unwrap_or(0);
                Some(o)
            })
            .collect();
            let ty = |c: usize| v.props[c].1.expect("checked by stride");
            let mut points = Vec::with_capacity(v.count);
            for i in 0..v.count {
                let r = &data[off + i * vs..off + (i + 1) * vs];
                let g = |c: usize| ty(c).read(&r[offs[c]..], le) as f32;
                points.push([g(cx), g(cy), g(cz)]);
            }
            Ok(points)
        }
        other => Err(bad(format!("PLY: unknown format '{other}'"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xyz_obj_and_ply_ascii_agree() {
        let xyz = parse(b"# cloud\n0 0 0\n1,2,3\n  -1.5\t0.25 4 extra\n", "xyz", 10).unwrap();
        assert_eq!(xyz.points, vec![[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [-1.5, 0.25, 4.0]]);
        let obj = parse(b"o x\nv 0 0 0\nvn 0 0 1\nv 1 2 3\nv -1.5 0.25 4\nf 1 2 3\n", "obj", 10).unwrap();
        assert_eq!(obj.points, xyz.points);
        let ply = parse(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 2 3\n-1.5 0.25 4\n", "ply", 10).unwrap();
        assert_eq!(ply.points, xyz.points);
    }

    fn binary_ply(le: bool, n: usize, extra_face: bool) -> Vec<u8> {
        let mut b = format!(
            "ply\r\nformat {} 1.0\r\ncomment made by a test\r\n{}element vertex {n}\r\nproperty double x\r\nproperty uchar red\r\nproperty float y\r\nproperty float z\r\nend_header\r\n",
            if le { "binary_little_endian" } else { "binary_big_endian" },
            if extra_face { "element camera 1\r\nproperty float fov\r\n" } else { "" }
        )
        .into_bytes();
        if extra_face {
            b.extend_from_slice(&if le { 1.0f32.to_le_bytes() } else { 1.0f32.to_be_bytes() });
        }
        for i in 0..n {
            let (x, y, z) = (i as f64 * 0.5, -(i as f32), 2.0f32);
            if le {
                b.extend_from_slice(&x.to_le_bytes());
                b.push(7);
                b.extend_from_slice(&y.to_le_bytes());
                b.extend_from_slice(&z.to_le_bytes());
            } else {
                b.extend_from_slice(&x.to_be_bytes());
                b.push(7);
                b.extend_from_slice(&y.to_be_bytes());
                b.extend_from_slice(&z.to_be_bytes());
            }
        }
        b
    }

    #[test]
    fn binary_ply_both_byte_orders_and_skipped_elements() {
        for le in [true, false] {
            for extra in [false, true] {
                let c = parse(&binary_ply(le, 4, extra), "ply", 10).unwrap();
                assert_eq!(c.points, vec![[0.0, 0.0, 2.0], [0.5, -1.0, 2.0], [1.0, -2.0, 2.0], [1.5, -3.0, 2.0]]);
            }
        }
    }

    #[test]
    fn errors_are_specific() {
        let e = |b: &[u8], ext: &str, max: usize| parse(b, ext, max).unwrap_err();
        assert!(e(b"", "xyz", 10).to_string().contains("empty"));
        assert!(e(b"1 2\n", "xyz", 10).to_string().contains("line 1: expected 3 coordinates"));
        assert!(e(b"1 2 x\n", "xyz", 10).to_string().contains("'x' is not a number"));
        assert!(e(b"1 2 nan\n", "xyz", 10).to_string().contains("not finite"));
        assert!(e(b"# nothing\n", "xyz", 10).to_string().contains("no points"));
        assert!(e(b"abc", "e57", 10).to_string().contains("unknown point cloud format"));
        let lim = e(b"0 0 0\n1 1 1\n2 2 2\n", "xyz", 2);
        assert_eq!(lim.code, Code::Limit);
        // A binary PLY declaring far more vertices than the file holds fails before allocating.
        let mut big = binary_ply(true, 4, false);
        let s = String::from_utf8_lossy(&big).replace("element vertex 4", "element vertex 400000000");
        big = s.into_bytes();
        assert_eq!(e(&big, "ply", 1_000_000).code, Code::Limit);
        let msg = e(&big, "ply", usize::MAX).to_string();
        assert!(msg.contains("need") && msg.contains("bytes"), "{msg}");
        // Truncated binary body.
        let t = binary_ply(true, 4, false);
        assert!(e(&t[..t.len() - 3], "ply", 10).to_string().contains("the file has"));
        assert!(e(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n", "ply", 10).to_string().contains("no 'z' property"));
        assert!(e(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n", "ply", 10).to_string().contains("ends after 1 of 2"));
        assert!(e(b"ply\nformat ascii 1.0\nelement vertex 1\n", "ply", 10).to_string().contains("end_header"));
    }
}
