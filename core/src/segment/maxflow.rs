//! Minimum s-t cut by the Boykov-Kolmogorov max-flow algorithm (Boykov & Kolmogorov, "An
//! Experimental Comparison of Min-Cut/Max-Flow Algorithms for Energy Minimization in Vision",
//! PAMI 2004), the algorithm graph-cut segmentation is usually run with: two search trees grown from
//! the terminals, augmentation along the path where they meet, adoption of the orphans it leaves.
//!
//! Capacities are integers (`i32` per arc, the total flow in `i64`), so the flow value and the cut
//! are exact and can be checked against a reference (the tests compare with Edmonds-Karp on random
//! graphs). The cut returned is the unique *minimal* source side: the nodes reachable from the
//! source in the final residual graph, whatever order the trees grew in.
//!
//! The arcs live in a compressed sparse row layout built once ([`GraphBuilder::build`]); the
//! terminal capacities can be replaced and the flow recomputed ([`Graph::reset_differences`]),
//! which is what GrabCut's iterations do (their pairwise terms never change).

use alloc::collections::VecDeque;
use alloc::vec::Vec;

use crate::error::{try_deque, try_to_vec, try_vec, try_with_capacity, Result};

/// What the graph's arrays are called in an out-of-memory error.
const EDGES: &str = "the segmentation graph's edge list";
const ARCS: &str = "the segmentation graph's arcs";
const NODES: &str = "the segmentation graph's nodes";
const QUEUES: &str = "the max-flow solver's queues";

/// Parent marker: the node is in no tree.
const FREE: u32 = u32::MAX;
/// Parent marker: the node hangs directly off its tree's terminal.
const TERMINAL: u32 = u32::MAX - 1;
/// Parent marker: the node lost its parent arc and waits for adoption.
const ORPHAN: u32 = u32::MAX - 2;
/// No arc.
const NO_ARC: u32 = u32::MAX;

/// Collects edges and terminal capacities; [`GraphBuilder::build`] turns them into a [`Graph`].
#[derive(Debug, Clone, Default)]
pub struct GraphBuilder {
    nodes: usize,
    /// (from, to, capacity from->to, capacity to->from).
    edges: Vec<(u32, u32, i32, i32)>,
}

impl GraphBuilder {
    /// A builder for `nodes` nodes, with room for `edges` edges.
    pub fn new(nodes: usize, edges: usize) -> Result<Self> {
        debug_assert!(nodes < ORPHAN as usize);
        Ok(GraphBuilder { nodes, edges: try_with_capacity(edges, EDGES)? })
    }

    /// An edge between `u` and `v` with capacity `cap_uv` from `u` to `v` and `cap_vu` back
    /// (both `>= 0`). Self-loops are ignored.
    pub fn add_edge(&mut self, u: usize, v: usize, cap_uv: i32, cap_vu: i32) {
        debug_assert!(u < self.nodes && v < self.nodes && cap_uv >= 0 && cap_vu >= 0);
        if u != v {
            self.edges.push((u as u32, v as u32, cap_uv, cap_vu));
        }
    }

    /// The graph, every node with zero terminal capacity. Every array is allocated here, the
    /// solver's queues included (each holds a node at most once), so [`Graph::maxflow`] does not
    /// allocate.
    pub fn build(self) -> Result<Graph> {
        let n = self.nodes;
        let mut first = try_vec(n + 1, 0u32, NODES)?;
        for &(u, v, _, _) in &self.edges {
            first[u as usize + 1] += 1;
            first[v as usize + 1] += 1;
        }
        for i in 0..n {
            first[i + 1] += first[i];
        }
        let m = first[n] as usize;
        let mut pos: Vec<u32> = try_to_vec(&first[..n], NODES)?;
        let (mut head, mut sister, mut cap) = (try_vec(m, 0u32, ARCS)?, try_vec(m, 0u32, ARCS)?, try_vec(m, 0i32, ARCS)?);
        for &(u, v, cuv, cvu) in &self.edges {
            let (pu, pv) = (pos[u as usize] as usize, pos[v as usize] as usize);
            pos[u as usize] += 1;
            pos[v as usize] += 1;
            head[pu] = v;
            head[pv] = u;
            sister[pu] = pv as u32;
            sister[pv] = pu as u32;
            cap[pu] = cuv;
            cap[pv] = cvu;
        }
        drop(pos);
        Ok(Graph {
            first,
            head,
            sister,
            r_cap: try_to_vec(&cap, ARCS)?,
            cap,
            tr_cap: try_vec(n, 0, NODES)?,
            parent: try_vec(n, FREE, NODES)?,
            is_sink: try_vec(n, false, NODES)?,
            ts: try_vec(n, 0, NODES)?,
            dist: try_vec(n, 0, NODES)?,
            active: try_vec(n, false, NODES)?,
            queue: try_deque(n, QUEUES)?,
            orphans: try_deque(n, QUEUES)?,
            time: 0,
            flow: 0,
        })
    }
}

/// A flow network on `n` nodes plus the two terminals, and the state of the max-flow solver.
#[derive(Debug, Clone)]
pub struct Graph {
    /// CSR offsets: the arcs leaving node `i` are `first[i]..first[i + 1]`.
    first: Vec<u32>,
    head: Vec<u32>,
    sister: Vec<u32>,
    /// Arc capacities as built (restored by [`Graph::reset`]).
    cap: Vec<i32>,
    /// Residual arc capacities.
    r_cap: Vec<i32>,
    /// Residual terminal capacity: `> 0` from the source, `< 0` to the sink.
    tr_cap: Vec<i64>,
    parent: Vec<u32>,
    is_sink: Vec<bool>,
    /// Time stamp and distance to the terminal (the distance heuristic of the paper).
    ts: Vec<u64>,
    dist: Vec<u32>,
    /// In the active queue, or the node being grown.
    active: Vec<bool>,
    queue: VecDeque<u32>,
    orphans: VecDeque<u32>,
    time: u64,
    flow: i64,
}

impl Graph {
    /// Number of nodes (terminals not counted).
    pub fn nodes(&self) -> usize {
        self.tr_cap.len()
    }

    /// Restore the arc capacities as built and set the terminal capacities: `terminal[i]` is
    /// `(source -> i, i -> sink)`, both `>= 0`. Returns the constant part of the cut,
    /// `sum(min(source, sink))`, which [`Graph::maxflow`]'s value does not include.
    #[cfg(test)]
    pub fn reset(&mut self, terminal: impl Iterator<Item = (i32, i32)>) -> i64 {
        self.r_cap.copy_from_slice(&self.cap);
        let mut constant = 0i64;
        let mut n = 0;
        for (slot, (s, t)) in self.tr_cap.iter_mut().zip(terminal) {
            debug_assert!(s >= 0 && t >= 0);
            constant += s.min(t) as i64;
            *slot = s as i64 - t as i64;
            n += 1;
        }
        debug_assert_eq!(n, self.tr_cap.len());
        constant
    }

    /// Restore the arc capacities as built and set the terminal capacities from differences:
    /// `source - sink` per node (what a cut's labelling depends on).
    pub fn reset_differences(&mut self, diff: &[i64]) {
        self.r_cap.copy_from_slice(&self.cap);
        self.tr_cap.copy_from_slice(diff);
    }

    /// The maximum flow through the arcs (the part of the terminal capacities that both terminals
    /// share, `min(source, sink)` per node, not included). Afterwards [`Graph::source_side`] tells
    /// the minimum cut.
    pub fn maxflow(&mut self) -> i64 {
        let n = self.nodes();
        self.queue.clear();
        self.orphans.clear();
        self.flow = 0;
        self.time = 0;
        for i in 0..n {
            self.active[i] = false;
            self.ts[i] = 0;
            self.parent[i] = FREE;
            self.dist[i] = 0;
            let t = self.tr_cap[i];
            if t != 0 {
                self.is_sink[i] = t < 0;
                self.parent[i] = TERMINAL;
                self.dist[i] = 1;
                self.set_active(i);
            }
        }
        let mut current: Option<usize> = None;
        loop {
            let mut node = None;
            if let Some(i) = current.take() {
                self.active[i] = false;
                if self.parent[i] != FREE {
                    node = Some(i);
                }
            }
            let i = match node.or_else(|| self.next_active()) {
                Some(i) => i,
                None => break,
            };
            let mid = self.grow(i);
            self.time += 1;
            if mid != NO_ARC {
                // Keep growing from `i` next round (it may reach further paths).
                self.active[i] = true;
                current = Some(i);
                self.augment(mid as usize);
                self.adopt();
            }
        }
        self.flow
    }

    /// After [`Graph::maxflow`]: true when node `i` is on the source side of the minimum cut.
    pub fn source_side(&self, i: usize) -> bool {
        self.parent[i] != FREE && !self.is_sink[i]
    }

    fn set_active(&mut self, i: usize) {
        if !self.active[i] {
            self.active[i] = true;
            self.queue.push_back(i as u32);
        }
    }

    fn next_active(&mut self) -> Option<usize> {
        while let Some(i) = self.queue.pop_front() {
            let i = i as usize;
            self.active[i] = false;
            if self.parent[i] != FREE {
                return Some(i);
            }
        }
        None
    }

    /// Grow `i`'s tree by one layer of its neighbours; returns the arc (source side -> sink side)
    /// where the trees meet, or `NO_ARC`.
    fn grow(&mut self, i: usize) -> u32 {
        let (lo, hi) = (self.first[i] as usize, self.first[i + 1] as usize);
        let sink = self.is_sink[i];
        for a in lo..hi {
            // The arc the flow would take: i -> j in the source tree, j -> i in the sink tree.
            let toward = if sink { self.sister[a] as usize } else { a };
            if self.r_cap[toward] <= 0 {
                continue;
            }
            let j = self.head[a] as usize;
            if self.parent[j] == FREE {
                self.is_sink[j] = sink;
                self.parent[j] = self.sister[a];
                self.ts[j] = self.ts[i];
                self.dist[j] = self.dist[i] + 1;
                self.set_active(j);
            } else if self.is_sink[j] != sink {
                return toward as u32;
            } else if self.ts[j] <= self.ts[i] && self.dist[j] > self.dist[i] {
                // j is closer to the terminal through i: re-hang it.
                self.parent[j] = self.sister[a];
                self.ts[j] = self.ts[i];
                self.dist[j] = self.dist[i] + 1;
            }
        }
        NO_ARC
    }

    /// Push the bottleneck along source -> ... -> mid -> ... -> sink; saturated tree arcs make
    /// orphans.
    fn augment(&mut self, mid: usize) {
        let mut b = self.r_cap[mid] as i64;
        let mut i = self.head[self.sister[mid] as usize] as usize;
        loop {
            let a = self.parent[i];
            if a == TERMINAL {
                break;
            }
            b = b.min(self.r_cap[self.sister[a as usize] as usize] as i64);
            i = self.head[a as usize] as usize;
        }
        b = b.min(self.tr_cap[i]);
        let mut i = self.head[mid] as usize;
        loop {
            let a = self.parent[i];
            if a == TERMINAL {
                break;
            }
            b = b.min(self.r_cap[a as usize] as i64);
            i = self.head[a as usize] as usize;
        }
        b = b.min(-self.tr_cap[i]);
        debug_assert!(b > 0);
        // Every arc capacity fits i32, so does the bottleneck.
        let b32 = b as i32;

        let smid = self.sister[mid] as usize;
        self.r_cap[smid] += b32;
        self.r_cap[mid] -= b32;
        let mut i = self.head[smid] as usize;
        loop {
            let a = self.parent[i];
            if a == TERMINAL {
                break;
            }
            let (a, s) = (a as usize, self.sister[a as usize] as usize);
            self.r_cap[a] += b32;
            self.r_cap[s] -= b32;
            if self.r_cap[s] == 0 {
                self.make_orphan_front(i);
            }
            i = self.head[a] as usize;
        }
        self.tr_cap[i] -= b;
        if self.tr_cap[i] == 0 {
            self.make_orphan_front(i);
        }
        let mut i = self.head[mid] as usize;
        loop {
            let a = self.parent[i];
            if a == TERMINAL {
                break;
            }
            let (a, s) = (a as usize, self.sister[a as usize] as usize);
            self.r_cap[s] += b32;
            self.r_cap[a] -= b32;
            if self.r_cap[a] == 0 {
                self.make_orphan_front(i);
            }
            i = self.head[a] as usize;
        }
        self.tr_cap[i] += b;
        if self.tr_cap[i] == 0 {
            self.make_orphan_front(i);
        }
        self.flow += b;
    }

    fn make_orphan_front(&mut self, i: usize) {
        self.parent[i] = ORPHAN;
        self.orphans.push_front(i as u32);
    }

    fn make_orphan_rear(&mut self, i: usize) {
        self.parent[i] = ORPHAN;
        self.orphans.push_back(i as u32);
    }

    fn adopt(&mut self) {
        while let Some(i) = self.orphans.pop_front() {
            self.process_orphan(i as usize);
        }
    }

    /// Find orphan `i` a new parent in its own tree (the one closest to the terminal), or free it.
    fn process_orphan(&mut self, i: usize) {
        let sink = self.is_sink[i];
        let (lo, hi) = (self.first[i] as usize, self.first[i + 1] as usize);
        let mut d_min = u32::MAX;
        let mut a_min = NO_ARC;
        for a0 in lo..hi {
            // Residual capacity on the arc the flow would come along: j -> i (source tree),
            // i -> j (sink tree).
            let toward = if sink { a0 } else { self.sister[a0] as usize };
            if self.r_cap[toward] <= 0 {
                continue;
            }
            let j0 = self.head[a0] as usize;
            if self.is_sink[j0] != sink || self.parent[j0] == FREE {
                continue;
            }
            // Does j0 lead to the terminal? Walk up until a node stamped this round, the terminal or
            // an orphan.
            let mut j = j0;
            let mut d = 0u32;
            loop {
                if self.ts[j] == self.time {
                    d = d.saturating_add(self.dist[j]);
                    break;
                }
                let a = self.parent[j];
                d += 1;
                if a == TERMINAL {
                    self.ts[j] = self.time;
                    self.dist[j] = 1;
                    break;
                }
                if a == ORPHAN {
                    d = u32::MAX;
                    break;
                }
                j = self.head[a as usize] as usize;
            }
            if d < u32::MAX {
                if d < d_min {
                    a_min = a0 as u32;
                    d_min = d;
                }
                // Stamp the path so later walks stop early.
                let mut j = j0;
                let mut dd = d;
                while self.ts[j] != self.time {
                    self.ts[j] = self.time;
                    self.dist[j] = dd;
                    dd -= 1;
                    j = self.head[self.parent[j] as usize] as usize;
                }
            }
        }
        if a_min != NO_ARC {
            self.parent[i] = a_min;
            self.ts[i] = self.time;
            self.dist[i] = d_min + 1;
            return;
        }
        self.parent[i] = FREE;
        for a0 in lo..hi {
            let j = self.head[a0] as usize;
            let pj = self.parent[j];
            if self.is_sink[j] != sink || pj == FREE {
                continue;
            }
            let toward = if sink { a0 } else { self.sister[a0] as usize };
            if self.r_cap[toward] > 0 {
                self.set_active(j);
            }
            if pj != TERMINAL && pj != ORPHAN && self.head[pj as usize] as usize == i {
                self.make_orphan_rear(j);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::needless_range_loop)]
    use super::*;
    use crate::topology::rng::SplitMix64;

    /// Edmonds-Karp on a dense capacity matrix; node `n` is the source, `n + 1` the sink. Returns
    /// the flow and the nodes reachable from the source in the residual graph.
    fn edmonds_karp(n: usize, cap: &[Vec<i64>]) -> (i64, Vec<bool>) {
        let (s, t) = (n, n + 1);
        let mut r: Vec<Vec<i64>> = cap.to_vec();
        let mut flow = 0;
        loop {
            let mut prev = vec![usize::MAX; n + 2];
            prev[s] = s;
            let mut q = VecDeque::from([s]);
            while let Some(u) = q.pop_front() {
                for v in 0..n + 2 {
                    if prev[v] == usize::MAX && r[u][v] > 0 {
                        prev[v] = u;
                        q.push_back(v);
                    }
                }
            }
            if prev[t] == usize::MAX {
                let reach = (0..n).map(|i| prev[i] != usize::MAX).collect();
                return (flow, reach);
            }
            let mut b = i64::MAX;
            let mut v = t;
            while v != s {
                b = b.min(r[prev[v]][v]);
                v = prev[v];
            }
            let mut v = t;
            while v != s {
                r[prev[v]][v] -= b;
                r[v][prev[v]] += b;
                v = prev[v];
            }
            flow += b;
        }
    }

    fn random_case(rng: &mut SplitMix64, n: usize, density: f64, max_cap: u64) -> (Graph, Vec<(i32, i32)>, Vec<Vec<i64>>) {
        let mut cap = vec![vec![0i64; n + 2]; n + 2];
        let mut b = GraphBuilder::new(n, 0).unwrap();
        for u in 0..n {
            for v in u + 1..n {
                if rng.next_f64() < density {
                    let c1 = (rng.next_u64() % max_cap) as i32;
                    let c2 = if rng.next_f64() < 0.5 { c1 } else { (rng.next_u64() % max_cap) as i32 };
                    b.add_edge(u, v, c1, c2);
                    cap[u][v] += c1 as i64;
                    cap[v][u] += c2 as i64;
                }
            }
        }
        let mut term = Vec::new();
        for i in 0..n {
            let s = if rng.next_f64() < 0.4 { (rng.next_u64() % max_cap) as i32 } else { 0 };
            let t = if rng.next_f64() < 0.4 { (rng.next_u64() % max_cap) as i32 } else { 0 };
            term.push((s, t));
            cap[n][i] = s as i64;
            cap[i][n + 1] = t as i64;
        }
        (b.build().unwrap(), term, cap)
    }

    /// The capacity of the cut `side` (true = source side) in the original network.
    fn cut_value(n: usize, cap: &[Vec<i64>], side: &[bool]) -> i64 {
        let on_s = |v: usize| v == n || (v < n && side[v]);
        let mut c = 0;
        for u in 0..n + 2 {
            for v in 0..n + 2 {
                if on_s(u) && !on_s(v) {
                    c += cap[u][v];
                }
            }
        }
        c
    }

    #[test]
    fn matches_edmonds_karp_on_random_graphs() {
        let mut rng = SplitMix64::new(0x5e6_0001);
        for case in 0..600 {
            let n = 1 + (case % 14);
            let density = [0.2, 0.5, 0.9][case % 3];
            let max_cap = [2, 5, 50, 1000][case % 4];
            let (mut g, term, cap) = random_case(&mut rng, n, density, max_cap);
            let constant = g.reset(term.iter().copied());
            let flow = g.maxflow() + constant;
            let (want, reach) = edmonds_karp(n, &cap);
            assert_eq!(flow, want, "case {case}: n {n}");
            let side: Vec<bool> = (0..n).map(|i| g.source_side(i)).collect();
            assert_eq!(cut_value(n, &cap, &side), flow, "case {case}: the cut is not minimum");
            assert_eq!(side, reach, "case {case}: not the minimal source side");
            // Reset and run again: the same answer.
            g.reset(term.iter().copied());
            assert_eq!(g.maxflow() + constant, want);
        }
    }

    #[test]
    fn grid_graphs_match_edmonds_karp() {
        // 4-connected grids with strong terminal links, the shape GrabCut makes.
        let mut rng = SplitMix64::new(7);
        for case in 0..40 {
            let (w, h) = (2 + case % 5, 2 + (case / 5) % 4);
            let n = w * h;
            let mut cap = vec![vec![0i64; n + 2]; n + 2];
            let mut b = GraphBuilder::new(n, 0).unwrap();
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    for (dx, dy) in [(1, 0), (0, 1), (1, 1)] {
                        let (xx, yy) = (x + dx, y + dy);
                        if xx < w && yy < h {
                            let c = 1 + (rng.next_u64() % 20) as i32;
                            b.add_edge(i, yy * w + xx, c, c);
                            cap[i][yy * w + xx] += c as i64;
                            cap[yy * w + xx][i] += c as i64;
                        }
                    }
                }
            }
            let mut g = b.build().unwrap();
            let term: Vec<(i32, i32)> = (0..n).map(|_| ((rng.next_u64() % 60) as i32, (rng.next_u64() % 60) as i32)).collect();
            for (i, &(s, t)) in term.iter().enumerate() {
                cap[n][i] = s as i64;
                cap[i][n + 1] = t as i64;
            }
            let constant = g.reset(term.iter().copied());
            let flow = g.maxflow() + constant;
            let (want, reach) = edmonds_karp(n, &cap);
            assert_eq!(flow, want, "grid case {case}");
            let side: Vec<bool> = (0..n).map(|i| g.source_side(i)).collect();
            assert_eq!(side, reach, "grid case {case}");
        }
    }

    #[test]
    fn empty_and_trivial_graphs() {
        let mut g = GraphBuilder::new(0, 0).unwrap().build().unwrap();
        g.reset(core::iter::empty());
        assert_eq!(g.maxflow(), 0);
        let mut g = GraphBuilder::new(1, 0).unwrap().build().unwrap();
        assert_eq!(g.reset([(5, 3)].into_iter()), 3);
        assert_eq!(g.maxflow(), 0);
        assert!(g.source_side(0));
        // A chain source -> 0 -> 1 -> sink with a bottleneck in the middle.
        let mut b = GraphBuilder::new(2, 1).unwrap();
        b.add_edge(0, 1, 4, 0);
        let mut g = b.build().unwrap();
        g.reset([(10, 0), (0, 10)].into_iter());
        assert_eq!(g.maxflow(), 4);
        assert!(g.source_side(0) && !g.source_side(1));
    }
}
