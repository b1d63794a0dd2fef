//! Box-prompted foreground segmentation: the user draws a rectangle around the object (and may
//! paint strokes on what is object or background); out comes a full-resolution mask.
//!
//! The method is GrabCut (Rother, Kolmogorov & Blake, SIGGRAPH 2004): everything outside the box
//! is background, colour mixtures of object and background (5 components each, Orchard-Bouman
//! initialisation) are fitted and the 8-connected pixel grid is cut with the contrast-sensitive
//! smoothness term, a few times over. One addition to the paper: a spatial prior
//! ([`SegmentOptions::edge_prior`]) makes object more expensive near the box's edges, which are
//! mostly background (the object fills the middle of the box the user drew). To keep a photo of any size well under a second on one core,
//! the cut runs on a grid whose longer side is at most [`SegmentOptions::max_side`] pixels (area
//! averaging), and the mask comes back to full resolution through a colour-guided filter fitted on
//! that grid and applied to the full-resolution colours (edge-aware upsampling), then the box and
//! the strokes are enforced pixel-exactly. See `docs/segmentation.md` for the benchmark.
//!
//! Deterministic: single-threaded, integer max-flow, no randomness; the same inputs give the same
//! bytes on every target.
//!
//! ```
//! use tmnet_lite::segment::{grabcut, Prompt, Rect, SegmentOptions};
//! use tmnet_lite::{framing, ImageView};
//! // A red square on grey, 64 x 48.
//! let (w, h) = (64, 48);
//! let px: Vec<u8> = (0..w * h)
//!     .flat_map(|i| if (20..44).contains(&(i % w)) && (12..36).contains(&(i / w)) { [200, 30, 30] } else { [90, 90, 90] })
//!     .collect();
//! let image = ImageView::rgb(&px, w, h);
//! let seg = grabcut(&image, &Prompt::new(Rect::new(14.0, 8.0, 36.0, 32.0)), &SegmentOptions::default())?;
//! assert!(seg.is_object(30 * w + 32) && !seg.is_object(10 * w + 16));
//! // The mask frames the photo for the model like any other mask.
//! let framed = framing::frame(&image, Some(seg.mask()), &framing::FramingOptions { fill: 0.7, crop: true, background: [255; 3], size: 64 })?;
//! assert_eq!(framed.mask_source, framing::MaskSource::Given);
//! # Ok::<(), tmnet_lite::Error>(())
//! ```
#![forbid(unsafe_code)]

mod gmm;
mod grabcut;
mod maxflow;
mod resample;

#[cfg(test)]
mod tests;

use alloc::vec::Vec;

use crate::error::{bail, try_collect, try_vec, try_with_capacity, Result};
use crate::framing::MaskView;
use crate::preprocess::ImageView;

/// Stroke value: no stroke here.
pub const STROKE_NONE: u8 = 0;
/// Stroke value: this pixel is background.
pub const STROKE_BACKGROUND: u8 = 1;
/// Stroke value: this pixel is object.
pub const STROKE_OBJECT: u8 = 2;

/// Most GrabCut iterations [`SegmentOptions::iterations`] may ask for.
pub const MAX_ITERATIONS: u32 = 20;
/// Largest cut grid side [`SegmentOptions::max_side`] may ask for (the cut's memory grows with its
/// square: about 150 bytes per grid pixel).
pub const MAX_GRID_SIDE: usize = 1024;
/// Largest guided-filter radius (grid pixels).
pub const MAX_REFINE_RADIUS: usize = 32;

/// The prompt rectangle in pixels of the image: `x, y` is the top-left corner, pixel `(i, j)`
/// is inside when its centre `(i + 0.5, j + 0.5)` is. A box reaching past the image is clipped
/// to it; one that covers no pixel, has a negative or zero size or a non-finite coordinate is an
/// [`ErrorKind::InvalidPrompt`](crate::ErrorKind::InvalidPrompt) error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left edge.
    pub x: f32,
    /// Top edge.
    pub y: f32,
    /// Width (`> 0`).
    pub width: f32,
    /// Height (`> 0`).
    pub height: f32,
}

impl Rect {
    /// A rectangle from its top-left corner and size.
    pub fn new(x: f32, y: f32, width: f32, height: f32) -> Rect {
        Rect { x, y, width, height }
    }

    /// The pixels inside, clipped to a `w x h` image: `[x0, y0, x1, y1)`.
    pub fn clip(&self, w: usize, h: usize) -> Result<[usize; 4]> {
        let Rect { x, y, width, height } = *self;
        if ![x, y, width, height].iter().all(|v| v.is_finite()) {
            bail!(InvalidPrompt, "box ({x}, {y}, {width}, {height}) has a non-finite coordinate");
        }
        if width < 0.0 || height < 0.0 {
            bail!(InvalidPrompt, "box size {width} x {height} is negative");
        }
        if width == 0.0 || height == 0.0 {
            bail!(InvalidPrompt, "box size {width} x {height} has zero area");
        }
        let (fx, fy, fw, fh) = (x as f64, y as f64, width as f64, height as f64);
        if fx >= w as f64 || fy >= h as f64 || fx + fw <= 0.0 || fy + fh <= 0.0 {
            bail!(InvalidPrompt, "box ({x}, {y}, {width}, {height}) lies outside the {w}x{h} image");
        }
        // Pixel i is inside when x <= i + 0.5 < x + width.
        let lo = |v: f64, n: usize| libm::ceil(v - 0.5).clamp(0.0, n as f64) as usize;
        let (x0, x1) = (lo(fx, w), lo(fx + fw, w));
        let (y0, y1) = (lo(fy, h), lo(fy + fh, h));
        if x1 <= x0 || y1 <= y0 {
            bail!(InvalidPrompt, "box ({x}, {y}, {width}, {height}) covers no pixel centre of the {w}x{h} image");
        }
        Ok([x0, y0, x1, y1])
    }
}

/// Settings of [`grabcut`]. The defaults are the ones `docs/segmentation.md` measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentOptions {
    /// Most GrabCut iterations (1..=[`MAX_ITERATIONS`]); they stop early once no pixel changes.
    pub iterations: u32,
    /// Components of each colour mixture (1..=8).
    pub components: usize,
    /// Weight of the smoothness term (the paper's gamma; 0..=1000).
    pub gamma: f32,
    /// Longer side of the grid the cut runs on (16..=[`MAX_GRID_SIDE`]); smaller images are cut
    /// at their own size.
    pub max_side: usize,
    /// Radius of the guided filter that brings the mask to full resolution, in grid pixels
    /// (0..=[`MAX_REFINE_RADIUS`]; 0: bilinear upsampling of the cut, no edge awareness).
    pub refine_radius: usize,
    /// The guided filter's regularisation (colour variance, colours in 0..1; `(0, 1]`): edges
    /// with less contrast than about its square root are smoothed over.
    pub refine_eps: f32,
    /// Object components of the cut smaller than this fraction of the largest one are dropped
    /// (unless an object stroke touches them); 0 keeps everything (0..=1).
    pub min_island: f32,
    /// The background colour model is fitted on the known background within this distance of
    /// the box, in units of the box's larger side (the background that matters is the one next to
    /// the object); 0 uses all of it (the paper). Background strokes always count; when the band
    /// holds too little background (under a quarter of the box's area), all of it is used
    /// (0..=10).
    pub local_background: f32,
    /// The cut runs only on the box grown by this fraction of its larger side on every side
    /// (and the object strokes), clipped to the image, at up to [`SegmentOptions::max_side`]
    /// pixels: a small object in a large photo gets a finer grid (thin legs stay apart). The rest
    /// of the image is background, as it is outside the box. 0 cuts on the whole image (0..=10).
    pub region_margin: f32,
    /// A spatial prior: extra object cost, in nats, of a cell on the box's edge, falling linearly
    /// to 0 at a quarter of the box's size from it (objects fill the middle of their box, its
    /// edges are mostly background) (0..=50; 0: none).
    pub edge_prior: f32,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        SegmentOptions { iterations: 5, components: 5, gamma: 50.0, max_side: 400, refine_radius: 2, refine_eps: 1e-3, min_island: 0.05, local_background: 0.0, region_margin: 0.0, edge_prior: 2.0 }
    }
}

impl SegmentOptions {
    /// Check every field's range.
    pub fn validate(&self) -> Result<()> {
        if !(1..=MAX_ITERATIONS).contains(&self.iterations) {
            bail!(InvalidOptions, "segmentation iterations {} is outside 1..={MAX_ITERATIONS}", self.iterations);
        }
        if !(1..=gmm::MAX_COMPONENTS).contains(&self.components) {
            bail!(InvalidOptions, "segmentation components {} is outside 1..={}", self.components, gmm::MAX_COMPONENTS);
        }
        if !(self.gamma.is_finite() && (0.0..=1000.0).contains(&self.gamma)) {
            bail!(InvalidOptions, "segmentation gamma {} is outside 0..=1000", self.gamma);
        }
        if !(16..=MAX_GRID_SIDE).contains(&self.max_side) {
            bail!(InvalidOptions, "segmentation max_side {} is outside 16..={MAX_GRID_SIDE}", self.max_side);
        }
        if self.refine_radius > MAX_REFINE_RADIUS {
            bail!(InvalidOptions, "segmentation refine_radius {} is above {MAX_REFINE_RADIUS}", self.refine_radius);
        }
        if !(self.refine_eps.is_finite() && self.refine_eps > 0.0 && self.refine_eps <= 1.0) {
            bail!(InvalidOptions, "segmentation refine_eps {} is outside (0, 1]", self.refine_eps);
        }
        if !(self.min_island.is_finite() && (0.0..=1.0).contains(&self.min_island)) {
            bail!(InvalidOptions, "segmentation min_island {} is outside 0..=1", self.min_island);
        }
        if !(self.local_background.is_finite() && (0.0..=10.0).contains(&self.local_background)) {
            bail!(InvalidOptions, "segmentation local_background {} is outside 0..=10", self.local_background);
        }
        if !(self.region_margin.is_finite() && (0.0..=10.0).contains(&self.region_margin)) {
            bail!(InvalidOptions, "segmentation region_margin {} is outside 0..=10", self.region_margin);
        }
        if !(self.edge_prior.is_finite() && (0.0..=50.0).contains(&self.edge_prior)) {
            bail!(InvalidOptions, "segmentation edge_prior {} is outside 0..=50", self.edge_prior);
        }
        Ok(())
    }
}

/// The result of [`grabcut`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Segmentation {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Object opacity per pixel, row-major, 0 (background) ..= 255 (object); the binary mask is
    /// `alpha >= 128` ([`Segmentation::is_object`]). Soft only along edges.
    pub alpha: Vec<u8>,
    /// The box as used, clipped to the image: `[x0, y0, x1, y1)` in pixels.
    pub rect: [usize; 4],
    /// Size of the grid the cut ran on.
    pub grid: (usize, usize),
    /// GrabCut iterations run.
    pub iterations: u32,
}

impl Segmentation {
    /// True when pixel `i` (row-major) is object.
    pub fn is_object(&self, i: usize) -> bool {
        self.alpha[i] >= 128
    }

    /// Number of object pixels.
    pub fn area(&self) -> usize {
        self.alpha.iter().filter(|&&a| a >= 128).count()
    }

    /// The soft mask as `f32` in `0..=1`.
    pub fn to_f32(&self) -> Vec<f32> {
        self.alpha.iter().map(|&a| a as f32 / 255.0).collect()
    }

    /// The binary mask (`1.0` object, `0.0` background).
    pub fn binary_f32(&self) -> Vec<f32> {
        self.alpha.iter().map(|&a| if a >= 128 { 1.0 } else { 0.0 }).collect()
    }

    /// The soft mask as a framing mask ([`crate::framing::frame`]'s `mask`).
    pub fn mask(&self) -> MaskView<'_> {
        MaskView::U8(&self.alpha)
    }
}

/// What the user gave: a box around the object and, optionally, strokes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prompt<'a> {
    /// The box around the object (see [`Rect`]): everything outside it is background.
    pub rect: Rect,
    /// One stroke value per pixel, row-major, tightly packed (`width * height` values, no
    /// stride): [`STROKE_NONE`], [`STROKE_BACKGROUND`] or [`STROKE_OBJECT`]. Stroked pixels are
    /// fixed to their label (even outside the box) and weigh more in their side's colour model.
    pub strokes: Option<&'a [u8]>,
}

impl<'a> Prompt<'a> {
    /// A box alone.
    pub fn new(rect: Rect) -> Self {
        Prompt { rect, strokes: None }
    }

    /// The same box with strokes.
    pub fn with_strokes(self, strokes: &'a [u8]) -> Self {
        Prompt { strokes: Some(strokes), ..self }
    }
}

/// Segment the object inside `prompt.rect` from `image` (RGB8 or RGBA8; alpha is ignored) by
/// GrabCut; the strokes, when given, fix their pixels' labels (see [`Prompt::strokes`]).
///
/// Errors: [`InvalidImage`](crate::ErrorKind::InvalidImage) or
/// [`LimitExceeded`](crate::ErrorKind::LimitExceeded) for the image (as
/// [`ImageView::validate`]), [`InvalidOptions`](crate::ErrorKind::InvalidOptions) for `opts`,
/// [`InvalidPrompt`](crate::ErrorKind::InvalidPrompt) for the box (see [`Rect::clip`]) or the
/// strokes (wrong length, a value other than 0, 1, 2).
pub fn grabcut(image: &ImageView<'_>, prompt: &Prompt<'_>, opts: &SegmentOptions) -> Result<Segmentation> {
    let (rect, hints) = (prompt.rect, prompt.strokes);
    image.validate()?;
    opts.validate()?;
    let (w, h) = (image.width, image.height);
    let [x0, y0, x1, y1] = rect.clip(w, h)?;
    if let Some(hs) = hints {
        if hs.len() != w * h {
            bail!(InvalidPrompt, "stroke buffer has {} values, the {w}x{h} image has {} pixels", hs.len(), w * h);
        }
        if let Some(p) = hs.iter().position(|&v| v > STROKE_OBJECT) {
            bail!(InvalidPrompt, "stroke value {} at pixel ({}, {}) is not 0 (none), 1 (background) or 2 (object)", hs[p], p % w, p / w);
        }
    }

    // The region the cut runs on: the whole image, or the box grown by the margin (and every
    // object stroke); outside it everything is background.
    let [rx0, ry0, rx1, ry1] = if opts.region_margin > 0.0 {
        let m = libm::ceil(opts.region_margin as f64 * (x1 - x0).max(y1 - y0) as f64) as usize;
        let mut r = [x0.saturating_sub(m), y0.saturating_sub(m), (x1 + m).min(w), (y1 + m).min(h)];
        if let Some(hs) = hints {
            if let Some([sx0, sy0, sx1, sy1]) = grabcut::bounds(w, h, |i| hs[i] == STROKE_OBJECT) {
                r = [r[0].min(sx0), r[1].min(sy0), r[2].max(sx1), r[3].max(sy1)];
            }
        }
        r
    } else {
        [0, 0, w, h]
    };
    let (rw, rh) = (rx1 - rx0, ry1 - ry0);
    let (mut out, grid, iterations) = if (rw, rh) == (w, h) {
        cut(image, [x0, y0, x1, y1], hints, opts)?
    } else {
        let ch_bytes = image.format.channels();
        let sub = ImageView { data: &image.data[ry0 * image.stride + rx0 * ch_bytes..], width: rw, height: rh, stride: image.stride, format: image.format };
        let sub_hints: Option<Vec<u8>> = match hints {
            Some(hs) => {
                let mut v = try_with_capacity(rw * rh, "the strokes of the cut region")?;
                v.extend((ry0..ry1).flat_map(|y| hs[y * w + rx0..y * w + rx1].iter().copied()));
                Some(v)
            }
            None => None,
        };
        let (region_alpha, grid, iterations) = cut(&sub, [x0 - rx0, y0 - ry0, x1 - rx0, y1 - ry0], sub_hints.as_deref(), opts)?;
        let mut out = try_vec(w * h, 0u8, "the segmentation mask")?;
        for y in 0..rh {
            out[(ry0 + y) * w + rx0..(ry0 + y) * w + rx1].copy_from_slice(&region_alpha[y * rw..(y + 1) * rw]);
        }
        (out, grid, iterations)
    };
    // The box and the strokes, pixel-exact.
    for y in 0..h {
        let row = &mut out[y * w..(y + 1) * w];
        if y < y0 || y >= y1 {
            row.fill(0);
        } else {
            row[..x0].fill(0);
            row[x1..].fill(0);
        }
        if let Some(hs) = hints {
            for (o, &s) in row.iter_mut().zip(&hs[y * w..(y + 1) * w]) {
                match s {
                    STROKE_BACKGROUND => *o = 0,
                    STROKE_OBJECT => *o = 255,
                    _ => {}
                }
            }
        }
    }
    Ok(Segmentation { width: w, height: h, alpha: out, rect: [x0, y0, x1, y1], grid, iterations })
}

/// The cut of a validated `image` with the box `[x0, y0, x1, y1)` (pixels, inside the image) and
/// validated strokes: the soft mask at full resolution (before the box and strokes are enforced),
/// the grid size and the iterations run.
fn cut(image: &ImageView<'_>, [x0, y0, x1, y1]: [usize; 4], hints: Option<&[u8]>, opts: &SegmentOptions) -> Result<(Vec<u8>, (usize, usize), u32)> {
    const GRID: &str = "the segmentation grid";
    let (w, h) = (image.width, image.height);
    // The grid.
    let longer = w.max(h);
    let (cw, ch) = if longer <= opts.max_side {
        (w, h)
    } else {
        let s = opts.max_side as f64 / longer as f64;
        let side = |n: usize| (libm::round(n as f64 * s) as usize).clamp(1, n);
        (side(w), side(h))
    };
    let colours = resample::downsample(image, cw, ch)?;
    let small_hints = match hints {
        Some(hs) => Some(resample::downsample_hints(hs, w, h, cw, ch)?),
        None => None,
    };

    // Trimap on the grid: a cell is in the box when its centre is.
    let inside = |c: usize, n: usize, cn: usize, lo: usize, hi: usize| {
        let centre = (c as f64 + 0.5) * n as f64 / cn as f64;
        centre >= lo as f64 && centre < hi as f64
    };
    let in_x: Vec<bool> = (0..cw).map(|c| inside(c, w, cw, x0, x1)).collect();
    let in_y: Vec<bool> = (0..ch).map(|c| inside(c, h, ch, y0, y1)).collect();
    let mut trimap = try_vec(cw * ch, grabcut::BG, GRID)?;
    let mut any = false;
    for cy in 0..ch {
        for cx in 0..cw {
            if in_x[cx] && in_y[cy] {
                trimap[cy * cw + cx] = grabcut::UNKNOWN;
                any = true;
            }
        }
    }
    if !any {
        // A box thinner than a grid cell: the cell holding its centre.
        let cx = (((x0 + x1) as f64 * 0.5) * cw as f64 / w as f64) as usize;
        let cy = (((y0 + y1) as f64 * 0.5) * ch as f64 / h as f64) as usize;
        trimap[cy.min(ch - 1) * cw + cx.min(cw - 1)] = grabcut::UNKNOWN;
    }
    if let Some(sh) = &small_hints {
        for (t, &s) in trimap.iter_mut().zip(sh) {
            match s {
                STROKE_BACKGROUND => *t = grabcut::BG,
                STROKE_OBJECT => *t = grabcut::FG,
                _ => {}
            }
        }
    }
    let mut alpha: Vec<bool> = try_collect(trimap.iter().map(|&t| t != grabcut::BG), GRID)?;
    // Almost no known background (a box over the whole image): start the background model from a
    // thin band inside the box edge instead (still free to become object).
    let known_bg = trimap.iter().filter(|&&t| t == grabcut::BG).count();
    if known_bg * 50 < cw * ch {
        if let Some([bx0, by0, bx1, by1]) = grabcut::bounds(cw, ch, |i| trimap[i] == grabcut::UNKNOWN) {
            let band = (((bx1 - bx0).min(by1 - by0) as f32 * 0.03) as usize).max(1);
            for y in by0..by1 {
                for x in bx0..bx1 {
                    let edge = x < bx0 + band || y < by0 + band || x + band >= bx1 || y + band >= by1;
                    if edge && trimap[y * cw + x] == grabcut::UNKNOWN {
                        alpha[y * cw + x] = false;
                    }
                }
            }
        }
    }

    // The band of known background the background model is fitted on.
    let bg_region = if opts.local_background > 0.0 {
        grabcut::bounds(cw, ch, |i| trimap[i] == grabcut::UNKNOWN).and_then(|[bx0, by0, bx1, by1]| {
            let m = libm::ceil(opts.local_background as f64 * (bx1 - bx0).max(by1 - by0) as f64) as usize;
            let r = [bx0.saturating_sub(m), by0.saturating_sub(m), (bx1 + m).min(cw), (by1 + m).min(ch)];
            let band = (r[2] - r[0]) * (r[3] - r[1]) - (bx1 - bx0) * (by1 - by0);
            (band * 4 >= (bx1 - bx0) * (by1 - by0)).then_some(r)
        })
    } else {
        None
    };
    // The spatial prior on the grid.
    let box_cells = grabcut::bounds(cw, ch, |i| trimap[i] == grabcut::UNKNOWN);
    let fg_penalty: Option<Vec<f32>> = match box_cells {
        Some([bx0, by0, bx1, by1]) if opts.edge_prior > 0.0 => {
            let (bw, bh) = ((bx1 - bx0) as f32, (by1 - by0) as f32);
            let mut f = try_vec(cw * ch, 0f32, GRID)?;
            for y in by0..by1 {
                for x in bx0..bx1 {
                    // Distance from the nearest edge in units of the box's size on that axis.
                    let tx = ((x - bx0) as f32 + 0.5).min((bx1 - x) as f32 - 0.5) / bw;
                    let ty = ((y - by0) as f32 + 0.5).min((by1 - y) as f32 - 0.5) / bh;
                    f[y * cw + x] = opts.edge_prior * (1.0 - tx.min(ty) / 0.25).max(0.0);
                }
            }
            Some(f)
        }
        _ => None,
    };
    let params = grabcut::Params { iterations: opts.iterations, components: opts.components, gamma: opts.gamma, bg_region, fg_penalty: fg_penalty.as_deref() };
    let stroked: Option<Vec<bool>> = match &small_hints {
        Some(sh) => Some(try_collect(sh.iter().map(|&v| v != STROKE_NONE), GRID)?),
        None => None,
    };
    let iterations = grabcut::run(cw, ch, &colours, &trimap, stroked.as_deref(), &mut alpha, &params)?;
    grabcut::remove_islands(cw, ch, &mut alpha, &trimap, opts.min_island)?;

    // Back to full resolution.
    let p: Vec<f32> = try_collect(alpha.iter().map(|&a| if a { 1.0 } else { 0.0 }), GRID)?;
    let coef = resample::guided_coefficients(&colours, &p, cw, ch, opts.refine_radius, opts.refine_eps)?;
    drop(p);
    let mut out = try_vec(w * h, 0u8, "the segmentation mask")?;
    resample::apply(&coef, cw, ch, image, &mut out)?;
    Ok((out, (cw, ch), iterations))
}
