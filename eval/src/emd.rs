//! Earth Mover's Distance between equal-size point sets: the minimum-cost perfect matching under the
//! Euclidean (not squared) cost, reported as the **mean per-point L2** of the matching (the authors'
//! README EMD, printed `x100`).
//!
//! # Algorithm
//! Bertsekas' forward auction (Gauss–Seidel: one bidder at a time) with epsilon scaling:
//!
//! * Persons are the points of `a`, objects the points of `b`, the benefit of `i` for `j` is
//!   `-|a_i - b_j| - p_j`. An unassigned person bids for its best object `j1`, raising `p_j1` by
//!   `v1 - v2 + eps` (`v2`: second best value), and evicts the previous owner.
//! * **Epsilon schedule.** `eps_0 = D / 4` (`D` = diagonal of the bounding box of `a ∪ b`), or
//!   [`EmdOptions::eps_initial`]. After each phase (all persons assigned, prices kept, assignment reset
//!   for the next phase) the mean cost `P` of the current matching is computed, and the run stops when
//!   `eps <= rel_gap * P`, or `eps <= abs_eps`, or `eps <= 1e-6 * D` (the `f32` floor). Otherwise
//!   `eps <- max(eps / scale_factor, 0.9 * rel_gap * P)`.
//! * **Gap bound.** At the end of a phase every person is within `eps` of its best object
//!   (eps-complementary slackness), so the total cost is within `n * eps` of the optimum: the returned
//!   mean is within `eps` of the exact EMD, i.e. relative gap `<= rel_gap` with the default stop.
//!   [`EmdResult::gap_bound`] is that `eps`. The final prices also give the dual (weak LP duality)
//!   bound `LB = mean_i min_j (c_ij + p_j) - mean_j p_j <= OPT`, reported as
//!   [`EmdResult::lower_bound`]: `mean - lower_bound` is the measured gap (usually well below `eps`).
//! * **Candidate caches** (Bertsekas' "k best objects"): each person keeps its `K` best objects from its
//!   last search plus the `(K+1)`-th value `t`. Prices only rise, so no object outside the cache can be
//!   worth more than `t` now; a bid looks only at the cache and searches again when the best cached
//!   value has dropped below `t`. Using `max(v2_cache, t)` as the second-best value keeps eps-CS exact.
//!   Caches are refreshed for everybody (in parallel) at the start of each phase.
//! * **Price kd-tree.** Searches are branch and bound over a kd-tree of `b` whose nodes store their
//!   bounding box and the minimum price below them: nothing in a node is worth more than
//!   `-dist(a_i, box) - min price`. A price rise updates the minima up the tree (O(log n)). This makes
//!   a search sub-linear instead of O(n); results are identical to a full scan.
//!
//! Costs and prices are `f32` during the auction; the reported mean is recomputed in `f64`.

use serde::{Deserialize, Serialize};
use tmnet_lite::geometry::{bounding_box, sq_dist_f64, widest_axis};

/// Options of [`emd`] / [`emd_assignment`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmdOptions {
    /// Stop once the final `eps` (a bound on `mean - optimum`) is at most `rel_gap` times the mean cost.
    pub rel_gap: f64,
    /// Also stop once `eps <= abs_eps` (0: unused).
    pub abs_eps: f64,
    /// `eps` is divided by this factor between phases (> 1).
    pub scale_factor: f64,
    /// First-phase `eps` (default `D / 4`, `D` the bounding-box diagonal).
    pub eps_initial: Option<f64>,
    /// Number of cached candidate objects per person.
    pub candidates: usize,
    /// Give up after this many bids (0: `4000 * n + 10^6`).
    pub max_bids: u64,
}

impl Default for EmdOptions {
    fn default() -> Self {
        Self { rel_gap: 1e-3, abs_eps: 0.0, scale_factor: 5.0, eps_initial: None, candidates: 10, max_bids: 0 }
    }
}

/// Full result of [`emd_assignment`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmdResult {
    /// Mean per-point Euclidean distance of the matching (`f64`).
    pub mean: f64,
    /// Final `eps`: `mean - EMD_exact <= gap_bound`.
    pub gap_bound: f64,
    /// Dual lower bound on the exact EMD (up to `f32` rounding of the prices): `lower_bound <= EMD <= mean`.
    pub lower_bound: f64,
    /// `assignment[i]` is the index in `b` matched to `a[i]`.
    pub assignment: Vec<u32>,
    /// Number of epsilon phases run.
    pub phases: u32,
    /// Total bids.
    pub bids: u64,
    /// Full O(n) candidate scans done during bidding (not counting per-phase refreshes).
    pub rescans: u64,
}

/// Why [`emd`] failed.
#[derive(Clone, Debug, PartialEq)]
pub enum EmdError {
    /// The sets have different sizes (EMD here is a perfect matching).
    SizeMismatch { a: usize, b: usize },
    /// Both sets are empty.
    Empty,
    /// A coordinate is NaN or infinite.
    NotFinite,
    /// The bid limit was reached.
    NotConverged { bids: u64 },
}

impl core::fmt::Display for EmdError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EmdError::SizeMismatch { a, b } => write!(f, "EMD needs equal-size point sets (got {a} and {b})"),
            EmdError::Empty => write!(f, "EMD of empty point sets"),
            EmdError::NotFinite => write!(f, "EMD: non-finite coordinate"),
            EmdError::NotConverged { bids } => write!(f, "EMD auction did not converge after {bids} bids"),
        }
    }
}

impl std::error::Error for EmdError {}

/// EMD as the mean per-point L2 of a (near-)optimal matching; see the module docs for the guarantee.
pub fn emd(a: &[[f32; 3]], b: &[[f32; 3]], opts: &EmdOptions) -> Result<f64, EmdError> {
    emd_assignment(a, b, opts).map(|r| r.mean)
}

const NONE: u32 = u32::MAX;
const LEAF: usize = 8;
const MAX_K: usize = 64;

#[derive(Clone, Copy, Debug)]
struct PNode {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Minimum price in the subtree.
    minp: f32,
    /// Children (`NONE` for a leaf).
    left: u32,
    right: u32,
    /// Object range (tree order).
    start: u32,
    end: u32,
    parent: u32,
}

/// Kd-tree over the objects that also keeps the minimum price of every subtree, so that the `m` best
/// objects of a person (largest `-|a_i - b_j| - p_j`) are found by branch and bound: a node can hold
/// nothing better than `-dist(a_i, box) - min price`. Objects are stored in tree order.
struct PriceTree {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// Tree position -> index in `b`.
    perm: Vec<u32>,
    /// Prices in tree order.
    price: Vec<f32>,
    nodes: Vec<PNode>,
    /// Tree position -> leaf node.
    leaf_of: Vec<u32>,
}

impl PriceTree {
    fn new(b: &[[f32; 3]]) -> Self {
        let mut items: Vec<([f32; 3], u32)> = b.iter().enumerate().map(|(i, p)| (*p, i as u32)).collect();
        let mut nodes = Vec::with_capacity(2 * b.len() / LEAF + 2);
        let mut leaf_of = vec![0u32; b.len()];
        build_ptree(&mut items, 0, NONE, &mut nodes, &mut leaf_of);
        Self {
            x: items.iter().map(|it| it.0[0]).collect(),
            y: items.iter().map(|it| it.0[1]).collect(),
            z: items.iter().map(|it| it.0[2]).collect(),
            perm: items.iter().map(|it| it.1).collect(),
            price: vec![0.0; b.len()],
            nodes,
            leaf_of,
        }
    }

    #[inline(always)]
    fn value(&self, p: &[f32; 3], j: usize) -> f32 {
        let dx = p[0] - self.x[j];
        let dy = p[1] - self.y[j];
        let dz = p[2] - self.z[j];
        -(dx * dx + dy * dy + dz * dz).sqrt() - self.price[j]
    }

    #[inline(always)]
    fn bound(&self, p: &[f32; 3], n: usize) -> f32 {
        let nd = &self.nodes[n];
        let mut d2 = 0.0f32;
        for ((&q, &lo), &hi) in p.iter().zip(&nd.lo).zip(&nd.hi) {
            let e = (lo - q).max(q - hi).max(0.0);
            d2 += e * e;
        }
        -d2.sqrt() - nd.minp
    }

    /// Sets a (higher) price and refreshes the subtree minima on the path to the root.
    fn raise_price(&mut self, j: usize, np: f32) {
        self.price[j] = np;
        let mut n = self.leaf_of[j] as usize;
        let nd = self.nodes[n];
        let m = self.price[nd.start as usize..nd.end as usize].iter().copied().fold(f32::INFINITY, f32::min);
        if m == nd.minp {
            return;
        }
        self.nodes[n].minp = m;
        while self.nodes[n].parent != NONE {
            n = self.nodes[n].parent as usize;
            let (l, r) = (self.nodes[n].left as usize, self.nodes[n].right as usize);
            let m = self.nodes[l].minp.min(self.nodes[r].minp);
            if m == self.nodes[n].minp {
                break;
            }
            self.nodes[n].minp = m;
        }
    }

    /// The `m` best objects for `p`, best first: fills `top_v`/`top_i`, returns how many (`min(m, n)`).
    fn top(&self, p: &[f32; 3], m: usize, top_v: &mut [f32; MAX_K + 1], top_i: &mut [u32; MAX_K + 1]) -> usize {
        let mut len = 0usize;
        let mut stack: [(u32, f32); 128] = [(0, 0.0); 128];
        let mut sp = 1usize;
        stack[0] = (0, self.bound(p, 0));
        while sp > 0 {
            sp -= 1;
            let (n, ub) = stack[sp];
            if len == m && ub <= top_v[m - 1] {
                continue;
            }
            let nd = &self.nodes[n as usize];
            if nd.left == NONE {
                for j in nd.start as usize..nd.end as usize {
                    let v = self.value(p, j);
                    if len == m && v <= top_v[m - 1] {
                        continue;
                    }
                    let mut pos = if len < m { len } else { m - 1 };
                    if len < m {
                        len += 1;
                    }
                    while pos > 0 && top_v[pos - 1] < v {
                        top_v[pos] = top_v[pos - 1];
                        top_i[pos] = top_i[pos - 1];
                        pos -= 1;
                    }
                    top_v[pos] = v;
                    top_i[pos] = j as u32;
                }
                continue;
            }
            let (l, r) = (nd.left, nd.right);
            let (bl, br) = (self.bound(p, l as usize), self.bound(p, r as usize));
            // Push the worse child first so the better one is explored first.
            let (first, second) = if bl >= br { ((r, br), (l, bl)) } else { ((l, bl), (r, br)) };
            for c in [first, second] {
                if !(len == m && c.1 <= top_v[m - 1]) {
                    stack[sp] = c;
                    sp += 1;
                }
            }
        }
        len
    }

    /// Refreshes one person's cache (`k` best) and returns the `(k+1)`-th best value (or `-inf`).
    fn scan(&self, p: &[f32; 3], k: usize, cache: &mut [u32]) -> f32 {
        let mut top_v = [f32::NEG_INFINITY; MAX_K + 1];
        let mut top_i = [NONE; MAX_K + 1];
        let len = self.top(p, k + 1, &mut top_v, &mut top_i);
        cache[..k].copy_from_slice(&top_i[..k]);
        if len > k {
            top_v[k]
        } else {
            f32::NEG_INFINITY
        }
    }
}

fn build_ptree(
    items: &mut [([f32; 3], u32)],
    base: usize,
    parent: u32,
    nodes: &mut Vec<PNode>,
    leaf_of: &mut [u32],
) -> usize {
    let me = nodes.len();
    let n = items.len();
    let (lo, hi) = bounding_box(items.iter().map(|(p, _)| p));
    nodes.push(PNode {
        lo,
        hi,
        minp: 0.0,
        left: NONE,
        right: NONE,
        start: base as u32,
        end: (base + n) as u32,
        parent,
    });
    if n <= LEAF {
        for l in &mut leaf_of[base..base + n] {
            *l = me as u32;
        }
        return me;
    }
    let dim = widest_axis(lo, hi);
    let mid = n / 2;
    items.select_nth_unstable_by(mid, |x, y| x.0[dim].total_cmp(&y.0[dim]));
    let (left, right) = items.split_at_mut(mid);
    let l = build_ptree(left, base, me as u32, nodes, leaf_of);
    let r = build_ptree(right, base + mid, me as u32, nodes, leaf_of);
    nodes[me].left = l as u32;
    nodes[me].right = r as u32;
    me
}

/// EMD with the matching and diagnostics; see the module docs.
pub fn emd_assignment(a: &[[f32; 3]], b: &[[f32; 3]], opts: &EmdOptions) -> Result<EmdResult, EmdError> {
    let n = a.len();
    if n != b.len() {
        return Err(EmdError::SizeMismatch { a: n, b: b.len() });
    }
    if n == 0 {
        return Err(EmdError::Empty);
    }
    if a.iter().chain(b.iter()).any(|p| !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite())) {
        return Err(EmdError::NotFinite);
    }
    assert!(n < NONE as usize);
    if n == 1 {
        let mean = d64(&a[0], &b[0]);
        return Ok(EmdResult {
            mean,
            gap_bound: 0.0,
            lower_bound: mean,
            assignment: vec![0],
            phases: 0,
            bids: 0,
            rescans: 0,
        });
    }
    let k = opts.candidates.clamp(2, MAX_K).min(n);
    let mut tree = PriceTree::new(b);
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in a.iter().chain(b.iter()) {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let diag = ((0..3).map(|d| ((hi[d] - lo[d]) as f64).powi(2)).sum::<f64>()).sqrt();
    let eps_floor = (1e-6 * diag).max(f32::MIN_POSITIVE as f64);
    let mut eps = opts.eps_initial.unwrap_or(diag / 4.0).max(eps_floor);
    let theta = if opts.scale_factor > 1.0 { opts.scale_factor } else { 5.0 };
    let max_bids = if opts.max_bids == 0 { 4000 * n as u64 + 1_000_000 } else { opts.max_bids };

    let mut owner = vec![NONE; n];
    let mut assigned = vec![NONE; n];
    let mut cache = vec![0u32; n * k];
    let mut thr = vec![f32::NEG_INFINITY; n];
    let mut queue: std::collections::VecDeque<u32> = std::collections::VecDeque::with_capacity(n);
    let (mut bids, mut rescans, mut phases) = (0u64, 0u64, 0u32);

    loop {
        phases += 1;
        refresh_all(a, &tree, k, &mut cache, &mut thr);
        owner.iter_mut().for_each(|o| *o = NONE);
        assigned.iter_mut().for_each(|o| *o = NONE);
        queue.clear();
        queue.extend(0..n as u32);
        let eps32 = eps as f32;
        while let Some(i) = queue.pop_front() {
            let i = i as usize;
            bids += 1;
            if bids > max_bids {
                return Err(EmdError::NotConverged { bids });
            }
            let p = &a[i];
            let c = &mut cache[i * k..(i + 1) * k];
            let (mut j1, mut v1, mut v2) = best_two(p, &tree, c);
            if v1 < thr[i] {
                rescans += 1;
                thr[i] = tree.scan(p, k, c);
                (j1, v1, v2) = best_two(p, &tree, c);
            }
            let w = v2.max(thr[i]);
            let old = tree.price[j1];
            let mut np = old + ((v1 - w) + eps32);
            if np <= old {
                // Rounding swallowed the increment: step by at least one ulp.
                np = old.abs().max(f32::MIN_POSITIVE) * f32::EPSILON + old;
            }
            tree.raise_price(j1, np);
            let prev = owner[j1];
            if prev != NONE {
                assigned[prev as usize] = NONE;
                queue.push_back(prev);
            }
            owner[j1] = i as u32;
            assigned[i] = j1 as u32;
        }
        let mean =
            a.iter().zip(&assigned).map(|(p, &j)| d64(p, &b[tree.perm[j as usize] as usize])).sum::<f64>() / n as f64;
        let done = eps <= opts.rel_gap * mean || eps <= opts.abs_eps || eps <= eps_floor * 1.000_001;
        if done {
            let lower_bound = dual_bound(a, &tree);
            let assignment = assigned.iter().map(|&j| tree.perm[j as usize]).collect();
            return Ok(EmdResult { mean, gap_bound: eps, lower_bound, assignment, phases, bids, rescans });
        }
        eps = (eps / theta).max(0.9 * opts.rel_gap * mean).max(opts.abs_eps).max(eps_floor);
    }
}

/// Best and second-best current value among a person's cached objects: `(j1, v1, v2)`.
#[inline]
fn best_two(p: &[f32; 3], tree: &PriceTree, cache: &[u32]) -> (usize, f32, f32) {
    let (mut j1, mut v1, mut v2) = (cache[0] as usize, f32::NEG_INFINITY, f32::NEG_INFINITY);
    for &j in cache {
        let j = j as usize;
        let v = tree.value(p, j);
        if v > v1 {
            v2 = v1;
            v1 = v;
            j1 = j;
        } else if v > v2 {
            v2 = v;
        }
    }
    (j1, v1, v2)
}

fn refresh_all(a: &[[f32; 3]], tree: &PriceTree, k: usize, cache: &mut [u32], thr: &mut [f32]) {
    #[cfg(feature = "parallel")]
    {
        use rayon::prelude::*;
        if a.len() >= 1024 {
            cache.par_chunks_mut(k).zip(thr.par_iter_mut()).zip(a.par_iter()).with_min_len(128).for_each(
                |((c, t), p)| {
                    *t = tree.scan(p, k, c);
                },
            );
            return;
        }
    }
    for ((c, t), p) in cache.chunks_mut(k).zip(thr.iter_mut()).zip(a.iter()) {
        *t = tree.scan(p, k, c);
    }
}

fn d64(p: &[f32; 3], q: &[f32; 3]) -> f64 {
    sq_dist_f64(*p, *q).sqrt()
}

/// `mean_i min_j (c_ij + p_j) - mean_j p_j`, a lower bound on the optimal mean cost for any prices
/// (weak LP duality). The inner minimum is found with the price tree and re-evaluated in `f64`.
fn dual_bound(a: &[[f32; 3]], tree: &PriceTree) -> f64 {
    let row = |p: &[f32; 3]| {
        let mut top_v = [f32::NEG_INFINITY; MAX_K + 1];
        let mut top_i = [NONE; MAX_K + 1];
        tree.top(p, 1, &mut top_v, &mut top_i);
        let j = top_i[0] as usize;
        d64(p, &[tree.x[j], tree.y[j], tree.z[j]]) + tree.price[j] as f64
    };
    let s: f64 = crate::chamfer::map_queries(a, row).iter().sum();
    let ps: f64 = tree.price.iter().map(|&p| p as f64).sum();
    (s - ps) / a.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut r = SplitMix64::new(seed);
        (0..n).map(|_| [r.next_f64() as f32, r.next_f64() as f32, r.next_f64() as f32]).collect()
    }

    /// Exact optimum by trying all permutations (n <= 8).
    fn brute(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
        fn rec(i: usize, a: &[[f32; 3]], b: &[[f32; 3]], used: &mut [bool], acc: f64, best: &mut f64) {
            if acc >= *best {
                return;
            }
            if i == a.len() {
                *best = acc;
                return;
            }
            for j in 0..b.len() {
                if !used[j] {
                    used[j] = true;
                    rec(i + 1, a, b, used, acc + d64(&a[i], &b[j]), best);
                    used[j] = false;
                }
            }
        }
        let mut best = f64::INFINITY;
        rec(0, a, b, &mut vec![false; b.len()], 0.0, &mut best);
        best / a.len() as f64
    }

    /// Exact optimum by the O(n^3) Hungarian algorithm (shortest augmenting paths with potentials).
    pub(crate) fn hungarian(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
        let n = a.len();
        let cost = |i: usize, j: usize| d64(&a[i - 1], &b[j - 1]);
        let (mut u, mut v) = (vec![0.0f64; n + 1], vec![0.0f64; n + 1]);
        let (mut p, mut way) = (vec![0usize; n + 1], vec![0usize; n + 1]);
        for i in 1..=n {
            p[0] = i;
            let mut j0 = 0;
            let mut minv = vec![f64::INFINITY; n + 1];
            let mut used = vec![false; n + 1];
            loop {
                used[j0] = true;
                let i0 = p[j0];
                let (mut delta, mut j1) = (f64::INFINITY, 0);
                for j in 1..=n {
                    if !used[j] {
                        let cur = cost(i0, j) - u[i0] - v[j];
                        if cur < minv[j] {
                            minv[j] = cur;
                            way[j] = j0;
                        }
                        if minv[j] < delta {
                            delta = minv[j];
                            j1 = j;
                        }
                    }
                }
                for j in 0..=n {
                    if used[j] {
                        u[p[j]] += delta;
                        v[j] -= delta;
                    } else {
                        minv[j] -= delta;
                    }
                }
                j0 = j1;
                if p[j0] == 0 {
                    break;
                }
            }
            loop {
                let j1 = way[j0];
                p[j0] = p[j1];
                j0 = j1;
                if j0 == 0 {
                    break;
                }
            }
        }
        (1..=n).map(|j| cost(p[j], j)).sum::<f64>() / n as f64
    }

    fn is_perm(x: &[u32]) -> bool {
        let mut seen = vec![false; x.len()];
        x.iter().all(|&j| (j as usize) < x.len() && !std::mem::replace(&mut seen[j as usize], true))
    }

    #[test]
    fn small_sets_match_brute_force() {
        let opts = EmdOptions { rel_gap: 1e-7, ..Default::default() };
        for n in 1..=8usize {
            for s in 0..5u64 {
                let a = cloud(n, 10 * n as u64 + s);
                let b = cloud(n, 1000 + 10 * n as u64 + s);
                let r = emd_assignment(&a, &b, &opts).unwrap();
                let exact = brute(&a, &b);
                assert!(is_perm(&r.assignment));
                assert!(r.mean >= exact - 1e-9, "n={n}: {} < exact {}", r.mean, exact);
                assert!(r.mean - exact <= r.gap_bound + 1e-7, "n={n}: gap {} > bound {}", r.mean - exact, r.gap_bound);
                assert!(r.mean - exact <= 1e-5 * exact.max(1e-3), "n={n}: {} vs {}", r.mean, exact);
            }
        }
    }

    #[test]
    fn medium_sets_match_hungarian() {
        for &(n, s) in &[(64usize, 1u64), (300, 2), (700, 3)] {
            let a = cloud(n, s);
            let mut b = cloud(n, s + 50);
            for p in &mut b {
                p[0] = p[0] * 0.5 + 0.3; // not the same distribution
            }
            let r = emd_assignment(&a, &b, &EmdOptions::default()).unwrap();
            let exact = hungarian(&a, &b);
            assert!(is_perm(&r.assignment));
            let lb = r.lower_bound;
            assert!(lb <= exact + 1e-6 && exact <= r.mean + 1e-9, "lb {lb} exact {exact} mean {}", r.mean);
            assert!((r.mean - exact) / exact <= 1e-3, "n={n}: rel gap {}", (r.mean - exact) / exact);
        }
    }

    #[test]
    fn price_tree_search_matches_full_scan() {
        let b = cloud(700, 21);
        let mut tree = PriceTree::new(&b);
        let mut r = SplitMix64::new(5);
        for j in 0..b.len() {
            if r.next_f64() < 0.5 {
                tree.raise_price(j, (r.next_f64() * 0.3) as f32);
            }
        }
        // Subtree minima are consistent after the updates.
        for nd in &tree.nodes {
            let m = tree.price[nd.start as usize..nd.end as usize].iter().copied().fold(f32::INFINITY, f32::min);
            assert_eq!(nd.minp, m);
        }
        for q in cloud(50, 22) {
            let mut all: Vec<(f32, u32)> = (0..b.len()).map(|j| (tree.value(&q, j), j as u32)).collect();
            all.sort_by(|x, y| y.0.total_cmp(&x.0));
            let mut cache = [0u32; 10];
            let t = tree.scan(&q, 10, &mut cache);
            assert_eq!(t, all[10].0);
            for (c, e) in cache.iter().zip(&all) {
                assert_eq!(tree.value(&q, *c as usize), e.0);
            }
        }
    }

    #[test]
    fn identity_and_errors() {
        let a = cloud(200, 9);
        assert!(emd(&a, &a, &EmdOptions::default()).unwrap() < 1e-5);
        let dup = vec![[0.25f32; 3]; 50];
        assert_eq!(emd(&dup, &dup, &EmdOptions::default()).unwrap(), 0.0);
        assert_eq!(emd(&a, &a[..10], &EmdOptions::default()), Err(EmdError::SizeMismatch { a: 200, b: 10 }));
        assert_eq!(emd(&[], &[], &EmdOptions::default()), Err(EmdError::Empty));
        // A translated copy: EMD = |t| exactly (the identity matching is optimal for a translation).
        let t: Vec<[f32; 3]> = a.iter().map(|p| [p[0] + 0.5, p[1], p[2]]).collect();
        let e = emd(&a, &t, &EmdOptions { rel_gap: 1e-6, ..Default::default() }).unwrap();
        assert!((e - 0.5).abs() < 1e-5, "{e}");
    }
}
