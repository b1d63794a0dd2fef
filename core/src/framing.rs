//! Framing: a decoded photo -> the square view of the object the model was trained on.
//!
//! The model was trained on renders with the object centred and its larger silhouette extent
//! covering about 60-80 % of the frame, on the model's background colour. A photo is framed the
//! same way before it is reconstructed ([`frame`]), in every front end (the CLI, the wasm bindings,
//! the C API), so that one photo gives one mesh everywhere:
//!
//! 1. **Mask.** The object's silhouette comes from, in order: the mask the caller gives
//!    ([`MaskSource::Given`]), the image's alpha channel when some pixel is not opaque
//!    ([`MaskSource::Alpha`]), or an estimate from the border colour ([`MaskSource::BorderEstimate`],
//!    with a [`FramingWarning::BorderEstimate`]): the per-channel median of a thin frame of border
//!    pixels is the background, pixels farther from it than a threshold (from the border's colour
//!    spread) are the object, specks are removed and pin holes filled; large holes stay, they are the
//!    topology the model should see. When the estimate finds nothing or almost everything, the whole
//!    image is used unmasked ([`MaskSource::None`]). [`frame_prompt`] takes a box around the
//!    object (and optional strokes) instead and cuts the silhouette out with
//!    [`segment::grabcut`] ([`MaskSource::Box`]).
//! 2. **Crop.** A square around the bounding box of the mask (values >= 0.5) whose side is the box's
//!    larger side divided by [`FramingOptions::fill`], centred on the box; with
//!    [`FramingOptions::crop`] off, the whole image padded to a square. Parts of the square outside
//!    the image are background.
//! 3. **Composite.** Each pixel of the crop is blended onto the background by its mask value,
//!    `rgb * m + background * (1 - m)`, rounded; the image's own alpha is not used otherwise.
//!    (Partially transparent pixels are *composited*, where the trainers' preprocessing,
//!    `preprocess::AlphaMode::Straight`, keeps their straight colour: see
//!    `docs/framing.md` for why.)
//! 4. **Resample** the crop to [`FramingOptions::size`] with a separable triangle filter in `f32`
//!    (the arithmetic of the `image` crate's `resize(.., FilterType::Triangle)`, which the CLI used
//!    before this module existed: the bytes are the same) and place it on the background.
//!
//! Pixel-level only: decoding, EXIF orientation and reading files belong to the front ends. Bad
//! input is a typed [`Error`](crate::Error) (never a panic): [`ErrorKind::InvalidImage`]
//! (geometry), [`ErrorKind::InvalidMask`] (wrong length, non-finite values, no object pixel),
//! [`ErrorKind::InvalidOptions`] (fill, size), [`ErrorKind::LimitExceeded`] (pixels).
//!
//! [`ErrorKind::InvalidImage`]: crate::ErrorKind::InvalidImage
//! [`ErrorKind::InvalidMask`]: crate::ErrorKind::InvalidMask
//! [`ErrorKind::InvalidOptions`]: crate::ErrorKind::InvalidOptions
//! [`ErrorKind::LimitExceeded`]: crate::ErrorKind::LimitExceeded

use alloc::vec::Vec;
use core::fmt;

use crate::config::ModelConfig;
use crate::error::{bail, try_collect, try_push, try_to_vec, try_vec, try_with_capacity, Result};
use crate::preprocess::{ImageView, PixelFormat};
use crate::segment;

/// Default [`FramingOptions::fill`]: the object's larger side covers 70 % of the frame.
pub const DEFAULT_FILL: f32 = 0.7;
/// [`FramingOptions::fill`] must be above this (and at most 1).
pub const MIN_FILL: f32 = 0.05;
/// Largest [`FramingOptions::size`] (the engine's largest model input).
pub const MAX_SIZE: u32 = 4096;

/// How an image is framed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramingOptions {
    /// The object's larger bounding-box side as a fraction of the frame, in
    /// `(`[`MIN_FILL`]`, 1]`; default [`DEFAULT_FILL`].
    pub fill: f32,
    /// Crop and centre on the object (default). Off: the whole image, padded to a square.
    pub crop: bool,
    /// Colour outside the object and outside the image: the model's background.
    pub background: [u8; 3],
    /// Side of the framed image in pixels, 1..=[`MAX_SIZE`]: the model's input size.
    pub size: u32,
}

impl FramingOptions {
    /// The defaults for a model: [`DEFAULT_FILL`], crop on, the model's background and input size.
    pub fn for_model(cfg: &ModelConfig) -> Self {
        FramingOptions { fill: DEFAULT_FILL, crop: true, background: cfg.background, size: cfg.input_size.min(u32::MAX as usize) as u32 }
    }

    /// Check the ranges; every error says which option is wrong.
    pub fn validate(&self) -> Result<()> {
        // NaN fails both comparisons.
        if !(self.fill > MIN_FILL && self.fill <= 1.0) {
            bail!(InvalidOptions, "framing fill {} is out of range: it must be above {MIN_FILL} and at most 1", self.fill);
        }
        if self.size == 0 || self.size > MAX_SIZE {
            bail!(InvalidOptions, "framing size {} is out of range 1..={MAX_SIZE}", self.size);
        }
        Ok(())
    }
}

/// A caller's mask: one value per pixel of the image, row-major, tightly packed (`width * height`
/// values, no stride). Larger is more object: `U8` 255 and `F32` 1.0 are object, 0 background;
/// values in between blend; a pixel belongs to the bounding box from 0.5 (128 / 255 in `U8`).
#[derive(Debug, Clone, Copy)]
pub enum MaskView<'a> {
    /// 0..=255 per pixel (value / 255).
    U8(&'a [u8]),
    /// Finite values per pixel, clamped to [0, 1] when compositing.
    F32(&'a [f32]),
}

impl MaskView<'_> {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            MaskView::U8(m) => m.len(),
            MaskView::F32(m) => m.len(),
        }
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Where the silhouette came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MaskSource {
    /// The caller's mask ([`MaskView`]).
    Given,
    /// The image's alpha channel (some pixel is not opaque).
    Alpha,
    /// Estimated from the colour of the image border.
    BorderEstimate,
    /// No usable silhouette: the whole image is the object.
    None,
    /// Cut out of the image from a box around the object (and optional strokes) by
    /// [`crate::segment::grabcut`] ([`frame_prompt`]).
    Box,
}

impl MaskSource {
    /// A short, stable, lower-case name: `given`, `alpha`, `border-estimate`, `none`, `box`.
    pub fn as_str(self) -> &'static str {
        match self {
            MaskSource::Box => "box",
            MaskSource::Given => "given",
            MaskSource::Alpha => "alpha",
            MaskSource::BorderEstimate => "border-estimate",
            MaskSource::None => "none",
        }
    }
}

/// Something the caller should know about a framing that succeeded.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum FramingWarning {
    /// No mask was given and the image is opaque: the silhouette was estimated from the border,
    /// which is unreliable on cluttered photos.
    BorderEstimate {
        /// The estimated background colour (median of the border).
        background: [u8; 3],
        /// Colour distance above which a pixel is object.
        threshold: f32,
    },
    /// The border estimate found no object: the whole image was used.
    NoObjectFound,
    /// The border estimate covered more than 95 % of the image: the whole image was used unmasked.
    ObjectCoversImage,
}

impl FramingWarning {
    /// A short, stable, lower-case name: `border-estimate`, `no-object-found`,
    /// `object-covers-image`.
    pub fn as_str(&self) -> &'static str {
        match self {
            FramingWarning::BorderEstimate { .. } => "border-estimate",
            FramingWarning::NoObjectFound => "no-object-found",
            FramingWarning::ObjectCoversImage => "object-covers-image",
        }
    }
}

impl fmt::Display for FramingWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FramingWarning::BorderEstimate { background: b, threshold } => write!(
                f,
                "no mask was given and the image is opaque: the background was estimated from the image border (colour \
                 #{:02x}{:02x}{:02x}, threshold {threshold:.0}); the silhouette may be wrong on cluttered photos: give a \
                 mask or an image with transparency for a reliable result",
                b[0], b[1], b[2]
            ),
            FramingWarning::NoObjectFound => f.write_str("no object found against the estimated background; using the whole image"),
            FramingWarning::ObjectCoversImage => f.write_str("the estimated object covers almost the whole image; using the whole image unmasked"),
        }
    }
}

/// The model's view of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct Framed {
    /// `size x size` packed RGB8, composited onto the background.
    pub rgb: Vec<u8>,
    /// Side in pixels.
    pub size: u32,
    /// Where the silhouette came from.
    pub mask_source: MaskSource,
    /// The square crop in source pixels: x, y (may be negative), side.
    pub crop: [f32; 3],
    /// The silhouette's bounding box in source pixels: x0, y0, x1, y1 (exclusive); `None` when the
    /// whole image was used ([`MaskSource::None`]).
    pub bbox: Option<[u32; 4]>,
    /// Object pixels of the source image (mask value >= 0.5; every pixel for
    /// [`MaskSource::None`]).
    pub mask_area: u64,
    /// Width and height of the source image.
    pub source_size: [u32; 2],
    /// What the caller should know, in the order it happened.
    pub warnings: Vec<FramingWarning>,
}

impl Framed {
    /// The framed pixels as an engine input.
    pub fn view(&self) -> ImageView<'_> {
        ImageView::rgb(&self.rgb, self.size as usize, self.size as usize)
    }
}

/// Frame `image` for the model (see the module documentation): choose the mask (`mask`, else a
/// non-opaque alpha channel, else the border estimate), crop and centre, composite onto
/// `opts.background`, resample to `opts.size`.
pub fn frame(image: &ImageView<'_>, mask: Option<MaskView<'_>>, opts: &FramingOptions) -> Result<Framed> {
    opts.validate()?;
    image.validate()?;
    let src = Source::new(image);
    let (w, h) = (src.w, src.h);
    let n_px = w as usize * h as usize;
    let mut warnings = Vec::new();
    let (mut mask, mut source): (Vec<f32>, MaskSource) = match mask {
        Some(m) => {
            if m.len() != n_px {
                bail!(InvalidMask, "the mask has {} values, the {w}x{h} image needs one per pixel ({n_px})", m.len());
            }
            let v: Vec<f32> = match m {
                MaskView::U8(m) => try_collect(m.iter().map(|&v| v as f32 / 255.0), MASK)?,
                MaskView::F32(m) => {
                    if let Some(i) = m.iter().position(|v| !v.is_finite()) {
                        bail!(InvalidMask, "mask value {} at pixel ({}, {}) is not finite", m[i], i % w as usize, i / w as usize);
                    }
                    try_to_vec(m, MASK)?
                }
            };
            (v, MaskSource::Given)
        }
        None if src.has_alpha() => {
            let mut v = try_with_capacity(n_px, MASK)?;
            for y in 0..h {
                for x in 0..w {
                    v.push(src.px(x, y)[3] as f32 / 255.0);
                }
            }
            (v, MaskSource::Alpha)
        }
        None => {
            let (m, background, threshold) = border_mask(&src)?;
            warnings.push(FramingWarning::BorderEstimate { background, threshold });
            (m, MaskSource::BorderEstimate)
        }
    };
    let mut bb = bbox(&mask, w, h);
    let mut area = mask.iter().filter(|&&m| m >= 0.5).count() as u64;
    let covered = area as f64 / (w as f64 * h as f64);
    if source == MaskSource::BorderEstimate && (bb.is_none() || covered > 0.95) {
        warnings.push(if bb.is_none() { FramingWarning::NoObjectFound } else { FramingWarning::ObjectCoversImage });
        mask = try_vec(n_px, 1.0, MASK)?;
        source = MaskSource::None;
        bb = None;
        area = n_px as u64;
    } else if bb.is_none() {
        bail!(InvalidMask, "the {} mask is empty: no pixel belongs to the object", source.as_str());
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
    // The part of the crop inside the image.
    let ix0 = libm::floorf(sx).max(0.0) as u32;
    let iy0 = libm::floorf(sy).max(0.0) as u32;
    let ix1 = (libm::ceilf(sx + side).max(0.0) as u32).min(w);
    let iy1 = (libm::ceilf(sy + side).max(0.0) as u32).min(h);
    let (iw, ih) = (ix1.saturating_sub(ix0), iy1.saturating_sub(iy0));
    let bg = opts.background;
    let (partw, parth) = (iw.max(1), ih.max(1));
    let mut part = try_vec(partw as usize * parth as usize * 3, 0u8, "the framing's composited crop")?;
    for y in iy0..iy1 {
        for x in ix0..ix1 {
            let p = src.px(x, y);
            let m = mask[(y * w + x) as usize].clamp(0.0, 1.0);
            let o = ((y - iy0) as usize * partw as usize + (x - ix0) as usize) * 3;
            for c in 0..3 {
                part[o + c] = libm::roundf(p[c] as f32 * m + bg[c] as f32 * (1.0 - m)).clamp(0.0, 255.0) as u8;
            }
        }
    }
    drop(mask);
    let n = opts.size;
    let scale = n as f32 / side;
    let pw = (libm::roundf(iw as f32 * scale) as u32).clamp(1, n);
    let ph = (libm::roundf(ih as f32 * scale) as u32).clamp(1, n);
    let part = resize_triangle(&part, 3, partw, parth, pw, ph)?;
    let mut out = try_with_capacity(n as usize * n as usize * 3, "the framed image")?;
    for _ in 0..n as usize * n as usize {
        out.extend_from_slice(&bg);
    }
    let ox = (libm::roundf((ix0 as f32 - sx) * scale) as i64).clamp(0, (n - pw) as i64) as usize;
    let oy = (libm::roundf((iy0 as f32 - sy) * scale) as i64).clamp(0, (n - ph) as i64) as usize;
    let row = pw as usize * 3;
    for y in 0..ph as usize {
        let d = ((oy + y) * n as usize + ox) * 3;
        out[d..d + row].copy_from_slice(&part[y * row..(y + 1) * row]);
    }
    Ok(Framed { rgb: out, size: n, mask_source: source, crop: [sx, sy, side], bbox: bb, mask_area: area, source_size: [w, h], warnings })
}

/// Frame `image` for the model with the silhouette cut out from a box around the object (and the
/// user's strokes, when given) by [`segment::grabcut`]: the box path of every front end, so that
/// one photo and one box give one mesh in the CLI, the browser and from C. Returns the framing
/// (its [`Framed::mask_source`] is [`MaskSource::Box`]) and the segmentation (the mask, to show
/// the user the cut-out).
///
/// Errors: those of [`segment::grabcut`] (the box or the strokes:
/// [`ErrorKind::InvalidPrompt`](crate::ErrorKind::InvalidPrompt)) and of [`frame`]; a cut that
/// keeps no pixel is an [`ErrorKind::InvalidMask`](crate::ErrorKind::InvalidMask) error that says so.
pub fn frame_prompt(image: &ImageView<'_>, prompt: &segment::Prompt<'_>, seg: &segment::SegmentOptions, opts: &FramingOptions) -> Result<(Framed, segment::Segmentation)> {
    opts.validate()?;
    let cut = segment::grabcut(image, prompt, seg)?;
    if cut.area() == 0 {
        let [x0, y0, x1, y1] = cut.rect;
        bail!(InvalidMask, "the cut inside the box [{x0}, {y0}, {x1}, {y1}) kept no pixel: draw the box closer around the object or mark it with an object stroke");
    }
    let mut framed = frame(image, Some(cut.mask()), opts)?;
    framed.mask_source = MaskSource::Box;
    Ok((framed, cut))
}

/// Resize a one-channel mask (`w x h` values, row-major) to `out_w x out_h` with the same
/// triangle filter as the framing's resampling (the `image` crate's `resize(..,
/// FilterType::Triangle)` on a grey image: the CLI uses it to fit a mask file to its image).
pub fn resize_mask(mask: &[u8], w: u32, h: u32, out_w: u32, out_h: u32) -> Result<Vec<u8>> {
    let (pixels, out_pixels) = (w as usize * h as usize, out_w as usize * out_h as usize);
    if pixels == 0 || out_pixels == 0 {
        bail!(InvalidMask, "cannot resize a {w}x{h} mask to {out_w}x{out_h}: sizes must be positive");
    }
    if pixels > crate::preprocess::MAX_PIXELS || out_pixels > crate::preprocess::MAX_PIXELS {
        bail!(LimitExceeded, "cannot resize a {w}x{h} mask to {out_w}x{out_h}: above the limit of {} pixels", crate::preprocess::MAX_PIXELS);
    }
    if mask.len() != pixels {
        bail!(InvalidMask, "the mask has {} values, a {w}x{h} mask has {pixels}", mask.len());
    }
    resize_triangle(mask, 1, w, h, out_w, out_h)
}

/// What the framing's mask buffers are called in an out-of-memory error.
const MASK: &str = "the framing's mask";

/// Pixels of a validated [`ImageView`], read in place (no copy of the image).
struct Source<'a> {
    view: &'a ImageView<'a>,
    w: u32,
    h: u32,
    channels: usize,
}

impl<'a> Source<'a> {
    fn new(view: &'a ImageView<'a>) -> Self {
        // Validated: width * height <= MAX_PIXELS (2^26), so both fit u32.
        Source { view, w: view.width as u32, h: view.height as u32, channels: view.format.channels() }
    }

    /// Pixel (x, y): 3 or 4 bytes.
    #[inline]
    fn px(&self, x: u32, y: u32) -> &'a [u8] {
        let o = y as usize * self.view.stride + x as usize * self.channels;
        &self.view.data[o..o + self.channels]
    }

    /// True when the image has an alpha channel with at least one pixel below 255.
    fn has_alpha(&self) -> bool {
        self.view.format == PixelFormat::Rgba8 && (0..self.h).any(|y| (0..self.w).any(|x| self.px(x, y)[3] < 255))
    }
}

/// Estimate the background from the border: the per-channel median colour of a thin frame of
/// pixels, and a distance threshold from the spread of the border's colours. Returns the mask
/// (0 / 1, cleaned), the colour and the threshold.
fn border_mask(img: &Source<'_>) -> Result<(Vec<f32>, [u8; 3], f32)> {
    let (w, h) = (img.w, img.h);
    let band = (w.min(h) / 50).max(1);
    // The frame's pixels: all but the inner rectangle (columns band..w - band, rows likewise).
    let inner = |n: u32| (n - band.min(n)).saturating_sub(band) as usize;
    let framed = w as usize * h as usize - inner(w) * inner(h);
    let mut border: Vec<[u8; 3]> = try_with_capacity(framed, "the framing's border sample")?;
    for y in 0..h {
        for x in 0..w {
            if x < band || y < band || x >= w - band.min(w) || y >= h - band.min(h) {
                let p = img.px(x, y);
                border.push([p[0], p[1], p[2]]);
            }
        }
    }
    debug_assert_eq!(border.len(), framed, "the frame's pixel count");
    let mut bg = [0u8; 3];
    for (c, slot) in bg.iter_mut().enumerate() {
        let mut v: Vec<u8> = try_collect(border.iter().map(|p| p[c]), "the framing's border sample")?;
        v.sort_unstable();
        *slot = v[v.len() / 2];
    }
    let dist = |p: &[u8]| -> f32 {
        let sq = |c: usize| {
            let d = p[c] as f32 - bg[c] as f32;
            d * d
        };
        libm::sqrtf(sq(0) + sq(1) + sq(2))
    };
    let mut bd: Vec<f32> = try_collect(border.iter().map(|p| dist(p)), "the framing's border sample")?;
    drop(border);
    // Unstable: it sorts in place without a buffer, and values equal under `total_cmp` have the
    // same bits, so the order is that of a stable sort.
    bd.sort_unstable_by(|a, b| a.total_cmp(b));
    let p90 = bd[(bd.len() * 9 / 10).min(bd.len() - 1)];
    let threshold = (p90 * 1.5 + 12.0).clamp(24.0, 120.0);
    let mut fg = try_with_capacity(w as usize * h as usize, MASK)?;
    for y in 0..h {
        for x in 0..w {
            fg.push(dist(img.px(x, y)) > threshold);
        }
    }
    clean_mask(&mut fg, w as usize, h as usize)?;
    Ok((try_collect(fg.iter().map(|&b| if b { 1.0 } else { 0.0 }), MASK)?, bg, threshold))
}

/// Label the 4-connected components of the pixels equal to `value`; returns (labels, sizes,
/// touches-border).
fn components(m: &[bool], w: usize, h: usize, value: bool) -> Result<(Vec<u32>, Vec<usize>, Vec<bool>)> {
    const NONE: u32 = u32::MAX;
    const WHAT: &str = "the framing's mask components";
    let mut label = try_vec(m.len(), NONE, WHAT)?;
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
        try_push(&mut stack, start, WHAT)?;
        while let Some(i) = stack.pop() {
            n += 1;
            let (x, y) = (i % w, i / w);
            if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                touches = true;
            }
            let mut visit = |j: usize| -> Result<()> {
                if m[j] == value && label[j] == NONE {
                    label[j] = id;
                    try_push(&mut stack, j, WHAT)?;
                }
                Ok(())
            };
            if x > 0 {
                visit(i - 1)?;
            }
            if x + 1 < w {
                visit(i + 1)?;
            }
            if y > 0 {
                visit(i - w)?;
            }
            if y + 1 < h {
                visit(i + w)?;
            }
        }
        try_push(&mut sizes, n, WHAT)?;
        try_push(&mut border, touches, WHAT)?;
    }
    Ok((label, sizes, border))
}

/// Drop foreground specks (< 0.5 % of the largest component) and fill small enclosed holes
/// (< 0.5 % of the foreground). Large holes stay: they are the topology the model should see.
fn clean_mask(fg: &mut [bool], w: usize, h: usize) -> Result<()> {
    let (label, sizes, _) = components(fg, w, h, true)?;
    let Some(&largest) = sizes.iter().max() else { return Ok(()) };
    let keep: Vec<bool> = try_collect(sizes.iter().map(|&s| s * 200 >= largest), "the framing's mask components")?;
    for (p, &l) in fg.iter_mut().zip(&label) {
        if *p && !keep[l as usize] {
            *p = false;
        }
    }
    let area = fg.iter().filter(|&&b| b).count();
    let (label, sizes, border) = components(fg, w, h, false)?;
    for (p, &l) in fg.iter_mut().zip(&label) {
        if !*p && !border[l as usize] && sizes[l as usize] * 200 < area {
            *p = true;
        }
    }
    Ok(())
}

/// Bounding box (x0, y0, x1, y1 exclusive) of the mask values >= 0.5.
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

/// The weights of one output sample of a triangle-filter pass: the first input index and the
/// normalised weights, exactly as the `image` crate computes them (`f32`, `floor`/`ceil` bounds,
/// weights divided by their sum).
fn triangle_taps(in_size: u32, out_size: u32) -> Result<Vec<(u32, Vec<f32>)>> {
    const WHAT: &str = "the framing's resampling weights";
    let ratio = in_size as f32 / out_size as f32;
    let sratio = if ratio < 1.0 { 1.0 } else { ratio };
    // The triangle's support is 1: `support * sratio`.
    let support = sratio;
    let last = in_size as i64 - 1;
    let mut taps = try_with_capacity(out_size as usize, WHAT)?;
    for o in 0..out_size {
        let centre = (o as f32 + 0.5) * ratio;
        let left = clamp_i64(libm::floorf(centre - support) as i64, 0, last);
        let right = clamp_i64(libm::ceilf(centre + support) as i64, left + 1, in_size as i64);
        // The kernel's 0 is the centre of a pixel: go back to the pixel's left edge.
        let centre = centre - 0.5;
        let mut ws: Vec<f32> = try_with_capacity((right - left) as usize, WHAT)?;
        ws.extend((left..right).map(|i| {
            let t = ((i as f32 - centre) / sratio).abs();
            if t < 1.0 {
                1.0 - t
            } else {
                0.0
            }
        }));
        let mut sum = 0.0f32;
        for &v in &ws {
            sum += v;
        }
        for v in ws.iter_mut() {
            *v /= sum;
        }
        taps.push((left as u32, ws));
    }
    Ok(taps)
}

/// `a` clamped to `[min, max]` as the `image` crate does it (`min` wins when `min > max`; never
/// panics).
fn clamp_i64(a: i64, min: i64, max: i64) -> i64 {
    if a < min {
        min
    } else if a > max {
        max
    } else {
        a
    }
}

/// Separable triangle-filter resize of `c`-channel packed u8 pixels: columns first into `f32`,
/// then rows, each output clamped to [0, 255] and rounded half away from zero. Bit-identical to
/// `image::imageops::resize(.., FilterType::Triangle)` (0.25) on 8-bit images; an unchanged size
/// is a copy. `w`, `h`, `out_w`, `out_h` must be positive and `src` hold `w * h * c` bytes.
fn resize_triangle(src: &[u8], c: usize, w: u32, h: u32, out_w: u32, out_h: u32) -> Result<Vec<u8>> {
    if (w, h) == (out_w, out_h) {
        return try_to_vec(src, "the framing's resampled image");
    }
    let (w, oh_, ow_) = (w as usize, out_h as usize, out_w as usize);
    // Vertical pass: w x out_h, f32, unrounded.
    let mut tmp = try_vec(w * oh_ * c, 0f32, "the framing's resampling pass")?;
    for (oy, (left, ws)) in triangle_taps(h, out_h)?.iter().enumerate() {
        let left = *left as usize;
        for x in 0..w {
            for ch in 0..c {
                let mut t = 0.0f32;
                for (i, &wt) in ws.iter().enumerate() {
                    t += src[((left + i) * w + x) * c + ch] as f32 * wt;
                }
                tmp[(oy * w + x) * c + ch] = t;
            }
        }
    }
    // Horizontal pass: out_w x out_h, rounded to u8.
    let mut out = try_vec(ow_ * oh_ * c, 0u8, "the framing's resampled image")?;
    for (ox, (left, ws)) in triangle_taps(w as u32, out_w)?.iter().enumerate() {
        let left = *left as usize;
        for y in 0..oh_ {
            for ch in 0..c {
                let mut t = 0.0f32;
                for (i, &wt) in ws.iter().enumerate() {
                    t += tmp[(y * w + left + i) * c + ch] * wt;
                }
                let t = if t < 0.0 {
                    0.0
                } else if t > 255.0 {
                    255.0
                } else {
                    t
                };
                out[(y * ow_ + ox) * c + ch] = libm::roundf(t) as u8;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ErrorKind;

    /// A w x h RGBA image: a red disc, transparent (alpha) or near-white (opaque) around it.
    fn disc(w: u32, h: u32, cx: f32, cy: f32, r: f32, alpha: bool) -> Vec<u8> {
        let mut px = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
                let inside = dx * dx + dy * dy < r * r;
                px.extend_from_slice(&match (inside, alpha) {
                    (true, _) => [200, 40, 40, 255],
                    (false, true) => [0, 0, 0, 0],
                    (false, false) => [250, 250, 250, 255],
                });
            }
        }
        px
    }

    fn opts() -> FramingOptions {
        FramingOptions { fill: 0.7, crop: true, background: [255, 255, 255], size: 64 }
    }

    /// Extent of the dark-green (object) pixels of a framed image.
    fn extent(f: &Framed) -> (u32, u32, u32, u32) {
        let n = f.size;
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for y in 0..n {
            for x in 0..n {
                if f.rgb[((y * n + x) * 3 + 1) as usize] < 128 {
                    x0 = x0.min(x);
                    y0 = y0.min(y);
                    x1 = x1.max(x + 1);
                    y1 = y1.max(y + 1);
                }
            }
        }
        (x0, y0, x1, y1)
    }

    #[test]
    fn off_centre_object_is_centred_at_the_fill_fraction() {
        for alpha in [true, false] {
            let px = disc(300, 200, 60.0, 150.0, 30.0, alpha);
            let f = frame(&ImageView::rgba(&px, 300, 200), None, &opts()).unwrap();
            assert_eq!(f.mask_source, if alpha { MaskSource::Alpha } else { MaskSource::BorderEstimate });
            assert_eq!(f.warnings.is_empty(), alpha);
            assert_eq!(f.rgb.len(), 64 * 64 * 3);
            let (x0, y0, x1, y1) = extent(&f);
            let ext = (x1 - x0).max(y1 - y0) as f32 / 64.0;
            assert!((ext - 0.7).abs() < 0.05, "extent {ext}");
            let c = ((x0 + x1) as f32 / 2.0, (y0 + y1) as f32 / 2.0);
            assert!((c.0 - 32.0).abs() <= 1.5 && (c.1 - 32.0).abs() <= 1.5, "centre {c:?}");
            assert_eq!(&f.rgb[..3], &[255, 255, 255], "outside the object: the background");
            assert_eq!(f.bbox, Some([30, 120, 90, 180]));
        }
    }

    #[test]
    fn rgb_and_opaque_rgba_frame_alike() {
        let rgba = disc(120, 90, 50.0, 40.0, 20.0, false);
        let rgb: Vec<u8> = rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        let a = frame(&ImageView::rgba(&rgba, 120, 90), None, &opts()).unwrap();
        let b = frame(&ImageView::rgb(&rgb, 120, 90), None, &opts()).unwrap();
        assert_eq!(a, b);
        // A padded stride reads the same pixels.
        let mut strided = Vec::new();
        for row in rgb.chunks(120 * 3) {
            strided.extend_from_slice(row);
            strided.extend_from_slice(&[9; 7]);
        }
        let v = ImageView { data: &strided, width: 120, height: 90, stride: 120 * 3 + 7, format: PixelFormat::Rgb8 };
        assert_eq!(frame(&v, None, &opts()).unwrap(), a);
    }

    #[test]
    fn a_given_mask_wins_and_u8_equals_f32() {
        let px = disc(100, 80, 50.0, 40.0, 25.0, true);
        // Only the left half of the disc.
        let m8: Vec<u8> = (0..100 * 80).map(|i| if i % 100 < 50 && px[i * 4 + 3] == 255 { 255 } else { 0 }).collect();
        let m32: Vec<f32> = m8.iter().map(|&v| v as f32 / 255.0).collect();
        let a = frame(&ImageView::rgba(&px, 100, 80), Some(MaskView::U8(&m8)), &opts()).unwrap();
        let b = frame(&ImageView::rgba(&px, 100, 80), Some(MaskView::F32(&m32)), &opts()).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.mask_source, MaskSource::Given);
        assert!(a.bbox.unwrap()[2] <= 50, "{:?}", a.bbox);
    }

    #[test]
    fn no_crop_pads_the_whole_image_to_a_square() {
        let px = disc(200, 100, 100.0, 50.0, 20.0, true);
        let f = frame(&ImageView::rgba(&px, 200, 100), None, &FramingOptions { crop: false, ..opts() }).unwrap();
        assert_eq!(f.crop, [0.0, -50.0, 200.0]);
        // The top and bottom quarter are padding.
        assert!(f.rgb[..64 * 15 * 3].iter().all(|&v| v == 255));
    }

    #[test]
    fn clutter_free_opaque_images_fall_back_to_the_whole_image() {
        let grey = [128u8, 128, 128, 255].repeat(40 * 30);
        let f = frame(&ImageView::rgba(&grey, 40, 30), None, &opts()).unwrap();
        assert_eq!(f.mask_source, MaskSource::None);
        assert_eq!(f.bbox, None);
        assert!(matches!(f.warnings[..], [FramingWarning::BorderEstimate { background: [128, 128, 128], .. }, FramingWarning::NoObjectFound]), "{:?}", f.warnings);
        // Whole image, padded: 40 x 30 -> rows 8..56 of 64 are the image.
        assert_eq!(&f.rgb[(32 * 64 + 32) * 3..][..3], &[128, 128, 128]);
        assert_eq!(&f.rgb[..3], &[255, 255, 255]);
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let px = disc(20, 10, 10.0, 5.0, 4.0, true);
        let img = ImageView::rgba(&px, 20, 10);
        let kind = |m: Option<MaskView<'_>>, o: FramingOptions| frame(&img, m, &o).unwrap_err().kind();
        assert_eq!(kind(Some(MaskView::U8(&[255; 199])), opts()), ErrorKind::InvalidMask);
        assert_eq!(kind(Some(MaskView::U8(&[0; 200])), opts()), ErrorKind::InvalidMask, "empty mask");
        let mut nan = [1.0f32; 200];
        nan[17] = f32::NAN;
        assert_eq!(kind(Some(MaskView::F32(&nan)), opts()), ErrorKind::InvalidMask);
        for fill in [f32::NAN, 0.0, 0.05, -1.0, 1.01, f32::INFINITY] {
            assert_eq!(kind(None, FramingOptions { fill, ..opts() }), ErrorKind::InvalidOptions, "fill {fill}");
        }
        for size in [0, MAX_SIZE + 1] {
            assert_eq!(kind(None, FramingOptions { size, ..opts() }), ErrorKind::InvalidOptions, "size {size}");
        }
        let transparent = [0u8; 4 * 6];
        assert_eq!(frame(&ImageView::rgba(&transparent, 3, 2), None, &opts()).unwrap_err().kind(), ErrorKind::InvalidMask);
        assert_eq!(frame(&ImageView::rgba(&px, 0, 10), None, &opts()).unwrap_err().kind(), ErrorKind::InvalidImage);
        assert_eq!(frame(&ImageView::rgba(&px, 21, 10), None, &opts()).unwrap_err().kind(), ErrorKind::InvalidImage);
        assert_eq!(frame(&ImageView::rgba(&px, 30000, 30000), None, &opts()).unwrap_err().kind(), ErrorKind::LimitExceeded);
        assert_eq!(resize_mask(&[1, 2, 3], 2, 2, 4, 4).unwrap_err().kind(), ErrorKind::InvalidMask);
        assert_eq!(resize_mask(&[], 0, 2, 4, 4).unwrap_err().kind(), ErrorKind::InvalidMask);
        assert_eq!(resize_mask(&[1], 1, 1, 1 << 14, 1 << 14).unwrap_err().kind(), ErrorKind::LimitExceeded);
    }

    #[test]
    fn fill_one_and_tiny_images_do_not_panic() {
        for (w, h) in [(1, 1), (1, 7), (7, 1), (2, 2)] {
            let px = [90u8, 10, 10, 255].repeat(w * h);
            for crop in [true, false] {
                for fill in [1.0, 0.051, 0.7] {
                    for size in [1, 3, 64] {
                        let o = FramingOptions { fill, crop, background: [0, 0, 0], size };
                        let f = frame(&ImageView::rgba(&px, w, h), None, &o).unwrap();
                        assert_eq!(f.rgb.len(), (size * size * 3) as usize);
                        let mask = [255u8].repeat(w * h);
                        frame(&ImageView::rgba(&px, w, h), Some(MaskView::U8(&mask)), &o).unwrap();
                    }
                }
            }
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
        clean_mask(&mut m, 100, 100).unwrap();
        assert!(!m[505]);
        assert!(m[25 * 100 + 25]);
        assert!(!m[50 * 100 + 50], "the large hole is kept");
    }

    #[test]
    fn triangle_resize_keeps_constants_and_copies_the_same_size() {
        let px = [37u8, 200, 3].repeat(13 * 7);
        assert_eq!(resize_triangle(&px, 3, 13, 7, 13, 7).unwrap(), px);
        for (ow, oh) in [(1, 1), (5, 3), (26, 14), (13, 30)] {
            let r = resize_triangle(&px, 3, 13, 7, ow, oh).unwrap();
            assert_eq!(r.len(), (ow * oh * 3) as usize);
            assert!(r.chunks(3).all(|p| p == [37, 200, 3]), "{ow}x{oh}");
        }
        assert_eq!(resize_mask(&[0, 255], 2, 1, 4, 1).unwrap(), vec![0, 64, 191, 255]);
    }

    #[test]
    fn a_box_cuts_out_the_object_inside_it_and_frames_like_its_mask() {
        // Two discs on near-white: the box is around the left one only.
        let (w, h) = (120u32, 80u32);
        let left = disc(w, h, 35.0, 40.0, 18.0, false);
        let right = disc(w, h, 90.0, 40.0, 18.0, false);
        let px: Vec<u8> = left.chunks(4).zip(right.chunks(4)).flat_map(|(a, b)| if b[0] == 200 { [30, 60, 200, 255] } else { [a[0], a[1], a[2], a[3]] }).collect();
        let image = ImageView::rgba(&px, w as usize, h as usize);
        let prompt = segment::Prompt::new(segment::Rect::new(12.0, 17.0, 46.0, 46.0));
        let seg = segment::SegmentOptions::default();
        let (f, cut) = frame_prompt(&image, &prompt, &seg, &opts()).unwrap();
        assert_eq!(f.mask_source, MaskSource::Box);
        let [x0, y0, x1, y1] = f.bbox.unwrap();
        assert!(x0 >= 15 && y0 >= 20 && x1 <= 55 && y1 <= 60 && x1 - x0 >= 32 && y1 - y0 >= 32, "{:?}", f.bbox);
        // The same bytes as framing with the cut's mask: one framing, whatever the mask's source.
        let g = frame(&image, Some(cut.mask()), &opts()).unwrap();
        assert_eq!((f.rgb.as_slice(), f.crop, f.bbox), (g.rgb.as_slice(), g.crop, g.bbox));
        // No blue pixel (the other disc) reaches the model's view.
        assert!(f.rgb.chunks(3).all(|p| !(p[2] > 150 && p[0] < 100)));
        // Malformed boxes are typed errors naming the box.
        for r in [segment::Rect::new(200.0, 0.0, 10.0, 10.0), segment::Rect::new(10.0, 10.0, 0.0, 5.0), segment::Rect::new(f32::NAN, 0.0, 5.0, 5.0), segment::Rect::new(5.0, 5.0, -3.0, 4.0)] {
            let e = frame_prompt(&image, &segment::Prompt::new(r), &seg, &opts()).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::InvalidPrompt, "{r:?}: {e}");
            assert!(e.to_string().contains("box"), "{e}");
        }
        // Bad framing options are reported before the cut runs.
        let e = frame_prompt(&image, &prompt, &seg, &FramingOptions { fill: 0.0, ..opts() }).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidOptions);
    }
}
