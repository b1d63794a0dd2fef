//! Reading input images and mask files: files -> pixels. Framing itself (mask choice, crop,
//! centre, composite, resampling) is the core's [`tmnet_lite::framing`], shared with the wasm
//! bindings and the C API, so one photo gives one mesh in every front end.
//!
//! 1. The header is read first and the pixel count checked against the limit *before* any pixel is
//!    decoded (a 30000x30000 header costs a few bytes of I/O, not 3.6 GB).
//! 2. The image is decoded with allocation limits, and its EXIF orientation applied.
//! 3. A `--mask FILE` is decoded to one grey level per pixel (its alpha channel when it has
//!    transparency, luma otherwise) and fitted to the image with the core's
//!    [`framing::resize_mask`].
//! 4. [`frame`] hands the pixels and the mask to [`framing::frame`] and words its warnings for the
//!    command line.

use std::io::Cursor;
use std::path::Path;

use image::{DynamicImage, ImageDecoder, ImageReader, Limits, RgbImage, RgbaImage};
use tmnet_lite::framing::{self, FramingWarning, MaskSource, MaskView};
use tmnet_lite::segment;
use tmnet_lite::ImageView;

use crate::exit::{from_core, CliError, CliResult, Code};
use crate::files;

/// How the input is turned into the model's view: the core's options (`--fill`, `--no-crop`, the
/// model's background and input size).
pub use tmnet_lite::framing::FramingOptions;

/// A decoded, oriented image.
#[derive(Debug)]
pub struct Loaded {
    pub rgba: RgbaImage,
    /// True when the file has an alpha channel with at least one non-opaque pixel.
    pub has_alpha: bool,
}

/// The model's view of one input: the core's [`framing::Framed`] as the CLI reports it.
#[derive(Debug)]
pub struct Framed {
    /// `size x size` RGB, composited onto the background.
    pub rgb: RgbImage,
    pub mask_source: MaskSource,
    /// Square crop in source pixels: x, y (may be negative), side.
    pub crop: [f32; 3],
    /// Silhouette bounding box in source pixels: x0, y0, x1, y1 (exclusive).
    pub bbox: Option<[u32; 4]>,
    /// Object pixels of the source image's mask (every pixel when none was used).
    pub mask_area: u64,
    /// Width and height of the decoded, oriented source image.
    pub source_size: [u32; 2],
    /// Human-readable warnings (also printed).
    pub warnings: Vec<String>,
}

impl Framed {
    /// The `image.mask` name of `--json`: `file` for `--mask FILE`, otherwise the core's
    /// (`alpha`, `border-estimate`, `none`).
    pub fn mask_name(&self) -> &'static str {
        match self.mask_source {
            MaskSource::Given => "file",
            // `box`, `alpha`, `border-estimate`, `none`.
            s => s.as_str(),
        }
    }
}

/// Read an image file: a regular file of at most [`files::IMAGE_LIMIT`] bytes (exit 3, or 4 when
/// it is too large).
fn read_file(path: &Path) -> CliResult<Vec<u8>> {
    tmnet_lite_fsio::read_bounded(path, files::IMAGE_LIMIT).map_err(|e| CliError::msg(files::input_code(&e.kind), format!("{}: {}", path.display(), e.kind)))
}

/// The most pixels an image may have whatever `--max-pixels` says: the engine's own limit
/// ([`tmnet_lite::MAX_PIXELS`], 2^26).
pub const MAX_PIXELS: u64 = tmnet_lite::MAX_PIXELS as u64;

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

/// Read a mask file: one grey level per pixel of the `w x h` image (white = object). A mask with
/// transparency gives its alpha channel, any other its luma; a mask of another size is resized
/// with the core's triangle filter (a warning when the aspect ratio differs).
pub fn load_mask(path: &Path, w: u32, h: u32, max_pixels: u64, warnings: &mut Vec<String>) -> CliResult<Vec<u8>> {
    let m = load(path, max_pixels).map_err(|e| CliError { code: e.code, error: e.error.context("mask") })?;
    let (mw, mh) = m.rgba.dimensions();
    let grey: Vec<u8> = if m.has_alpha { m.rgba.pixels().map(|p| p[3]).collect() } else { DynamicImage::ImageRgba8(m.rgba).into_luma8().into_raw() };
    if (mw, mh) == (w, h) {
        return Ok(grey);
    }
    let ra = mw as f32 / mh as f32;
    let rb = w as f32 / h as f32;
    if (ra / rb - 1.0).abs() > 0.02 {
        warnings.push(format!("mask {} is {mw}x{mh} but the image is {w}x{h} (different aspect ratio); stretching it to fit", path.display()));
    }
    framing::resize_mask(&grey, mw, mh, w, h).map_err(|e| from_core(e, format!("mask {}", path.display())))
}

/// The command-line wording of a framing warning (the border estimate names `--mask FILE`).
fn warning_text(w: &FramingWarning) -> String {
    match w {
        FramingWarning::BorderEstimate { background: b, threshold } => format!(
            "the image has no alpha channel and no --mask was given: estimating the background from the image border \
             (colour #{:02x}{:02x}{:02x}, threshold {threshold:.0}); the silhouette may be wrong on cluttered photos; pass --mask FILE \
             or an image with transparency for a reliable result",
            b[0], b[1], b[2]
        ),
        other => other.to_string(),
    }
}

/// Where the silhouette of one input comes from on the command line.
#[derive(Debug, Clone, Copy)]
pub enum Silhouette<'a> {
    /// `--mask FILE`.
    Mask(&'a Path),
    /// `--box X,Y,W,H` (and `--strokes FILE`).
    Box { rect: [f32; 4], strokes: Option<&'a Path> },
    /// Neither: the image's alpha, else the border estimate.
    Auto,
}

/// Read a `--strokes` file as the core's stroke values, fitted to the `w x h` image like a mask:
/// white (luma >= 192) object, black (luma < 64) background, anything else (and transparent
/// pixels) no stroke.
pub fn load_strokes(path: &Path, w: u32, h: u32, max_pixels: u64, warnings: &mut Vec<String>) -> CliResult<Vec<u8>> {
    let m = load(path, max_pixels).map_err(|e| CliError { code: e.code, error: e.error.context("strokes") })?;
    let (mw, mh) = m.rgba.dimensions();
    let class = |p: &image::Rgba<u8>| {
        let luma = (p[0] as u32 * 299 + p[1] as u32 * 587 + p[2] as u32 * 114) / 1000;
        match (p[3] >= 128, luma) {
            (true, l) if l >= 192 => segment::STROKE_OBJECT,
            (true, l) if l < 64 => segment::STROKE_BACKGROUND,
            _ => segment::STROKE_NONE,
        }
    };
    // Object and background as two planes (255 where stroked), resized like masks, then merged:
    // a pixel is stroked where exactly one plane is at least half on after resizing.
    let plane = |c: u8| -> Vec<u8> { m.rgba.pixels().map(|p| if class(p) == c { 255 } else { 0 }).collect() };
    let (obj, bg) = (plane(segment::STROKE_OBJECT), plane(segment::STROKE_BACKGROUND));
    let (obj, bg) = if (mw, mh) == (w, h) {
        (obj, bg)
    } else {
        if ((mw as f32 / mh as f32) / (w as f32 / h as f32) - 1.0).abs() > 0.02 {
            warnings.push(format!("strokes {} are {mw}x{mh} but the image is {w}x{h} (different aspect ratio); stretching them to fit", path.display()));
        }
        let fit = |v: &[u8]| framing::resize_mask(v, mw, mh, w, h).map_err(|e| from_core(e, format!("strokes {}", path.display())));
        (fit(&obj)?, fit(&bg)?)
    };
    Ok(obj
        .iter()
        .zip(&bg)
        .map(|(&o, &b)| match (o >= 128, b >= 128) {
            (true, false) => segment::STROKE_OBJECT,
            (false, true) => segment::STROKE_BACKGROUND,
            _ => segment::STROKE_NONE,
        })
        .collect())
}

/// Frame `img` for the model with the core's framing: with a box, [`framing::frame_prompt`]
/// (GrabCut inside the box, with the strokes); otherwise [`framing::frame`] with the mask file,
/// else the image's non-opaque alpha, else the border estimate. Crop and centre, composite,
/// resize to `opts.size`. An empty mask is an input error (exit 3); a box outside the image a
/// usage error (exit 2).
pub fn frame(img: &Loaded, silhouette: Silhouette<'_>, opts: &FramingOptions, max_pixels: u64) -> CliResult<Framed> {
    let (w, h) = img.rgba.dimensions();
    let mut warnings = Vec::new();
    let view = ImageView::rgba(img.rgba.as_raw(), w as usize, h as usize);
    let f = match silhouette {
        Silhouette::Box { rect: [x, y, bw, bh], strokes } => {
            let strokes = strokes.map(|p| load_strokes(p, w, h, max_pixels, &mut warnings)).transpose()?;
            let mut prompt = segment::Prompt::new(segment::Rect::new(x, y, bw, bh));
            if let Some(s) = strokes.as_deref() {
                prompt = prompt.with_strokes(s);
            }
            framing::frame_prompt(&view, &prompt, &segment::SegmentOptions::default(), opts)
                .map_err(|e| from_core(e, format!("--box {x},{y},{bw},{bh} on the {w}x{h} image")))?
                .0
        }
        Silhouette::Mask(p) => {
            let mask = load_mask(p, w, h, max_pixels, &mut warnings)?;
            framing::frame(&view, Some(MaskView::U8(&mask)), opts).map_err(|e| from_core(e, format!("mask {}", p.display())))?
        }
        Silhouette::Auto => framing::frame(&view, None, opts).map_err(|e| from_core(e, "framing"))?,
    };
    warnings.extend(f.warnings.iter().map(warning_text));
    let rgb = RgbImage::from_raw(f.size, f.size, f.rgb).expect("the core frames size x size RGB8 pixels");
    Ok(Framed { rgb, mask_source: f.mask_source, crop: f.crop, bbox: f.bbox, mask_area: f.mask_area, source_size: f.source_size, warnings })
}

#[cfg(test)]
mod golden;

#[cfg(test)]
mod tests {
    use super::*;

    /// The framing is the core's (tested there and by `golden`); the CLI adds its wording, the
    /// `file` mask name and exit 3 for an empty mask file.
    #[test]
    fn the_cli_words_the_core_framing() {
        let disc = |alpha: bool| {
            RgbaImage::from_fn(120, 80, |x, y| {
                let inside = (x as f32 - 40.0).powi(2) + (y as f32 - 50.0).powi(2) < 400.0;
                match (inside, alpha) {
                    (true, _) => image::Rgba([200, 40, 40, 255]),
                    (false, true) => image::Rgba([0, 0, 0, 0]),
                    (false, false) => image::Rgba([250, 250, 250, 255]),
                }
            })
        };
        let opts = FramingOptions { fill: 0.7, crop: true, background: [255, 255, 255], size: 64 };
        let opaque = Loaded { rgba: disc(false), has_alpha: false };
        let f = frame(&opaque, Silhouette::Auto, &opts, u64::MAX).unwrap();
        assert_eq!((f.mask_name(), f.warnings.len()), ("border-estimate", 1));
        assert!(f.warnings[0].contains("--mask FILE"), "{:?}", f.warnings);
        let alpha = Loaded { rgba: disc(true), has_alpha: true };
        assert_eq!(frame(&alpha, Silhouette::Auto, &opts, u64::MAX).unwrap().mask_name(), "alpha");
        let dir = std::env::temp_dir().join(format!("tmnet-imageio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (full, empty) = (dir.join("full.png"), dir.join("empty.png"));
        image::GrayImage::from_pixel(60, 40, image::Luma([255])).save(&full).unwrap();
        image::GrayImage::from_pixel(120, 80, image::Luma([0])).save(&empty).unwrap();
        let f = frame(&opaque, Silhouette::Mask(&full), &opts, u64::MAX).unwrap();
        assert_eq!((f.mask_name(), f.bbox, f.warnings.is_empty()), ("file", Some([0, 0, 120, 80]), true));
        let e = frame(&opaque, Silhouette::Mask(&empty), &opts, u64::MAX).unwrap_err();
        assert_eq!(e.code, Code::Input, "{e}");
        assert!(e.to_string().contains("empty.png") && e.to_string().contains("empty"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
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
