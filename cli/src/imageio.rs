//! Reading input images and framing them the way the model was trained.
//!
//! 1. The header is read first and the pixel count checked against the limit *before* any pixel is
//!    decoded (a 30000x30000 header costs a few bytes of I/O, not 3.6 GB).
//! 2. The image is decoded with allocation limits, and its EXIF orientation applied.
//! 3. The object's silhouette (the *mask*) comes from, in order: `--mask FILE`, the image's alpha
//!    channel when it has a non-opaque one, or an estimate of the background colour from the image
//!    border (with a warning).
//! 4. The object is cropped and centred so that the larger side of its bounding box covers `fill`
//!    of the frame (training renders: object centred, 60-80 % of the frame), then composited onto
//!    the model's background colour outside the mask, at the model's input size.

use std::io::Cursor;
use std::path::Path;

use image::imageops::FilterType;
use image::{DynamicImage, GrayImage, ImageDecoder, ImageReader, Limits, RgbImage, RgbaImage};

use crate::exit::{CliError, CliResult, Code};
use crate::files;

/// How the input is turned into the model's view.
#[derive(Debug, Clone)]
pub struct FramingOptions {
    /// Larger silhouette extent as a fraction of the frame.
    pub fill: f32,
    /// Skip cropping: keep the whole image (padded to a square).
    pub crop: bool,
    /// Background colour of the model.
    pub background: [u8; 3],
    /// Output side (the model's input size).
    pub size: u32,
}

/// Where the mask came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaskSource {
    /// `--mask FILE`.
    File,
    /// The image's alpha channel.
    Alpha,
    /// Estimated from the border colour.
    BorderEstimate,
    /// No usable mask: the whole image is the object.
    None,
}

impl MaskSource {
    pub fn name(self) -> &'static str {
        match self {
            MaskSource::File => "file",
            MaskSource::Alpha => "alpha",
            MaskSource::BorderEstimate => "border-estimate",
            MaskSource::None => "none",
        }
    }
}

/// A decoded, oriented image.
#[derive(Debug)]
pub struct Loaded {
    pub rgba: RgbaImage,
    /// True when the file has an alpha channel with at least one non-opaque pixel.
    pub has_alpha: bool,
}

/// The model's view of one input.
#[derive(Debug)]
pub struct Framed {
    /// `size x size` RGB, composited onto the background.
    pub rgb: RgbImage,
    pub mask_source: MaskSource,
    /// Square crop in source pixels: x, y (may be negative), side.
    pub crop: [f32; 3],
    /// Silhouette bounding box in source pixels: x0, y0, x1, y1 (exclusive).
    pub bbox: Option<[u32; 4]>,
    /// Width and height of the decoded, oriented source image.
    pub source_size: [u32; 2],
    /// Human-readable warnings (also printed).
    pub warnings: Vec<String>,
}

/// Read an image file: a regular file of at most [`files::IMAGE_LIMIT`] bytes (exit 3, or 4 when
/// it is too large).
fn read_file(path: &Path) -> CliResult<Vec<u8>> {
    tmnet_lite_fsio::read_bounded(path, files::IMAGE_LIMIT).map_err(|e| CliError::msg(files::input_code(&e.kind), format!("{}: {}", path.display(), e.kind)))
}

/// The most pixels an image may have whatever `--max-pixels` says: the engine's own limit
/// ([`tmnet_lite::preprocess::MAX_PIXELS`], 2^26).
pub const MAX_PIXELS: u64 = tmnet_lite::preprocess::MAX_PIXELS as u64;

/// `--max-pixels` as applied: at most [`MAX_PIXELS`], and the warning to print when it was lowered.
pub fn pixel_limit(requested: u64) -> (u64, Option<String>) {
    if requested > MAX_PIXELS {
        (MAX_PIXELS, Some(format!("--max-pixels {requested} is above the engine's limit of {MAX_PIXELS} pixels (2^26): using {MAX_PIXELS}")))
    } else {
        (requested, None)
    }
}

/// The decoder's allocation budget for an image of `pixels` pixels: RGBA16 / f32 output plus
/// decoder state, generous but bounded (at most 1.3 GiB at [`MAX_PIXELS`]).
fn alloc_budget(pixels: u64) -> u64 {
    pixels.min(MAX_PIXELS).saturating_mul(16).saturating_add(256 << 20)
}

/// Read and decode an image file, checking the header's pixel count against `max_pixels` first.
pub fn load(path: &Path, max_pixels: u64) -> CliResult<Loaded> {
    let bytes = read_file(path)?;
    decode_named(&bytes, max_pixels, Some(path)).map_err(|e| CliError { code: e.code, error: e.error.context(path.display().to_string()) })
}

/// Whether `path` ends in `.tga` (any case): TGA files have no signature, so that is how they are
/// recognised when the content matches no other format.
fn is_tga_name(path: Option<&Path>) -> bool {
    path.and_then(|p| p.extension()).and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("tga"))
}

/// [`load`] on bytes already in memory (no file name: TGA is not recognised).
#[cfg_attr(not(test), allow(dead_code))]
pub fn decode(bytes: &[u8], max_pixels: u64) -> CliResult<Loaded> {
    decode_named(bytes, max_pixels, None)
}

/// [`decode`] of the bytes of the file `name` (whose extension `.tga` selects TGA when the content
/// is not recognised). `max_pixels` is lowered to [`MAX_PIXELS`] if it is above.
pub fn decode_named(bytes: &[u8], max_pixels: u64, name: Option<&Path>) -> CliResult<Loaded> {
    let max_pixels = max_pixels.min(MAX_PIXELS);
    if bytes.is_empty() {
        return Err(CliError::msg(Code::Input, "the file is empty (0 bytes), not an image"));
    }
    let tga = is_tga_name(name);
    let reader = || -> CliResult<ImageReader<Cursor<&[u8]>>> {
        let mut r = ImageReader::new(Cursor::new(bytes)).with_guessed_format().map_err(|e| CliError::msg(Code::Input, e))?;
        if r.format().is_none() {
            if !tga {
                return Err(CliError::msg(
                    Code::Input,
                    "unknown image format (not PNG, JPEG, WebP, GIF, BMP, TIFF, ... ; a TGA file must be named *.tga)",
                ));
            }
            r.set_format(image::ImageFormat::Tga);
        }
        Ok(r)
    };
    // Header only: no pixel is decoded here, and what the header parser allocates is bounded by
    // the budget of the largest image accepted.
    let mut header = reader()?;
    let format = header.format();
    let mut header_limits = Limits::no_limits();
    header_limits.max_alloc = Some(alloc_budget(max_pixels));
    header.limits(header_limits);
    let (w, h) = header.into_dimensions().map_err(|e| image_error(e, "cannot read the image header"))?;
    if w == 0 || h == 0 {
        return Err(CliError::msg(Code::Input, format!("the image is {w}x{h} pixels: width and height must be positive")));
    }
    let pixels = w as u64 * h as u64;
    if pixels > max_pixels {
        let hint = if max_pixels == MAX_PIXELS {
            "the most the engine accepts; downscale the image".to_string()
        } else {
            format!("raise it with --max-pixels, up to {MAX_PIXELS}, or downscale the image")
        };
        return Err(CliError::msg(Code::Limit, format!("the image is {w}x{h} = {pixels} pixels, above the limit of {max_pixels} ({hint})")));
    }
    // The decoders pad a truncated JPEG (and some truncated streams) with grey instead of failing:
    // check that the stream is complete before decoding.
    if let Some(why) = format.and_then(|f| truncated(f, bytes)) {
        return Err(CliError::msg(Code::Input, format!("the image is truncated: {why}")));
    }
    let mut r = reader()?;
    let mut limits = Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    limits.max_alloc = Some(alloc_budget(pixels));
    r.limits(limits);
    let mut decoder = r.into_decoder().map_err(|e| image_error(e, "cannot decode the image"))?;
    let orientation = decoder.orientation().unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = DynamicImage::from_decoder(decoder).map_err(|e| image_error(e, "cannot decode the image"))?;
    img.apply_orientation(orientation);
    let has_alpha_channel = img.color().has_alpha();
    let rgba = img.into_rgba8();
    let has_alpha = has_alpha_channel && rgba.pixels().any(|p| p[3] < 255);
    Ok(Loaded { rgba, has_alpha })
}

/// Why a JPEG or PNG stream is incomplete (`None`: complete, or a format not checked here; a stream
/// that is corrupt rather than short is left to the decoder).
fn truncated(format: image::ImageFormat, b: &[u8]) -> Option<String> {
    match format {
        image::ImageFormat::Jpeg => jpeg_truncated(b),
        image::ImageFormat::Png => png_truncated(b),
        _ => None,
    }
}

/// Walks the JPEG markers from SOI through every segment and entropy-coded scan to EOI (`FFD9`);
/// data after EOI (camera trailers) is ignored.
fn jpeg_truncated(b: &[u8]) -> Option<String> {
    let n = b.len();
    let short = |what: &str| Some(format!("the {n}-byte JPEG stream ends {what}, before its end-of-image marker (FFD9)"));
    if !b.starts_with(&[0xFF, 0xD8]) {
        return None;
    }
    let mut i = 2usize;
    loop {
        if i >= n {
            return short("between segments");
        }
        if b[i] != 0xFF {
            return None; // not a marker: corrupt, the decoder says how
        }
        while i < n && b[i] == 0xFF {
            i += 1; // fill bytes
        }
        if i >= n {
            return short("inside a marker");
        }
        let marker = b[i];
        i += 1;
        match marker {
            0xD9 => return None,
            0x01 | 0xD0..=0xD8 => continue, // standalone markers
            _ => {}
        }
        let Some(len) = b.get(i..i + 2).map(|l| u16::from_be_bytes([l[0], l[1]]) as usize) else {
            return short(&format!("inside the length of segment FF{marker:02X} at offset {}", i - 2));
        };
        if len < 2 {
            return None;
        }
        let end = i + len;
        if end > n {
            return short(&format!("inside segment FF{marker:02X} at offset {} (it declares {len} bytes)", i - 2));
        }
        i = end;
        if marker == 0xDA {
            // Entropy-coded data: up to the next marker other than a stuffed FF00 or a restart.
            loop {
                match b[i.min(n)..].iter().position(|&x| x == 0xFF) {
                    None => return short(&format!("inside the scan data that starts at offset {end}")),
                    Some(k) => i += k,
                }
                match b.get(i + 1) {
                    None => return short(&format!("inside the scan data that starts at offset {end}")),
                    Some(0x00) | Some(0xD0..=0xD7) => i += 2,
                    Some(0xFF) => i += 1,
                    Some(_) => break,
                }
            }
        }
    }
}

/// Walks the PNG chunks to IEND; every chunk (length, type, data, CRC) must be inside the file.
fn png_truncated(b: &[u8]) -> Option<String> {
    let n = b.len();
    let mut i = 8usize;
    loop {
        let Some(h) = b.get(i..i + 8) else {
            return Some(format!("the {n}-byte PNG stream ends at offset {i}, before its IEND chunk"));
        };
        let len = u32::from_be_bytes([h[0], h[1], h[2], h[3]]) as u64;
        let kind = String::from_utf8_lossy(&h[4..8]).into_owned();
        let end = i as u64 + 12 + len;
        if end > n as u64 {
            return Some(format!("the {n}-byte PNG stream ends inside its {kind} chunk at offset {i} (it declares {len} bytes of data), before its IEND chunk"));
        }
        if &h[4..8] == b"IEND" {
            return None;
        }
        i = end as usize;
    }
}

fn image_error(e: image::ImageError, what: &str) -> CliError {
    let code = match &e {
        image::ImageError::Limits(_) => Code::Limit,
        _ => Code::Input,
    };
    CliError::msg(code, format!("{what}: {e}"))
}

/// Read a mask file: grey levels (white = object), any format, resized to `w x h` if needed.
pub fn load_mask(path: &Path, w: u32, h: u32, max_pixels: u64, warnings: &mut Vec<String>) -> CliResult<Vec<f32>> {
    let m = load(path, max_pixels).map_err(|e| CliError { code: e.code, error: e.error.context("mask") })?;
    let (mw, mh) = m.rgba.dimensions();
    // A mask with transparency: alpha is the mask; otherwise luma.
    let grey: GrayImage = if m.has_alpha {
        GrayImage::from_fn(mw, mh, |x, y| image::Luma([m.rgba.get_pixel(x, y)[3]]))
    } else {
        DynamicImage::ImageRgba8(m.rgba).into_luma8()
    };
    let grey = if (mw, mh) != (w, h) {
        let ra = mw as f32 / mh as f32;
        let rb = w as f32 / h as f32;
        if (ra / rb - 1.0).abs() > 0.02 {
            warnings.push(format!(
                "mask {} is {mw}x{mh} but the image is {w}x{h} (different aspect ratio); stretching it to fit",
                path.display()
            ));
        }
        image::imageops::resize(&grey, w, h, FilterType::Triangle)
    } else {
        grey
    };
    Ok(grey.pixels().map(|p| p[0] as f32 / 255.0).collect())
}

/// Estimate the background from the border: the per-channel median colour of a thin frame of pixels,
/// and a distance threshold from the spread of the border's colours. Returns the soft mask (0/1), the
/// colour and the threshold.
pub fn border_mask(img: &RgbaImage) -> (Vec<f32>, [u8; 3], f32) {
    let (w, h) = img.dimensions();
    let band = (w.min(h) / 50).max(1);
    let mut border: Vec<[u8; 3]> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if x < band || y < band || x >= w - band.min(w) || y >= h - band.min(h) {
                let p = img.get_pixel(x, y);
                border.push([p[0], p[1], p[2]]);
            }
        }
    }
    let mut bg = [0u8; 3];
    for (c, slot) in bg.iter_mut().enumerate() {
        let mut v: Vec<u8> = border.iter().map(|p| p[c]).collect();
        v.sort_unstable();
        *slot = v[v.len() / 2];
    }
    let dist = |p: &[u8]| -> f32 {
        let d: f32 = (0..3).map(|c| (p[c] as f32 - bg[c] as f32).powi(2)).sum();
        d.sqrt()
    };
    let mut bd: Vec<f32> = border.iter().map(|p| dist(p)).collect();
    bd.sort_by(|a, b| a.total_cmp(b));
    let p90 = bd[(bd.len() * 9 / 10).min(bd.len() - 1)];
    let threshold = (p90 * 1.5 + 12.0).clamp(24.0, 120.0);
    let mut fg: Vec<bool> = img.pixels().map(|p| dist(&p.0) > threshold).collect();
    clean_mask(&mut fg, w as usize, h as usize);
    (fg.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect(), bg, threshold)
}

/// Label 4-connected components of `value` pixels; returns (labels, sizes, touches-border).
fn components(m: &[bool], w: usize, h: usize, value: bool) -> (Vec<u32>, Vec<usize>, Vec<bool>) {
    const NONE: u32 = u32::MAX;
    let mut label = vec![NONE; m.len()];
    let mut sizes = Vec::new();
    let mut border = Vec::new();
    let mut stack = Vec::new();
    for start in 0..m.len() {
        if m[start] != value || label[start] != NONE {
            continue;
        }
        let id = sizes.len() as u32;
        let (mut n, mut touches) = (0usize, false);
        label[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            n += 1;
            let (x, y) = (i % w, i / w);
            if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                touches = true;
            }
            let mut visit = |j: usize| {
                if m[j] == value && label[j] == NONE {
                    label[j] = id;
                    stack.push(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < w {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - w);
            }
            if y + 1 < h {
                visit(i + w);
            }
        }
        sizes.push(n);
        border.push(touches);
    }
    (label, sizes, border)
}

/// Drop foreground specks (< 0.5 % of the largest component) and fill small enclosed holes
/// (< 0.5 % of the foreground). Large holes stay: they are the topology the model should see.
fn clean_mask(fg: &mut [bool], w: usize, h: usize) {
    let (label, sizes, _) = components(fg, w, h, true);
    let Some(&largest) = sizes.iter().max() else { return };
    let keep: Vec<bool> = sizes.iter().map(|&s| s * 200 >= largest).collect();
    for (p, &l) in fg.iter_mut().zip(&label) {
        if *p && !keep[l as usize] {
            *p = false;
        }
    }
    let area = fg.iter().filter(|&&b| b).count();
    let (label, sizes, border) = components(fg, w, h, false);
    for (p, &l) in fg.iter_mut().zip(&label) {
        if !*p && !border[l as usize] && sizes[l as usize] * 200 < area {
            *p = true;
        }
    }
}

/// Bounding box (x0, y0, x1, y1 exclusive) of mask values >= 0.5.
fn bbox(mask: &[f32], w: u32, h: u32) -> Option<[u32; 4]> {
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0u32, 0u32);
    for y in 0..h {
        for x in 0..w {
            if mask[(y * w + x) as usize] >= 0.5 {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    (x1 > x0 && y1 > y0).then_some([x0, y0, x1, y1])
}

/// Frame `img` for the model: choose the mask, crop and centre, composite, resize to `opts.size`.
pub fn frame(img: &Loaded, mask_file: Option<&Path>, opts: &FramingOptions, max_pixels: u64) -> CliResult<Framed> {
    let (w, h) = img.rgba.dimensions();
    let mut warnings = Vec::new();
    let (mut mask, mut source) = if let Some(p) = mask_file {
        (load_mask(p, w, h, max_pixels, &mut warnings)?, MaskSource::File)
    } else if img.has_alpha {
        (img.rgba.pixels().map(|p| p[3] as f32 / 255.0).collect(), MaskSource::Alpha)
    } else {
        let (m, bg, t) = border_mask(&img.rgba);
        warnings.push(format!(
            "the image has no alpha channel and no --mask was given: estimating the background from the image border \
             (colour #{:02x}{:02x}{:02x}, threshold {t:.0}); the silhouette may be wrong on cluttered photos; pass --mask FILE \
             or an image with transparency for a reliable result",
            bg[0], bg[1], bg[2]
        ));
        (m, MaskSource::BorderEstimate)
    };
    let mut bb = bbox(&mask, w, h);
    let covered = mask.iter().filter(|&&m| m >= 0.5).count() as f64 / (w as f64 * h as f64);
    if source == MaskSource::BorderEstimate && (bb.is_none() || covered > 0.95) {
        warnings.push(if bb.is_none() {
            "no object found against the estimated background; using the whole image".to_string()
        } else {
            "the estimated object covers almost the whole image; using the whole image unmasked".to_string()
        });
        mask = vec![1.0; (w * h) as usize];
        source = MaskSource::None;
        bb = None;
    } else if bb.is_none() {
        return Err(CliError::msg(
            Code::Input,
            format!("the {} mask is empty: no pixel belongs to the object", source.name()),
        ));
    }
    // The square crop (source pixels).
    let (cx, cy, side) = match (opts.crop, bb) {
        (true, Some([x0, y0, x1, y1])) => {
            let ext = (x1 - x0).max(y1 - y0) as f32;
            ((x0 + x1) as f32 / 2.0, (y0 + y1) as f32 / 2.0, (ext / opts.fill).max(1.0))
        }
        _ => (w as f32 / 2.0, h as f32 / 2.0, w.max(h) as f32),
    };
    let (sx, sy) = (cx - side / 2.0, cy - side / 2.0);
    // Part of the crop inside the image.
    let ix0 = sx.floor().max(0.0) as u32;
    let iy0 = sy.floor().max(0.0) as u32;
    let ix1 = ((sx + side).ceil().max(0.0) as u32).min(w);
    let iy1 = ((sy + side).ceil().max(0.0) as u32).min(h);
    let bg = opts.background;
    let mut part = RgbImage::new((ix1 - ix0).max(1), (iy1 - iy0).max(1));
    for y in iy0..iy1 {
        for x in ix0..ix1 {
            let p = img.rgba.get_pixel(x, y);
            let m = mask[(y * w + x) as usize].clamp(0.0, 1.0);
            let px = [0, 1, 2].map(|c| (p[c] as f32 * m + bg[c] as f32 * (1.0 - m)).round().clamp(0.0, 255.0) as u8);
            part.put_pixel(x - ix0, y - iy0, image::Rgb(px));
        }
    }
    let n = opts.size;
    let scale = n as f32 / side;
    let pw = (((ix1 - ix0) as f32 * scale).round() as u32).clamp(1, n);
    let ph = (((iy1 - iy0) as f32 * scale).round() as u32).clamp(1, n);
    let part = image::imageops::resize(&part, pw, ph, FilterType::Triangle);
    let mut out = RgbImage::from_pixel(n, n, image::Rgb(bg));
    let ox = (((ix0 as f32 - sx) * scale).round() as i64).clamp(0, (n - pw) as i64);
    let oy = (((iy0 as f32 - sy) * scale).round() as i64).clamp(0, (n - ph) as i64);
    image::imageops::replace(&mut out, &part, ox, oy);
    Ok(Framed { rgb: out, mask_source: source, crop: [sx, sy, side], bbox: bb, source_size: [w, h], warnings })
}

#[cfg(test)]
mod golden;

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(w: u32, h: u32, cx: f32, cy: f32, r: f32, alpha: bool) -> RgbaImage {
        RgbaImage::from_fn(w, h, |x, y| {
            let inside = (x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2) < r * r;
            match (inside, alpha) {
                (true, _) => image::Rgba([200, 40, 40, 255]),
                (false, true) => image::Rgba([0, 0, 0, 0]),
                (false, false) => image::Rgba([250, 250, 250, 255]),
            }
        })
    }

    fn opts() -> FramingOptions {
        FramingOptions { fill: 0.7, crop: true, background: [255, 255, 255], size: 64 }
    }

    fn extent(img: &RgbImage) -> (u32, u32, u32, u32) {
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for (x, y, p) in img.enumerate_pixels() {
            if p[1] < 128 {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
        (x0, y0, x1, y1)
    }

    #[test]
    fn off_centre_object_is_centred_at_the_fill_fraction() {
        for alpha in [true, false] {
            let img = disc(300, 200, 60.0, 150.0, 30.0, alpha);
            let loaded = Loaded { has_alpha: alpha, rgba: img };
            let f = frame(&loaded, None, &opts(), u64::MAX).unwrap();
            assert_eq!(f.mask_source, if alpha { MaskSource::Alpha } else { MaskSource::BorderEstimate });
            assert_eq!(f.warnings.is_empty(), alpha);
            let (x0, y0, x1, y1) = extent(&f.rgb);
            let ext = (x1 - x0).max(y1 - y0) as f32 / 64.0;
            assert!((ext - 0.7).abs() < 0.05, "extent {ext}");
            let c = ((x0 + x1) as f32 / 2.0, (y0 + y1) as f32 / 2.0);
            assert!((c.0 - 32.0).abs() <= 1.5 && (c.1 - 32.0).abs() <= 1.5, "centre {c:?}");
            // Outside the object: the model's background.
            assert_eq!(f.rgb.get_pixel(0, 0).0, [255, 255, 255]);
        }
    }

    #[test]
    fn holes_stay_and_specks_go() {
        let mut m = vec![false; 100 * 100];
        for y in 20..80 {
            for x in 20..80 {
                let hole = (40..60).contains(&x) && (40..60).contains(&y);
                m[y * 100 + x] = !hole;
            }
        }
        m[5 * 100 + 5] = true; // speck
        m[25 * 100 + 25] = false; // pin hole
        clean_mask(&mut m, 100, 100);
        assert!(!m[505]);
        assert!(m[25 * 100 + 25]);
        assert!(!m[50 * 100 + 50], "the large hole is kept");
    }

    #[test]
    fn header_limit_is_checked_before_decoding() {
        // A PNG signature + IHDR of 30000x30000 and nothing else.
        let png = crate::test_png_header(30000, 30000);
        let e = decode(&png, 1 << 26).unwrap_err();
        assert_eq!(e.code, Code::Limit, "{e}");
        assert!(e.to_string().contains("30000x30000"));
    }

    #[test]
    fn the_engines_pixel_limit_holds_whatever_max_pixels_says() {
        let png = crate::test_png_header(60000, 60000);
        for limit in [MAX_PIXELS + 1, 1 << 40, u64::MAX] {
            let e = decode(&png, limit).unwrap_err();
            assert_eq!(e.code, Code::Limit, "{e}");
            assert!(e.to_string().contains(&format!("above the limit of {MAX_PIXELS}")), "{e}");
            let (applied, warning) = pixel_limit(limit);
            assert_eq!(applied, MAX_PIXELS);
            assert!(warning.is_some_and(|w| w.contains("--max-pixels")));
        }
        assert_eq!(pixel_limit(MAX_PIXELS), (MAX_PIXELS, None));
        assert_eq!(pixel_limit(1000), (1000, None));
        assert!(alloc_budget(u64::MAX) <= MAX_PIXELS * 16 + (256 << 20));
    }

    #[test]
    fn tga_is_recognised_by_name_only() {
        let img = RgbaImage::from_fn(20, 10, |x, y| image::Rgba([(x * 10) as u8, (y * 20) as u8, 7, 200]));
        let mut tga = Vec::new();
        img.write_to(&mut Cursor::new(&mut tga), image::ImageFormat::Tga).unwrap();
        let e = decode(&tga, u64::MAX).unwrap_err();
        assert_eq!(e.code, Code::Input, "{e}");
        for name in ["a.tga", "B.TGA", "dir.x/c.Tga"] {
            let d = decode_named(&tga, u64::MAX, Some(Path::new(name))).unwrap();
            assert_eq!(d.rgba, img, "{name}");
        }
        assert!(decode_named(&tga, u64::MAX, Some(Path::new("a.tga.png"))).is_err());
        // A PNG named .tga is still a PNG.
        let mut png = Vec::new();
        img.write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
        assert_eq!(decode_named(&png, u64::MAX, Some(Path::new("p.tga"))).unwrap().rgba, img);
    }

    #[test]
    fn truncated_jpeg_and_png_are_input_errors() {
        let img = RgbImage::from_fn(64, 48, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, 90]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90).encode_image(&img).unwrap();
        let mut png = Vec::new();
        img.write_to(&mut Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
        assert!(decode(&jpeg, u64::MAX).is_ok());
        assert!(decode(&png, u64::MAX).is_ok());
        // Trailing bytes after the end marker are not truncation.
        let mut trailer = jpeg.clone();
        trailer.extend_from_slice(b"camera trailer");
        assert!(decode(&trailer, u64::MAX).is_ok());
        for (name, full) in [("jpeg", &jpeg), ("png", &png)] {
            for cut in [full.len() / 3, full.len() / 2, full.len() - 1] {
                let e = decode(&full[..cut], u64::MAX).unwrap_err();
                assert_eq!(e.code, Code::Input, "{name} cut at {cut}: {e}");
            }
            let e = decode(&full[..full.len() / 2], u64::MAX).unwrap_err();
            assert!(e.to_string().contains("truncated"), "{name}: {e}");
        }
    }

    #[test]
    fn exif_orientation_is_applied() {
        // A 40x20 JPEG, left half red, with an EXIF APP1 segment "orientation 6" (rotate 90 CW).
        let img = RgbImage::from_fn(40, 20, |x, _| if x < 20 { image::Rgb([255, 0, 0]) } else { image::Rgb([0, 0, 255]) });
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95).encode_image(&img).unwrap();
        let tiff: &[u8] = &[b'I', b'I', 0x2A, 0, 8, 0, 0, 0, 1, 0, 0x12, 0x01, 3, 0, 1, 0, 0, 0, 6, 0, 0, 0, 0, 0, 0, 0];
        let mut app1 = b"Exif\0\0".to_vec();
        app1.extend_from_slice(tiff);
        let mut with_exif = jpeg[..2].to_vec();
        with_exif.extend_from_slice(&[0xFF, 0xE1]);
        with_exif.extend_from_slice(&((app1.len() + 2) as u16).to_be_bytes());
        with_exif.extend_from_slice(&app1);
        with_exif.extend_from_slice(&jpeg[2..]);
        assert_eq!(decode(&jpeg, u64::MAX).unwrap().rgba.dimensions(), (40, 20));
        let d = decode(&with_exif, u64::MAX).unwrap();
        assert_eq!(d.rgba.dimensions(), (20, 40), "EXIF orientation 6 rotates to portrait");
        // Rotated 90 degrees clockwise: the left (red) half is now the top.
        let top = d.rgba.get_pixel(10, 5);
        assert!(top[0] > 200 && top[2] < 60, "{top:?}");
        assert!(!d.has_alpha);
    }
}
