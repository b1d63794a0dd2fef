//! Image preprocessing: RGBA8/RGB8 pixels of any size -> the model's CHW f32 input.
//!
//! The authors fed `transforms.Resize(224)` of a 137x137 RGBA PIL image, then `ToTensor()` and dropped
//! alpha. Pillow resizes RGBA in premultiplied space with fixed-point separable triangle filters and
//! 8-bit rounding after each pass, then un-premultiplies. [`resize_rgba_pil`] replicates that integer
//! arithmetic exactly (checked against `p2m_sample_1a0bc9ab_00_tmnet_input.npy`), so a model trained with
//! PyTorch sees the same pixels here.
//!
//! After resizing, pixels whose alpha is 0 take the model's background colour; partially transparent
//! pixels keep their straight (un-premultiplied) colour, exactly as Pillow's round trip leaves them
//! ([`AlphaMode::Straight`], the authors'). [`AlphaMode::Composite`] blends them onto the background
//! instead, for models trained that way.

use alloc::vec::Vec;

use crate::config::ModelConfig;
use crate::error::{bail, expect_alloc, try_to_vec, try_vec, try_with_capacity, Result};

/// Most pixels an input image may have (64 Mpx); larger inputs are rejected before any allocation.
pub const MAX_PIXELS: usize = 1 << 26;

/// Pixel layout of an [`ImageView`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// 4 bytes per pixel, straight (not premultiplied) alpha.
    Rgba8,
    /// 3 bytes per pixel, opaque.
    Rgb8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Rgba8 => 4,
            PixelFormat::Rgb8 => 3,
        }
    }
}

/// A borrowed image: `height` rows of `width` pixels, each row `stride` bytes apart.
#[derive(Debug, Clone, Copy)]
pub struct ImageView<'a> {
    /// Pixel bytes.
    pub data: &'a [u8],
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Bytes from one row to the next (>= width * channels).
    pub stride: usize,
    /// Layout of each pixel.
    pub format: PixelFormat,
}

impl<'a> ImageView<'a> {
    /// A tightly packed RGBA8 image. Any `width` is accepted here (the stride saturates, so a width
    /// from untrusted input cannot overflow); [`ImageView::validate`] rejects what is unusable.
    pub fn rgba(data: &'a [u8], width: usize, height: usize) -> Self {
        ImageView { data, width, height, stride: width.saturating_mul(4), format: PixelFormat::Rgba8 }
    }
    /// A tightly packed RGB8 image (the stride saturates as in [`ImageView::rgba`]).
    pub fn rgb(data: &'a [u8], width: usize, height: usize) -> Self {
        ImageView { data, width, height, stride: width.saturating_mul(3), format: PixelFormat::Rgb8 }
    }

    /// Check the geometry against the buffer; every error says what is wrong.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            bail!(InvalidImage, "image is {}x{}: width and height must be positive", self.width, self.height);
        }
        let pixels = self.width.saturating_mul(self.height);
        if pixels > MAX_PIXELS {
            bail!(LimitExceeded, "image is {}x{} = {} pixels, above the limit of {}", self.width, self.height, pixels, MAX_PIXELS);
        }
        let row = self.width * self.format.channels();
        if self.stride < row {
            bail!(InvalidImage, "row stride {} is smaller than a row ({} pixels x {} bytes = {})", self.stride, self.width, self.format.channels(), row);
        }
        let need = self.stride.checked_mul(self.height - 1).and_then(|v| v.checked_add(row));
        match need {
            Some(n) if n <= self.data.len() => Ok(()),
            _ => bail!(InvalidImage, "buffer has {} bytes, a {}x{} image with stride {} needs {:?}", self.data.len(), self.width, self.height, self.stride, need),
        }
    }

    /// Packed RGBA8 copy (RGB gets alpha 255).
    pub fn to_rgba(&self) -> Result<Vec<u8>> {
        self.validate()?;
        let c = self.format.channels();
        let mut out = try_with_capacity(self.width * self.height * 4, "an RGBA copy of the image")?;
        for y in 0..self.height {
            let row = &self.data[y * self.stride..y * self.stride + self.width * c];
            for px in row.chunks_exact(c) {
                out.extend_from_slice(&[px[0], px[1], px[2], if c == 4 { px[3] } else { 255 }]);
            }
        }
        Ok(out)
    }
}

/// How partially transparent pixels meet the background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AlphaMode {
    /// Alpha-0 pixels become the background; others keep their straight colour (the authors' data).
    #[default]
    Straight,
    /// Every pixel is blended: rgb * a + background * (1 - a).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    Composite,
}

const PRECISION_BITS: u32 = 32 - 8 - 2;

#[inline]
fn muldiv255(a: u32, b: u32) -> u8 {
    let t = a * b + 128;
    (((t >> 8) + t) >> 8) as u8
}

/// Pillow's fixed-point coefficients for a triangle (bilinear) filter: for each output index the first
/// input index and the integer weights.
/// Per output index `(first input index, taps)`, the kernel size, and the `out_size x ksize` weights.
type Coeffs = (Vec<(usize, usize)>, usize, Vec<i32>);

fn coeffs(in_size: usize, out_size: usize) -> Result<Coeffs> {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = filterscale; // triangle support 1.0
    let ksize = (libm::ceil(support) as usize) * 2 + 1;
    let mut bounds = try_with_capacity(out_size, "the resize's filter bounds")?;
    let mut kk = try_vec(out_size * ksize, 0i32, "the resize's filter weights")?;
    let mut k = try_vec(ksize, 0f64, "the resize's filter taps")?;
    for xx in 0..out_size {
        let center = (xx as f64 + 0.5) * scale;
        let ss = 1.0 / filterscale;
        let xmin = ((center - support + 0.5) as i64).max(0) as usize;
        let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
        let n = xmax.saturating_sub(xmin);
        let mut ww = 0.0;
        for (x, kv) in k.iter_mut().enumerate().take(n) {
            let t = ((x + xmin) as f64 - center + 0.5) * ss;
            let w = if t.abs() < 1.0 { 1.0 - t.abs() } else { 0.0 };
            *kv = w;
            ww += w;
        }
        for (x, kv) in k.iter().enumerate().take(n) {
            let w = if ww != 0.0 { kv / ww } else { *kv };
            let f = w * (1u32 << PRECISION_BITS) as f64;
            kk[xx * ksize + x] = if f < 0.0 { (-0.5 + f) as i32 } else { (0.5 + f) as i32 };
        }
        bounds.push((xmin, n));
    }
    Ok((bounds, ksize, kk))
}

#[inline]
fn clip8(v: i32) -> u8 {
    (v >> PRECISION_BITS).clamp(0, 255) as u8
}

/// One separable pass over 4-channel rows. `horizontal` resamples within rows.
fn pass(src: &[u8], w: usize, h: usize, out_w: usize, out_h: usize, horizontal: bool) -> Result<Vec<u8>> {
    let (bounds, ksize, kk) = if horizontal { coeffs(w, out_w)? } else { coeffs(h, out_h)? };
    let mut dst = try_vec(out_w * out_h * 4, 0u8, "the resized image")?;
    for y in 0..out_h {
        for x in 0..out_w {
            let (o, (start, n)) = if horizontal { (x, bounds[x]) } else { (y, bounds[y]) };
            let k = &kk[o * ksize..o * ksize + n];
            let mut acc = [1i32 << (PRECISION_BITS - 1); 4];
            for (i, &kv) in k.iter().enumerate() {
                let p = if horizontal { (y * w + start + i) * 4 } else { ((start + i) * w + x) * 4 };
                for ch in 0..4 {
                    acc[ch] += src[p + ch] as i32 * kv;
                }
            }
            let d = (y * out_w + x) * 4;
            for ch in 0..4 {
                dst[d + ch] = clip8(acc[ch]);
            }
        }
    }
    Ok(dst)
}

/// Resize packed RGBA8 like Pillow's `Image.resize(size, BILINEAR)` (premultiplied, fixed point).
/// Panics when a buffer cannot be allocated (the engine's preprocessing returns an
/// [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory) error instead).
#[cfg_attr(not(feature = "internals"), allow(dead_code))]
pub fn resize_rgba_pil(rgba: &[u8], w: usize, h: usize, out_w: usize, out_h: usize) -> Vec<u8> {
    expect_alloc(try_resize_rgba_pil(rgba, w, h, out_w, out_h))
}

/// [`resize_rgba_pil`] with fallible allocation.
fn try_resize_rgba_pil(rgba: &[u8], w: usize, h: usize, out_w: usize, out_h: usize) -> Result<Vec<u8>> {
    if w == out_w && h == out_h {
        return try_to_vec(rgba, "a copy of the image");
    }
    let mut pre: Vec<u8> = try_with_capacity(rgba.len(), "the premultiplied image")?;
    for px in rgba.chunks_exact(4) {
        let a = px[3] as u32;
        pre.extend_from_slice(&[muldiv255(px[0] as u32, a), muldiv255(px[1] as u32, a), muldiv255(px[2] as u32, a), px[3]]);
    }
    let mut cur = pre;
    let (mut cw, ch) = (w, h);
    if out_w != w {
        cur = pass(&cur, cw, ch, out_w, ch, true)?;
        cw = out_w;
    }
    if out_h != h {
        cur = pass(&cur, cw, ch, cw, out_h, false)?;
    }
    for px in cur.chunks_exact_mut(4) {
        let a = px[3] as u32;
        if a != 0 && a != 255 {
            for c in px.iter_mut().take(3) {
                *c = ((255 * *c as u32) / a).min(255) as u8;
            }
        }
    }
    Ok(cur)
}

/// The model input for `image`: CHW f32 of `size x size`, background and normalization from `cfg`.
pub fn image_to_tensor(image: &ImageView<'_>, size: usize, cfg: &ModelConfig) -> Result<Vec<f32>> {
    image_to_tensor_with(image, size, cfg, AlphaMode::Straight)
}

/// As [`image_to_tensor`] with an explicit [`AlphaMode`].
pub fn image_to_tensor_with(image: &ImageView<'_>, size: usize, cfg: &ModelConfig, mode: AlphaMode) -> Result<Vec<f32>> {
    if size == 0 || size > 4096 {
        bail!(InvalidOptions, "model input size {} is out of range 1..=4096", size);
    }
    let rgba = image.to_rgba()?;
    let r = try_resize_rgba_pil(&rgba, image.width, image.height, size, size)?;
    drop(rgba);
    let plane = size * size;
    let mut out = try_vec(3 * plane, 0f32, "the model input")?;
    let bg = cfg.background;
    for (i, px) in r.chunks_exact(4).enumerate() {
        let a = px[3];
        for c in 0..3 {
            let v = match mode {
                AlphaMode::Straight if a == 0 => bg[c] as f32 / 255.0,
                AlphaMode::Straight => px[c] as f32 / 255.0,
                AlphaMode::Composite => {
                    let af = a as f32 / 255.0;
                    (px[c] as f32 * af + bg[c] as f32 * (1.0 - af)) / 255.0
                }
            };
            let v = match (cfg.pixel_mean, cfg.pixel_std) {
                (Some(m), Some(s)) => (v - m[c]) / s[c],
                (Some(m), None) => v - m[c],
                (None, Some(s)) => v / s[c],
                (None, None) => v,
            };
            out[c * plane + i] = v;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_size_is_a_copy_and_rgb_is_opaque() {
        let px: Vec<u8> = (0..2 * 3 * 3).map(|i| (i * 13) as u8).collect();
        let img = ImageView::rgb(&px, 3, 2);
        let rgba = img.to_rgba().unwrap();
        assert_eq!(rgba.len(), 24);
        assert!(rgba.chunks(4).all(|p| p[3] == 255));
        assert_eq!(resize_rgba_pil(&rgba, 3, 2, 3, 2), rgba);
    }

    #[test]
    fn constant_image_stays_constant() {
        let px = [200u8, 100, 50, 255].repeat(137 * 137);
        for s in [224, 128, 64, 137] {
            let r = resize_rgba_pil(&px, 137, 137, s, s);
            assert!(r.chunks(4).all(|p| p == [200, 100, 50, 255]), "size {s}");
        }
    }

    #[test]
    fn bad_geometry_is_an_error() {
        let px = [0u8; 10];
        assert!(ImageView::rgba(&px, 0, 1).validate().is_err());
        assert!(ImageView::rgba(&px, 3, 1).validate().is_err());
        let v = ImageView { data: &px, width: 1, height: 2, stride: 3, format: PixelFormat::Rgba8 };
        assert!(v.validate().is_err());
        let huge = ImageView::rgba(&px, 30000, 30000);
        assert_eq!(huge.validate().unwrap_err().kind(), crate::ErrorKind::LimitExceeded);
    }
}
