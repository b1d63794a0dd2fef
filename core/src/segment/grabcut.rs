//! The GrabCut iterations on one (already downscaled) grid (Rother, Kolmogorov & Blake,
//! "GrabCut: Interactive Foreground Extraction using Iterated Graph Cuts", SIGGRAPH 2004, section
//! 3): assign each pixel its most likely component, refit both colour models, and cut the
//! 8-connected grid with the contrast-sensitive smoothness term
//! `V(m, n) = gamma / dist(m, n) * exp(-beta |z_m - z_n|^2)`, `beta = 1 / (2 <|z_m - z_n|^2>)`
//! over all neighbouring pairs of the image.
//!
//! Energies are turned into integer capacities ([`UNITS`] per nat) so the cut is exact and the
//! same on every machine.

use alloc::vec;
use alloc::vec::Vec;

use super::gmm::{orchard_bouman, Gmm, Stats};
use super::maxflow::GraphBuilder;
use crate::error::{try_collect, try_push, try_vec, try_with_capacity, Result};

/// What the cut's per-cell buffers are called in an out-of-memory error.
const WHAT: &str = "the segmentation's per-cell terms";
const SAMPLES: &str = "the segmentation's colour samples";

/// Trimap code: known background (outside the box, or a background stroke).
pub const BG: u8 = 0;
/// Trimap code: to be decided by the cut.
pub const UNKNOWN: u8 = 1;
/// Trimap code: known object (an object stroke).
pub const FG: u8 = 2;

/// Fixed-point units of capacity per nat of energy.
pub const UNITS: f32 = 32.0;
/// Largest difference of data terms a pixel can carry, nats (a colour far outside both models).
const MAX_DATA: f32 = 200.0;

/// What the iterations need besides the grid.
#[derive(Debug, Clone, Copy)]
pub struct Params<'a> {
    /// Most iterations (stops earlier when no label changes).
    pub iterations: u32,
    /// Components per colour model.
    pub components: usize,
    /// Smoothness weight.
    pub gamma: f32,
    /// When set, only known background inside this grid rectangle `[x0, y0, x1, y1)` (and
    /// background strokes anywhere) feeds the background model.
    pub bg_region: Option<[usize; 4]>,
    /// When set, added to each cell's object cost (nats): a spatial prior.
    pub fg_penalty: Option<&'a [f32]>,
}

/// Run GrabCut on a `w x h` grid of colours (0..255). `trimap` holds [`BG`] / [`UNKNOWN`] / [`FG`];
/// `stroked` marks the cells the user painted (background or object); `alpha` is the initial
/// labelling (true = object) and receives the result. Returns the number of iterations run.
///
/// Painted cells also count more in their side's colour model: together as much as one average
/// component of it (`1 / components` of the side's pixels), so that a short stroke across a
/// wrongly labelled region moves the region's colour to the stroke's side, not only the stroked
/// cells (with weight 1, a 1-pixel line is lost among the box's pixels).
pub fn run(w: usize, h: usize, colours: &[[f32; 3]], trimap: &[u8], stroked: Option<&[bool]>, alpha: &mut [bool], p: &Params<'_>) -> Result<u32> {
    debug_assert!(colours.len() == w * h && trimap.len() == w * h && alpha.len() == w * h);
    for (a, &t) in alpha.iter_mut().zip(trimap) {
        match t {
            BG => *a = false,
            FG => *a = true,
            _ => {}
        }
    }
    // The cut only needs the pixels that are not known background, and one ring around them (known
    // background: its pairwise terms with the inside are what keeps the object off the box edge).
    let Some([rx0, ry0, rx1, ry1]) = bounds(w, h, |i| trimap[i] != BG) else { return Ok(0) };
    if !trimap.contains(&UNKNOWN) {
        return Ok(0);
    }
    let (rx0, ry0, rx1, ry1) = (rx0.saturating_sub(1), ry0.saturating_sub(1), (rx1 + 1).min(w), (ry1 + 1).min(h));
    let (rw, rh) = (rx1 - rx0, ry1 - ry0);
    let node = |x: usize, y: usize| (y - ry0) * rw + (x - rx0);

    // Pairwise terms, fixed across iterations.
    let beta = beta(w, h, colours);
    let gamma_units = p.gamma * UNITS;
    let link_cap = |a: [f32; 3], b: [f32; 3], inv_dist: f32| -> i32 {
        let d = sq(a[0] - b[0]) + sq(a[1] - b[1]) + sq(a[2] - b[2]);
        libm::roundf(gamma_units * inv_dist * libm::expf(-beta * d)) as i32
    };
    let diag = core::f32::consts::FRAC_1_SQRT_2;
    let mut gb = GraphBuilder::new(rw * rh, rw * rh * 4)?;
    let mut max_sum = try_vec(rw * rh, 0i32, WHAT)?;
    for y in ry0..ry1 {
        for x in rx0..rx1 {
            let i = y * w + x;
            let z = colours[i];
            let mut link = |xx: usize, yy: usize, inv: f32, gb: &mut GraphBuilder| {
                let c = link_cap(z, colours[yy * w + xx], inv);
                if c > 0 {
                    let (u, v) = (node(x, y), node(xx, yy));
                    gb.add_edge(u, v, c, c);
                    max_sum[u] += c;
                    max_sum[v] += c;
                }
            };
            if x + 1 < rx1 {
                link(x + 1, y, 1.0, &mut gb);
            }
            if y + 1 < ry1 {
                link(x, y + 1, 1.0, &mut gb);
                if x + 1 < rx1 {
                    link(x + 1, y + 1, diag, &mut gb);
                }
                if x > rx0 {
                    link(x - 1, y + 1, diag, &mut gb);
                }
            }
        }
    }
    // A hard constraint must cost more than cutting all of a pixel's pairwise links.
    let hard = max_sum.iter().copied().max().unwrap_or(0) as i64 + 1;
    drop(max_sum);
    let mut graph = gb.build()?;

    // Weights of the painted cells.
    let k = p.components;
    let (mut wfg, mut wbg) = (1.0f64, 1.0f64);
    if let Some(st) = stroked {
        let (mut sf, mut sb) = (0usize, 0usize);
        for i in 0..w * h {
            if st[i] {
                if trimap[i] == FG {
                    sf += 1;
                } else {
                    sb += 1;
                }
            }
        }
        let nf = alpha.iter().filter(|&&a| a).count().max(sf);
        let nb = w * h - nf;
        if sf > 0 {
            wfg = (nf as f64 / k as f64 / sf as f64).max(1.0);
        }
        if sb > 0 {
            wbg = (nb as f64 / k as f64 / sb as f64).max(1.0);
        }
    }
    let outside_region = |i: usize| match p.bg_region {
        Some([x0, y0, x1, y1]) => {
            let (x, y) = (i % w, i / w);
            x < x0 || x >= x1 || y < y0 || y >= y1
        }
        None => false,
    };
    let weight = |i: usize| match stroked {
        Some(st) if st[i] => {
            if trimap[i] == FG {
                wfg
            } else {
                wbg
            }
        }
        _ if outside_region(i) => 0.0,
        _ => 1.0,
    };

    // Initial colour models: Orchard-Bouman clusters of each side of the initial labelling.
    let mut comp = try_vec(w * h, 0u8, WHAT)?;
    {
        let n_fg = alpha.iter().filter(|&&a| a).count();
        let n_bg = (0..w * h).filter(|&i| !alpha[i] && weight(i) > 0.0).count();
        let mut fg_idx: Vec<u32> = try_with_capacity(n_fg, SAMPLES)?;
        let mut bg_idx: Vec<u32> = try_with_capacity(n_bg, SAMPLES)?;
        for (i, &a) in alpha.iter().enumerate() {
            if a {
                fg_idx.push(i as u32);
            } else if weight(i) > 0.0 {
                bg_idx.push(i as u32);
            }
        }
        orchard_bouman(colours, weight, &mut fg_idx, k, &mut comp)?;
        orchard_bouman(colours, weight, &mut bg_idx, k, &mut comp)?;
    }
    let (mut fg, mut bg) = fit(colours, alpha, &comp, k, weight);

    let mut diff = try_vec(rw * rh, 0i64, WHAT)?;
    let mut run = 0;
    for it in 0..p.iterations {
        run = it + 1;
        // 1. Components: each pixel's most likely component of its current side.
        for i in 0..w * h {
            comp[i] = (if alpha[i] { fg.cost(colours[i]).1 } else { bg.cost(colours[i]).1 }) as u8;
        }
        // 2. Refit.
        (fg, bg) = fit(colours, alpha, &comp, k, weight);
        // 3. Cut: source = object. The source link carries the cost of background, the sink link
        // the cost of object; only their difference matters.
        for y in ry0..ry1 {
            for x in rx0..rx1 {
                let i = y * w + x;
                diff[node(x, y)] = match trimap[i] {
                    BG => -hard,
                    FG => hard,
                    _ => {
                        let z = colours[i];
                        let prior = p.fg_penalty.map_or(0.0, |f| f[i]);
                        let d = (bg.cost(z).0 - fg.cost(z).0 - prior).clamp(-MAX_DATA, MAX_DATA);
                        libm::roundf(d * UNITS) as i64
                    }
                };
            }
        }
        graph.reset_differences(&diff);
        graph.maxflow();
        // A cut that leaves no object inside the box is never the answer to a box prompt (the
        // background model explains the object as well as the object model does, e.g. a white
        // chair against white clouds): keep the last labelling that had an object and stop.
        let any_object = (ry0..ry1).any(|y| (rx0..rx1).any(|x| trimap[y * w + x] != BG && graph.source_side(node(x, y))));
        if !any_object {
            break;
        }
        let mut changed = 0usize;
        for y in ry0..ry1 {
            for x in rx0..rx1 {
                let i = y * w + x;
                if trimap[i] == UNKNOWN {
                    let a = graph.source_side(node(x, y));
                    changed += (a != alpha[i]) as usize;
                    alpha[i] = a;
                }
            }
        }
        if changed == 0 {
            break;
        }
    }
    Ok(run)
}

#[inline]
fn sq(x: f32) -> f32 {
    x * x
}

/// `1 / (2 <|z_m - z_n|^2>)` over all 8-neighbour pairs (0 for a flat image).
fn beta(w: usize, h: usize, colours: &[[f32; 3]]) -> f32 {
    let mut sum = 0f64;
    let mut count = 0u64;
    let d = |a: [f32; 3], b: [f32; 3]| (sq(a[0] - b[0]) + sq(a[1] - b[1]) + sq(a[2] - b[2])) as f64;
    for y in 0..h {
        for x in 0..w {
            let z = colours[y * w + x];
            if x + 1 < w {
                sum += d(z, colours[y * w + x + 1]);
                count += 1;
            }
            if y + 1 < h {
                sum += d(z, colours[(y + 1) * w + x]);
                count += 1;
                if x + 1 < w {
                    sum += d(z, colours[(y + 1) * w + x + 1]);
                    count += 1;
                }
                if x > 0 {
                    sum += d(z, colours[(y + 1) * w + x - 1]);
                    count += 1;
                }
            }
        }
    }
    if count == 0 || sum <= 0.0 {
        return 0.0;
    }
    (count as f64 / (2.0 * sum)) as f32
}

/// Fit the object and background models from the labelling and the component assignment.
fn fit(colours: &[[f32; 3]], alpha: &[bool], comp: &[u8], k: usize, weight: impl Fn(usize) -> f64) -> (Gmm, Gmm) {
    let mut fs = vec![Stats::default(); k];
    let mut bs = vec![Stats::default(); k];
    for i in 0..colours.len() {
        let wt = weight(i);
        if wt <= 0.0 {
            continue;
        }
        let c = (comp[i] as usize).min(k - 1);
        if alpha[i] {
            fs[c].add_weighted(colours[i], wt);
        } else {
            bs[c].add_weighted(colours[i], wt);
        }
    }
    (Gmm::fit(&fs), Gmm::fit(&bs))
}

/// Bounding box `[x0, y0, x1, y1)` of the pixels where `f` holds.
pub fn bounds(w: usize, h: usize, f: impl Fn(usize) -> bool) -> Option<[usize; 4]> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for y in 0..h {
        for x in 0..w {
            if f(y * w + x) {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        }
    }
    (x1 > x0).then_some([x0, y0, x1, y1])
}

/// Drop 8-connected object components smaller than `min_fraction` of the largest one, unless they
/// hold an object stroke.
pub fn remove_islands(w: usize, h: usize, alpha: &mut [bool], trimap: &[u8], min_fraction: f32) -> Result<()> {
    if min_fraction <= 0.0 {
        return Ok(());
    }
    const NONE: u32 = u32::MAX;
    const ISLANDS: &str = "the segmentation's object components";
    let mut label = try_vec(w * h, NONE, ISLANDS)?;
    let mut sizes: Vec<usize> = Vec::new();
    let mut pinned: Vec<bool> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !alpha[start] || label[start] != NONE {
            continue;
        }
        let id = sizes.len() as u32;
        let (mut n, mut pin) = (0usize, false);
        label[start] = id;
        try_push(&mut stack, start, ISLANDS)?;
        while let Some(i) = stack.pop() {
            n += 1;
            pin |= trimap[i] == FG;
            let (x, y) = (i % w, i / w);
            for (dx, dy) in [(-1i64, -1i64), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                    continue;
                }
                let j = yy as usize * w + xx as usize;
                if alpha[j] && label[j] == NONE {
                    label[j] = id;
                    try_push(&mut stack, j, ISLANDS)?;
                }
            }
        }
        try_push(&mut sizes, n, ISLANDS)?;
        try_push(&mut pinned, pin, ISLANDS)?;
    }
    let Some(&largest) = sizes.iter().max() else { return Ok(()) };
    let keep: Vec<bool> = try_collect(sizes.iter().zip(&pinned).map(|(&s, &p)| p || s as f32 >= min_fraction * largest as f32), ISLANDS)?;
    for (a, &l) in alpha.iter_mut().zip(&label) {
        if *a && !keep[l as usize] {
            *a = false;
        }
    }
    Ok(())
}
