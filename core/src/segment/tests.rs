//! End-to-end tests of [`grabcut`] on synthetic images whose truth is known.

use super::*;
use crate::error::ErrorKind;
use crate::topology::rng::SplitMix64;
use alloc::vec;
use alloc::vec::Vec;

/// [`grabcut`] with the prompt's parts as arguments.
fn segment(image: &ImageView<'_>, rect: Rect, strokes: Option<&[u8]>, opts: &SegmentOptions) -> Result<Segmentation> {
    grabcut(image, &Prompt { rect, strokes }, opts)
}

/// A test image: RGB bytes, the true object mask.
struct Scene {
    w: usize,
    h: usize,
    rgb: Vec<u8>,
    truth: Vec<bool>,
}

impl Scene {
    fn view(&self) -> ImageView<'_> {
        ImageView::rgb(&self.rgb, self.w, self.h)
    }

    /// The truth's bounding box grown by `grow` of its size on each side, as a [`Rect`].
    fn box_around(&self, grow: f32) -> Rect {
        let b = grabcut::bounds(self.w, self.h, |i| self.truth[i]).unwrap();
        let (bw, bh) = ((b[2] - b[0]) as f32, (b[3] - b[1]) as f32);
        Rect::new(b[0] as f32 - grow * bw, b[1] as f32 - grow * bh, bw * (1.0 + 2.0 * grow), bh * (1.0 + 2.0 * grow))
    }

    fn iou(&self, seg: &Segmentation) -> f64 {
        let (mut i, mut u) = (0usize, 0usize);
        for p in 0..self.w * self.h {
            let (a, b) = (seg.is_object(p), self.truth[p]);
            i += (a && b) as usize;
            u += (a || b) as usize;
        }
        i as f64 / u.max(1) as f64
    }

    /// Fraction of the pixels where `region` holds that `seg` calls object.
    fn object_share(&self, seg: &Segmentation, region: impl Fn(usize, usize) -> bool) -> f64 {
        let (mut n, mut o) = (0usize, 0usize);
        for y in 0..self.h {
            for x in 0..self.w {
                if region(x, y) {
                    n += 1;
                    o += seg.is_object(y * self.w + x) as usize;
                }
            }
        }
        o as f64 / n.max(1) as f64
    }
}

fn noisy(rng: &mut SplitMix64, c: [u8; 3], amp: i32) -> [u8; 3] {
    c.map(|v| (v as i32 + (rng.next_u64() % (2 * amp as u64 + 1)) as i32 - amp).clamp(0, 255) as u8)
}

/// Clutter: blocks of `cell` pixels in colours from `palette`, with noise.
fn clutter(w: usize, h: usize, cell: usize, palette: &[[u8; 3]], seed: u64) -> Vec<[u8; 3]> {
    let mut rng = SplitMix64::new(seed);
    let (gw, gh) = (w.div_ceil(cell), h.div_ceil(cell));
    let blocks: Vec<[u8; 3]> = (0..gw * gh).map(|_| palette[(rng.next_u64() % palette.len() as u64) as usize]).collect();
    (0..w * h).map(|i| noisy(&mut rng, blocks[(i / w / cell) * gw + (i % w) / cell], 8)).collect()
}

const CLUTTER: [[u8; 3]; 6] = [[40, 60, 40], [120, 110, 90], [200, 200, 190], [60, 60, 120], [150, 80, 40], [90, 90, 90]];

/// An ellipse (with a stripe texture in two shades of its colour) on clutter.
fn ellipse_scene(w: usize, h: usize, seed: u64) -> Scene {
    let mut px = clutter(w, h, (w / 12).max(3), &CLUTTER, seed);
    let mut rng = SplitMix64::new(seed ^ 0xe111);
    let (cx, cy, rx, ry) = (w as f32 * 0.52, h as f32 * 0.47, w as f32 * 0.27, h as f32 * 0.33);
    let mut truth = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = ((x as f32 + 0.5 - cx) / rx, (y as f32 + 0.5 - cy) / ry);
            if dx * dx + dy * dy <= 1.0 {
                truth[y * w + x] = true;
                let shade = if ((x + y) / (w / 20).max(2)).is_multiple_of(2) { [230, 190, 20] } else { [200, 150, 10] };
                px[y * w + x] = noisy(&mut rng, shade, 6);
            }
        }
    }
    Scene { w, h, rgb: px.into_iter().flatten().collect(), truth }
}

#[test]
fn ellipse_on_clutter() {
    let s = ellipse_scene(240, 180, 1);
    let seg = segment(&s.view(), s.box_around(0.1), None, &SegmentOptions::default()).unwrap();
    assert_eq!(seg.grid, (240, 180), "small images are cut at full size");
    let iou = s.iou(&seg);
    assert!(iou > 0.97, "IoU {iou}");
}

#[test]
fn large_image_is_cut_on_a_smaller_grid_and_refined() {
    let s = ellipse_scene(1000, 760, 2);
    let opts = SegmentOptions::default();
    let seg = segment(&s.view(), s.box_around(0.08), None, &opts).unwrap();
    assert_eq!(seg.grid, (400, 304));
    assert_eq!(seg.alpha.len(), 1000 * 760);
    let iou = s.iou(&seg);
    assert!(iou > 0.97, "IoU {iou}");
    // The refinement follows the full-resolution edge better than plain upsampling of the cut.
    let plain = segment(&s.view(), s.box_around(0.08), None, &SegmentOptions { refine_radius: 0, ..opts }).unwrap();
    let iou_plain = s.iou(&plain);
    assert!(iou >= iou_plain, "refined {iou} < plain {iou_plain}");
}

#[test]
fn a_region_around_the_box_cuts_a_small_object_on_a_finer_grid() {
    // A small ellipse in a large image: on the whole image the grid is 400 wide; on the box's
    // region (margin 0.25 of its larger side) the cut runs at full resolution.
    let s = ellipse_scene(240, 180, 3);
    let mut rgb = vec![0u8; 1200 * 900 * 3];
    let mut truth = vec![false; 1200 * 900];
    let (ox, oy) = (700, 500);
    for y in 0..900 {
        for x in 0..1200 {
            let src = ((y * 7 + x * 3) % 180) * 240 + (x * 5 + y) % 240;
            let inside = (ox..ox + 240).contains(&x) && (oy..oy + 180).contains(&y);
            let i = if inside { (y - oy) * 240 + (x - ox) } else { src };
            rgb[(y * 1200 + x) * 3..][..3].copy_from_slice(&s.rgb[i * 3..i * 3 + 3]);
            truth[y * 1200 + x] = inside && s.truth[i];
        }
    }
    let big = Scene { w: 1200, h: 900, rgb, truth };
    let rect = big.box_around(0.1);
    let whole = segment(&big.view(), rect, None, &SegmentOptions::default()).unwrap();
    let region = segment(&big.view(), rect, None, &SegmentOptions { region_margin: 0.25, ..Default::default() }).unwrap();
    assert_eq!(whole.grid, (400, 300));
    assert!(region.grid.0 < 400 && region.grid.0 >= 200, "{:?}", region.grid);
    let (iw, ir) = (big.iou(&whole), big.iou(&region));
    assert!(ir > 0.95 && ir >= iw - 0.01, "region {ir}, whole {iw}");
    // Outside the box nothing is object; an object stroke outside the region still counts.
    let [x0, y0, x1, y1] = region.rect;
    assert!((0..1200 * 900).all(|i| !region.is_object(i) || ((x0..x1).contains(&(i % 1200)) && (y0..y1).contains(&(i / 1200)))));
    let mut strokes = vec![STROKE_NONE; 1200 * 900];
    strokes[10 * 1200 + 10] = STROKE_OBJECT;
    let stroked = segment(&big.view(), rect, Some(&strokes), &SegmentOptions { region_margin: 0.25, ..Default::default() }).unwrap();
    assert!(stroked.is_object(10 * 1200 + 10));
    assert!(matches!(SegmentOptions { region_margin: f32::NAN, ..Default::default() }.validate(), Err(e) if e.kind() == ErrorKind::InvalidOptions));
}

#[test]
fn rgba_input_gives_the_rgb_result() {
    let s = ellipse_scene(120, 90, 3);
    let rgba: Vec<u8> = s.rgb.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 77]).collect();
    let a = segment(&s.view(), s.box_around(0.1), None, &SegmentOptions::default()).unwrap();
    let b = segment(&ImageView::rgba(&rgba, s.w, s.h), s.box_around(0.1), None, &SegmentOptions::default()).unwrap();
    assert_eq!(a, b);
}

#[test]
fn deterministic() {
    let s = ellipse_scene(700, 500, 4);
    let opts = SegmentOptions::default();
    let a = segment(&s.view(), s.box_around(0.12), None, &opts).unwrap();
    let b = segment(&s.view(), s.box_around(0.12), None, &opts).unwrap();
    assert_eq!(a, b);
}

/// Inside the box next to the object: a patch of a colour found nowhere outside the box, which a
/// box alone cannot tell from the object.
fn scene_with_intruder(w: usize, h: usize) -> (Scene, [usize; 4]) {
    let mut s = ellipse_scene(w, h, 5);
    let b = grabcut::bounds(w, h, |i| s.truth[i]).unwrap();
    // A patch in the box's top-left corner region, clear of the ellipse.
    let patch = [b[0], b[1], b[0] + (b[2] - b[0]) / 5, b[1] + (b[3] - b[1]) / 5];
    let mut rng = SplitMix64::new(99);
    for y in patch[1]..patch[3] {
        for x in patch[0]..patch[2] {
            let i = y * w + x;
            if !s.truth[i] {
                let c = noisy(&mut rng, [240, 40, 200], 6);
                s.rgb[i * 3..i * 3 + 3].copy_from_slice(&c);
            }
        }
    }
    (s, patch)
}

#[test]
fn background_stroke_flips_a_wrongly_kept_region() {
    let (s, patch) = scene_with_intruder(300, 220);
    let rect = s.box_around(0.02);
    let in_patch = |x: usize, y: usize| x >= patch[0] && x < patch[2] && y >= patch[1] && y < patch[3] && !s.truth[y * s.w + x];
    let opts = SegmentOptions::default();
    let before = segment(&s.view(), rect, None, &opts).unwrap();
    let kept = s.object_share(&before, in_patch);
    assert!(kept > 0.5, "premise: the box alone keeps the patch ({kept})");
    // One short background stroke across the patch.
    let mut hints = vec![STROKE_NONE; s.w * s.h];
    let (sy, sx0, sx1) = ((patch[1] + patch[3]) / 2, patch[0] + 2, (patch[0] + patch[2]) / 2);
    for x in sx0..sx1 {
        hints[sy * s.w + x] = STROKE_BACKGROUND;
    }
    let after = segment(&s.view(), rect, Some(&hints), &opts).unwrap();
    let kept = s.object_share(&after, in_patch);
    assert!(kept < 0.05, "the stroke should drop the patch ({kept} kept)");
    let iou = s.iou(&after);
    assert!(iou > 0.95 && iou > s.iou(&before), "IoU {iou}");
}

#[test]
fn object_stroke_flips_a_wrongly_dropped_region() {
    // The ellipse has a "handle" in a colour that the background has plenty of.
    let (w, h) = (300, 220);
    let mut s = ellipse_scene(w, h, 6);
    let handle = [(w as f32 * 0.79) as usize, (h as f32 * 0.35) as usize, (w as f32 * 0.9) as usize, (h as f32 * 0.6) as usize];
    let mut rng = SplitMix64::new(7);
    for y in handle[1]..handle[3] {
        for x in handle[0]..handle[2] {
            let i = y * w + x;
            s.truth[i] = true;
            let c = noisy(&mut rng, CLUTTER[2], 8);
            s.rgb[i * 3..i * 3 + 3].copy_from_slice(&c);
        }
    }
    let rect = s.box_around(0.06);
    let in_handle = |x: usize, y: usize| x >= handle[0] + 3 && x < handle[2] && y >= handle[1] && y < handle[3] && {
        let (dx, dy) = ((x as f32 + 0.5 - w as f32 * 0.52) / (w as f32 * 0.27), (y as f32 + 0.5 - h as f32 * 0.47) / (h as f32 * 0.33));
        dx * dx + dy * dy > 1.0
    };
    let opts = SegmentOptions::default();
    let before = segment(&s.view(), rect, None, &opts).unwrap();
    let kept = s.object_share(&before, in_handle);
    assert!(kept < 0.5, "premise: the box alone drops the handle ({kept} kept)");
    // One object stroke down the handle.
    let mut hints = vec![STROKE_NONE; w * h];
    let sx = (handle[0] + handle[2]) / 2;
    for y in handle[1] + 3..handle[3] - 3 {
        hints[y * w + sx] = STROKE_OBJECT;
    }
    let after = segment(&s.view(), rect, Some(&hints), &opts).unwrap();
    let kept = s.object_share(&after, in_handle);
    assert!(kept > 0.9, "the stroke should bring the handle back ({kept} kept)");
    assert!(s.iou(&after) > s.iou(&before));
}

#[test]
fn strokes_are_enforced_pixel_exactly() {
    let s = ellipse_scene(200, 150, 8);
    let rect = s.box_around(0.1);
    let mut hints = vec![STROKE_NONE; s.w * s.h];
    // Background in the middle of the object, object outside the box.
    hints[75 * 200 + 104] = STROKE_BACKGROUND;
    hints[2 * 200 + 3] = STROKE_OBJECT;
    let seg = segment(&s.view(), rect, Some(&hints), &SegmentOptions::default()).unwrap();
    assert_eq!(seg.alpha[75 * 200 + 104], 0);
    assert_eq!(seg.alpha[2 * 200 + 3], 255);
    // Nothing else outside the box.
    let [x0, y0, x1, y1] = seg.rect;
    for y in 0..s.h {
        for x in 0..s.w {
            if !(x0..x1).contains(&x) || !(y0..y1).contains(&y) {
                assert_eq!(seg.alpha[y * s.w + x] > 0, (x, y) == (3, 2), "({x}, {y})");
            }
        }
    }
}

#[test]
fn a_box_past_the_edges_is_clipped() {
    let s = ellipse_scene(160, 120, 9);
    let opts = SegmentOptions::default();
    let a = segment(&s.view(), Rect::new(-50.0, -20.0, 400.0, 100.0), None, &opts).unwrap();
    let b = segment(&s.view(), Rect::new(0.0, 0.0, 160.0, 80.0), None, &opts).unwrap();
    assert_eq!(a.rect, [0, 0, 160, 80]);
    assert_eq!(a, b);
    // The whole image as the box: the band inside the edge seeds the background; the object is found.
    let whole = segment(&s.view(), Rect::new(0.0, 0.0, 160.0, 120.0), None, &opts).unwrap();
    assert!(s.iou(&whole) > 0.8, "whole-image box: IoU {}", s.iou(&whole));
}

#[test]
fn rect_clip_rounds_to_pixel_centres() {
    assert_eq!(Rect::new(0.5, 0.5, 2.0, 2.0).clip(10, 10).unwrap(), [0, 0, 2, 2]);
    assert_eq!(Rect::new(0.6, 0.0, 1.0, 10.0).clip(10, 10).unwrap(), [1, 0, 2, 10]);
    assert_eq!(Rect::new(-3.0, 8.0, 100.0, 100.0).clip(10, 10).unwrap(), [0, 8, 10, 10]);
    assert_eq!(Rect::new(0.6, 0.0, 0.5, 10.0).clip(10, 10).unwrap_err().kind(), ErrorKind::InvalidPrompt);
}

#[test]
fn malformed_prompts_are_typed_errors() {
    let s = ellipse_scene(40, 30, 10);
    let o = SegmentOptions::default();
    let bad = |r: Rect| segment(&s.view(), r, None, &o).unwrap_err();
    for r in [
        Rect::new(40.0, 0.0, 5.0, 5.0),
        Rect::new(0.0, 30.0, 5.0, 5.0),
        Rect::new(-10.0, 0.0, 10.0, 5.0),
        Rect::new(0.0, -6.0, 5.0, 5.0),
        Rect::new(1e30, 0.0, 5.0, 5.0),
        Rect::new(3.0, 3.0, 0.0, 5.0),
        Rect::new(3.0, 3.0, 5.0, 0.0),
        Rect::new(3.0, 3.0, -5.0, 5.0),
        Rect::new(3.0, 3.0, 5.0, -1.0),
        Rect::new(f32::NAN, 3.0, 5.0, 5.0),
        Rect::new(3.0, 3.0, f32::INFINITY, 5.0),
        Rect::new(3.0, f32::NEG_INFINITY, 5.0, 5.0),
        Rect::new(3.0, 3.0, 5.0, f32::NAN),
    ] {
        let e = bad(r);
        assert_eq!(e.kind(), ErrorKind::InvalidPrompt, "{r:?}: {e}");
    }
    let r = Rect::new(5.0, 5.0, 20.0, 20.0);
    let e = segment(&s.view(), r, Some(&[0u8; 10]), &o).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidPrompt);
    let mut hints = vec![0u8; 40 * 30];
    hints[7] = 3;
    let e = segment(&s.view(), r, Some(&hints), &o).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidPrompt);
    assert!(e.message().contains("(7, 0)"), "{e}");
}

#[test]
fn bad_images_and_options_are_typed_errors() {
    let r = Rect::new(0.0, 0.0, 4.0, 4.0);
    let o = SegmentOptions::default();
    let px = [0u8; 48];
    assert_eq!(segment(&ImageView::rgb(&px, 4, 5), r, None, &o).unwrap_err().kind(), ErrorKind::InvalidImage);
    assert_eq!(segment(&ImageView::rgb(&px, 0, 4), r, None, &o).unwrap_err().kind(), ErrorKind::InvalidImage);
    // Too many pixels: rejected before anything is allocated.
    let huge = ImageView::rgba(&px, 1 << 14, 1 << 14);
    assert_eq!(segment(&huge, r, None, &o).unwrap_err().kind(), ErrorKind::LimitExceeded);
    let img = ImageView::rgb(&px, 4, 4);
    for bad in [
        SegmentOptions { iterations: 0, ..o },
        SegmentOptions { iterations: MAX_ITERATIONS + 1, ..o },
        SegmentOptions { components: 0, ..o },
        SegmentOptions { components: 9, ..o },
        SegmentOptions { gamma: f32::NAN, ..o },
        SegmentOptions { gamma: -1.0, ..o },
        SegmentOptions { max_side: 8, ..o },
        SegmentOptions { max_side: MAX_GRID_SIDE + 1, ..o },
        SegmentOptions { refine_radius: MAX_REFINE_RADIUS + 1, ..o },
        SegmentOptions { refine_eps: 0.0, ..o },
        SegmentOptions { refine_eps: f32::INFINITY, ..o },
        SegmentOptions { min_island: 1.5, ..o },
        SegmentOptions { min_island: f32::NAN, ..o },
    ] {
        assert_eq!(segment(&img, r, None, &bad).unwrap_err().kind(), ErrorKind::InvalidOptions, "{bad:?}");
    }
}

#[test]
fn tiny_and_flat_images_do_not_panic() {
    let o = SegmentOptions::default();
    for (w, h) in [(1, 1), (1, 7), (7, 1), (2, 2), (3, 2), (17, 1)] {
        let px: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 256) as u8).collect();
        let img = ImageView::rgb(&px, w, h);
        for r in [Rect::new(0.0, 0.0, w as f32, h as f32), Rect::new(0.0, 0.0, 1.0, 1.0), Rect::new(-1.0, -1.0, 1.6, 1.6)] {
            let seg = segment(&img, r, None, &o).unwrap();
            assert_eq!(seg.alpha.len(), w * h);
        }
        let hints = vec![STROKE_OBJECT; w * h];
        let seg = segment(&img, Rect::new(0.0, 0.0, 1.0, 1.0), Some(&hints), &o).unwrap();
        assert!(seg.alpha.iter().all(|&a| a == 255));
        let hints = vec![STROKE_BACKGROUND; w * h];
        let seg = segment(&img, Rect::new(0.0, 0.0, w as f32, h as f32), Some(&hints), &o).unwrap();
        assert!(seg.alpha.iter().all(|&a| a == 0));
    }
    // A flat image (beta = 0): no panic, the box is all one label.
    let px = vec![128u8; 50 * 40 * 3];
    let seg = segment(&ImageView::rgb(&px, 50, 40), Rect::new(10.0, 10.0, 20.0, 20.0), None, &o).unwrap();
    assert_eq!(seg.alpha.len(), 2000);
}

/// An object the colour models cannot tell from its background (here: nothing but the flat
/// background inside the box) must not come back as an empty mask: the cut that empties the box is
/// dropped and the last labelling with an object (the box itself) stays.
#[test]
fn a_cut_that_empties_the_box_keeps_the_last_labelling_with_an_object() {
    let px = vec![200u8; 64 * 48 * 3];
    let seg = segment(&ImageView::rgb(&px, 64, 48), Rect::new(16.0, 12.0, 24.0, 20.0), None, &SegmentOptions::default()).unwrap();
    let inside = |i: usize| (16..40).contains(&(i % 64)) && (12..32).contains(&(i / 64));
    assert!(seg.area() >= 24 * 20 * 3 / 4, "area {} of the 480-pixel box", seg.area());
    assert!((0..64 * 48).all(|i| !seg.is_object(i) || inside(i)), "object only inside the box");
}

#[test]
fn random_prompts_never_panic() {
    let mut rng = SplitMix64::new(0xf00d);
    let o = SegmentOptions { max_side: 24, ..SegmentOptions::default() };
    for case in 0..150 {
        let (w, h) = (1 + (rng.next_u64() % 40) as usize, 1 + (rng.next_u64() % 40) as usize);
        let px: Vec<u8> = (0..w * h * 4).map(|_| rng.next_u64() as u8).collect();
        let f = |rng: &mut SplitMix64, n: usize| (rng.next_f64() * 1.4 - 0.2) as f32 * n as f32;
        let r = Rect::new(f(&mut rng, w), f(&mut rng, h), f(&mut rng, w), f(&mut rng, h));
        let hints: Option<Vec<u8>> = (case % 2 == 0).then(|| (0..w * h).map(|_| (rng.next_u64() % 7).min(2) as u8).collect());
        match segment(&ImageView::rgba(&px, w, h), r, hints.as_deref(), &o) {
            Ok(seg) => assert_eq!(seg.alpha.len(), w * h),
            Err(e) => assert_eq!(e.kind(), ErrorKind::InvalidPrompt, "case {case}: {e}"),
        }
    }
}

/// In the box's corner, next to the object, a patch in one of the object's colours that the
/// background outside the box also has (a strip along the top of the image): both colour models
/// explain it, so only its place in the box says it is background.
fn scene_with_ambiguous_corner(w: usize, h: usize) -> (Scene, Rect, [usize; 4]) {
    let mut s = ellipse_scene(w, h, 1);
    let rect = s.box_around(0.1);
    let [x0, y0, x1, y1] = rect.clip(w, h).unwrap();
    let patch = [x0, y0, x0 + (x1 - x0) / 4, y0 + (y1 - y0) / 4];
    let mut rng = SplitMix64::new(21);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let in_patch = (patch[0]..patch[2]).contains(&x) && (patch[1]..patch[3]).contains(&y);
            if !s.truth[i] && (in_patch || y < y0 / 2) {
                let c = noisy(&mut rng, [200, 150, 10], 6);
                s.rgb[i * 3..i * 3 + 3].copy_from_slice(&c);
            }
        }
    }
    (s, rect, patch)
}

/// The spatial prior (`edge_prior`) charges object near the box's edges: the more it charges, the
/// less of an ambiguous patch in the box's corner is object, and an object in the middle of its
/// box is untouched.
#[test]
fn the_edge_prior_keeps_object_off_the_box_edges() {
    let (s, rect, patch) = scene_with_ambiguous_corner(240, 180);
    let in_patch = |x: usize, y: usize| (patch[0]..patch[2]).contains(&x) && (patch[1]..patch[3]).contains(&y) && !s.truth[y * s.w + x];
    let mut shares = Vec::new();
    for prior in [0.0, 2.0, 8.0, 50.0] {
        let seg = segment(&s.view(), rect, None, &SegmentOptions { edge_prior: prior, ..SegmentOptions::default() }).unwrap();
        let share = s.object_share(&seg, in_patch);
        if let Some(&last) = shares.last() {
            assert!(share <= last + 1e-9, "edge_prior {prior}: {share} of the patch is object, more than {last} with less prior");
        }
        shares.push(share);
    }
    assert!(shares[0] > 0.5 && shares[3] < 0.05, "without the prior the patch is kept, with a strong one dropped ({shares:?})");
    let e = ellipse_scene(240, 180, 1);
    for prior in [0.0, 2.0, 8.0] {
        let iou = e.iou(&segment(&e.view(), e.box_around(0.1), None, &SegmentOptions { edge_prior: prior, ..SegmentOptions::default() }).unwrap());
        assert!(iou > 0.97, "edge_prior {prior}: IoU {iou}");
    }
    for bad in [-1.0, 51.0, f32::NAN] {
        assert!(matches!(SegmentOptions { edge_prior: bad, ..SegmentOptions::default() }.validate(), Err(e) if e.kind() == ErrorKind::InvalidOptions), "{bad}");
    }
}
