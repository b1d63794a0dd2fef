//! Contact sheets: a grid of views of one category, composited on black (what the network
//! sees: TMNet drops alpha, and RGB is black under alpha 0).

use crate::dataset::{Dataset, ShapeEntry};
use crate::render::RgbaImage;
use crate::Result;

/// Choose up to `n` shapes of `category`: about a quarter real ones (if any), the rest
/// procedural, each group sampled evenly in manifest order. Deterministic.
pub fn pick_shapes<'a>(ds: &'a Dataset, category: &str, n: usize) -> Vec<&'a ShapeEntry> {
    let all: Vec<&ShapeEntry> = ds
        .all_shapes()
        .iter()
        .filter(|s| s.category == category)
        .collect();
    let real: Vec<&ShapeEntry> = all.iter().copied().filter(|s| s.is_real()).collect();
    let procedural: Vec<&ShapeEntry> = all.iter().copied().filter(|s| !s.is_real()).collect();
    let n_real = if procedural.is_empty() {
        n.min(real.len())
    } else {
        real.len().min(n.div_ceil(4))
    };
    let n_proc = (n - n_real).min(procedural.len());
    let even = |v: &[&'a ShapeEntry], k: usize| -> Vec<&'a ShapeEntry> {
        (0..k).map(|i| v[i * v.len() / k.max(1)]).collect()
    };
    let mut out = even(&procedural, n_proc);
    out.extend(even(&real, n_real));
    out
}

/// Box-filter downscale of an RGBA image (premultiplied, so edges stay clean), or a copy.
pub fn resize(img: &RgbaImage, size: u32) -> RgbaImage {
    if size == img.width && size == img.height {
        return img.clone();
    }
    let mut out = RgbaImage::new(size, size);
    let (sw, sh) = (
        img.width as f32 / size as f32,
        img.height as f32 / size as f32,
    );
    for y in 0..size {
        for x in 0..size {
            let (x0, x1) = (
                (x as f32 * sw) as u32,
                (((x + 1) as f32 * sw).ceil() as u32).min(img.width),
            );
            let (y0, y1) = (
                (y as f32 * sh) as u32,
                (((y + 1) as f32 * sh).ceil() as u32).min(img.height),
            );
            let mut acc = [0f32; 4];
            let mut n = 0f32;
            for yy in y0..y1.max(y0 + 1) {
                for xx in x0..x1.max(x0 + 1) {
                    let p = img.pixel(xx.min(img.width - 1), yy.min(img.height - 1));
                    let a = p[3] as f32 / 255.0;
                    acc[0] += p[0] as f32 * a;
                    acc[1] += p[1] as f32 * a;
                    acc[2] += p[2] as f32 * a;
                    acc[3] += a;
                    n += 1.0;
                }
            }
            let o = ((y * size + x) * 4) as usize;
            if acc[3] > 0.0 {
                for (c, v) in acc.iter().take(3).enumerate() {
                    out.data[o + c] = (v / acc[3]).round().clamp(0.0, 255.0) as u8;
                }
                out.data[o + 3] = (acc[3] / n * 255.0).round() as u8;
            }
        }
    }
    out
}

/// A `cols` x `rows` sheet of `thumb`-pixel views of `category`, composited on black, with
/// 2-pixel dark-grey separators. View `k % n_views` is used for the k-th cell.
pub fn contact_sheet(
    ds: &Dataset,
    category: &str,
    cols: u32,
    rows: u32,
    thumb: u32,
) -> Result<RgbaImage> {
    let shapes = pick_shapes(ds, category, (cols * rows) as usize);
    let gap = 2u32;
    let w = cols * thumb + (cols + 1) * gap;
    let h = rows * thumb + (rows + 1) * gap;
    let mut sheet = RgbaImage::new(w, h);
    for px in sheet.data.chunks_mut(4) {
        px.copy_from_slice(&[48, 48, 48, 255]);
    }
    for (k, s) in shapes.iter().enumerate() {
        let k = k as u32;
        let (cx, cy) = (k % cols, k / cols);
        let img = resize(&ds.load_view(s, (k as usize) % s.n_views.max(1))?, thumb);
        let (ox, oy) = (gap + cx * (thumb + gap), gap + cy * (thumb + gap));
        for y in 0..thumb {
            for x in 0..thumb {
                let p = img.pixel(x, y);
                let a = p[3] as u32;
                let o = (((oy + y) * w + ox + x) * 4) as usize;
                for (c, v) in p.iter().take(3).enumerate() {
                    sheet.data[o + c] = ((*v as u32 * a + 127) / 255) as u8;
                }
                sheet.data[o + 3] = 255;
            }
        }
    }
    // empty cells stay black
    for k in shapes.len() as u32..cols * rows {
        let (cx, cy) = (k % cols, k / cols);
        let (ox, oy) = (gap + cx * (thumb + gap), gap + cy * (thumb + gap));
        for y in 0..thumb {
            for x in 0..thumb {
                let o = (((oy + y) * w + ox + x) * 4) as usize;
                sheet.data[o..o + 4].copy_from_slice(&[0, 0, 0, 255]);
            }
        }
    }
    Ok(sheet)
}
