extern crate std;

use alloc::vec;
use alloc::vec::Vec;

use super::boundary::{boundary_degrees, boundary_edges, boundary_loops, boundary_pairs, boundary_vertices};
use super::prune::{cleanup, face_errors, prune};
use super::refine::{apply, boundary_refine_inputs, edge_unit};
use super::rng::{stage_state, SplitMix64, DEFAULT_SEED, GAMMA};
use super::sampling::{pick_index, sample_surface, MAX_SAMPLES};
use crate::mesh::template::{sphere2562, unit_square};
use crate::ErrorKind;

// ---------------------------------------------------------------- rng

#[test]
fn splitmix_known_values() {
    // Reference: the canonical SplitMix64 with state 0 -> 0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, ...
    let mut r = SplitMix64::new(0);
    assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
    assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
    assert_eq!(r.state(), GAMMA.wrapping_mul(3));
    // next_f64 = (u >> 11) * 2^-53
    let mut a = SplitMix64::new(99);
    let mut b = SplitMix64::new(99);
    let u = a.next_u64();
    assert_eq!(b.next_f64(), (u >> 11) as f64 / 9_007_199_254_740_992.0);
    let mut c = SplitMix64::new(7);
    for _ in 0..10_000 {
        let x = c.next_f64();
        assert!((0.0..1.0).contains(&x));
    }
}

#[test]
fn splitmix_stage_mixing() {
    assert_eq!(stage_state(DEFAULT_SEED, 1), DEFAULT_SEED ^ 0x9E37_79B9_7F4A_7C15);
    assert_eq!(
        stage_state(DEFAULT_SEED, 2),
        DEFAULT_SEED ^ 0x9E37_79B9_7F4A_7C15u64.wrapping_mul(2)
    );
    assert_eq!(SplitMix64::for_stage(5, 0).state(), 5);
    assert_eq!(
        SplitMix64::for_stage(DEFAULT_SEED, 2).state(),
        stage_state(DEFAULT_SEED, 2)
    );
}

// ---------------------------------------------------------------- sampling

/// numpy `searchsorted(side='left')`, clipped: a pick on a running sum goes to the first face that
/// reaches it, so a zero-area face (repeated sum) is never picked; past the end is the last face.
#[test]
fn pick_index_is_searchsorted_left_clipped() {
    let cum = [1.0, 1.0, 3.0, 3.0, 6.0];
    let picks = [0.0, 0.5, 1.0, 1.5, 3.0, 3.000001, 6.0, 7.0];
    let want = [0, 0, 0, 2, 2, 4, 4, 4];
    for (&p, &w) in picks.iter().zip(&want) {
        assert_eq!(pick_index(&cum, p), w, "pick {p}");
    }
    assert_eq!(pick_index(&[], 0.5), 0);
}

#[test]
fn sampling_points_inside_their_triangle() {
    let m = sphere2562();
    let alive = vec![true; m.faces.len()];
    let mut rng = SplitMix64::new(1);
    let s = sample_surface(&m.positions, &m.faces, &alive, 2000, 0, &mut rng).unwrap();
    for (p, &fi) in s.points.iter().zip(&s.face) {
        let f = m.faces[fi as usize];
        let (a, b, c) = (
            m.positions[f[0] as usize],
            m.positions[f[1] as usize],
            m.positions[f[2] as usize],
        );
        // p is within the triangle's bounding box (plus slack)
        for k in 0..3 {
            let lo = a[k].min(b[k]).min(c[k]) - 1e-6;
            let hi = a[k].max(b[k]).max(c[k]) + 1e-6;
            assert!(p[k] >= lo && p[k] <= hi);
        }
    }
    // roughly 2 samples per face with 10000 / 5120, area-proportional: near-uniform on a sphere
    let mut rng = SplitMix64::for_stage(DEFAULT_SEED, 1);
    let s = sample_surface(&m.positions, &m.faces, &alive, 10_000, 0, &mut rng).unwrap();
    let mut count = vec![0u32; m.faces.len()];
    for &f in &s.face {
        count[f as usize] += 1;
    }
    let unsampled = count.iter().filter(|&&c| c == 0).count();
    // Poisson(1.95): P(0) ~ 0.14 -> ~730 faces
    assert!((500..1000).contains(&unsampled), "{unsampled}");
}

#[test]
fn sampling_coverage_mode() {
    let g = unit_square(3).unwrap();
    let alive = vec![true, false, true, true, true, true, true, false];
    let mut rng = SplitMix64::new(3);
    let s = sample_surface(&g.positions, &g.faces, &alive, 5, 2, &mut rng).unwrap();
    assert_eq!(s.len(), 5 + 2 * 6);
    for (f, &a) in alive.iter().enumerate() {
        let c = s.face.iter().filter(|&&x| x as usize == f).count();
        if a {
            assert!(c >= 2);
        } else {
            assert_eq!(c, 0);
        }
    }
    // draws: n picks + 2 M barycentrics
    assert_eq!(rng.state(), 3u64.wrapping_add(GAMMA.wrapping_mul(5 + 2 * 17)));
}

#[test]
fn sampling_errors_not_panics() {
    let g = unit_square(3).unwrap();
    let all = vec![true; g.faces.len()];
    let mut rng = SplitMix64::new(0);
    let kind = |r: crate::Result<super::Samples>| r.unwrap_err().kind();
    // mask length
    assert_eq!(
        kind(sample_surface(&g.positions, &g.faces, &all[..3], 10, 0, &mut rng)),
        ErrorKind::InvalidOptions
    );
    // too many samples
    assert_eq!(
        kind(sample_surface(
            &g.positions,
            &g.faces,
            &all,
            MAX_SAMPLES + 1,
            0,
            &mut rng
        )),
        ErrorKind::InvalidOptions
    );
    assert_eq!(
        kind(sample_surface(&g.positions, &g.faces, &all, 10, usize::MAX, &mut rng)),
        ErrorKind::InvalidOptions
    );
    // no live face
    let none = vec![false; g.faces.len()];
    assert_eq!(
        kind(sample_surface(&g.positions, &g.faces, &none, 10, 0, &mut rng)),
        ErrorKind::DegenerateMesh
    );
    // zero area
    let flat = vec![[0.5f32, 0.5, 0.5]; g.positions.len()];
    assert_eq!(
        kind(sample_surface(&flat, &g.faces, &all, 10, 0, &mut rng)),
        ErrorKind::DegenerateMesh
    );
    // NaN / inf coordinates
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX] {
        let mut p = g.positions.clone();
        p[4][1] = bad;
        let r = sample_surface(&p, &g.faces, &all, 10, 0, &mut rng);
        if bad == f32::MAX {
            // f32::MAX is finite: the f64 area is finite too, so this one samples fine.
            assert_eq!(r.unwrap().len(), 10);
        } else {
            assert_eq!(kind(r), ErrorKind::DegenerateMesh);
        }
    }
    // out-of-range index on a live face (dead faces are not looked at)
    let mut f = g.faces.clone();
    f[2] = [0, 1, 999];
    assert_eq!(
        kind(sample_surface(&g.positions, &f, &all, 10, 0, &mut rng)),
        ErrorKind::DegenerateMesh
    );
    let mut alive = all.clone();
    alive[2] = false;
    assert_eq!(
        sample_surface(&g.positions, &f, &alive, 10, 0, &mut rng).unwrap().len(),
        10
    );
    // zero samples: fine, empty
    assert!(sample_surface(&g.positions, &g.faces, &all, 0, 0, &mut rng)
        .unwrap()
        .is_empty());
    // the stream is untouched by a failed call
    let mut r2 = SplitMix64::new(77);
    let _ = sample_surface(&flat, &g.faces, &all, 10, 0, &mut r2);
    assert_eq!(r2.state(), 77);
}

#[test]
fn sampling_zero_area_faces_are_rarely_picked() {
    // a mesh where half the faces are degenerate: they take (almost) no samples
    let mut g = unit_square(5).unwrap();
    let nf = g.faces.len();
    for i in 0..nf / 2 {
        let f = g.faces[2 * i];
        g.faces[2 * i] = [f[0], f[0], f[1]];
    }
    let alive = vec![true; nf];
    let mut rng = SplitMix64::new(11);
    let s = sample_surface(&g.positions, &g.faces, &alive, 1000, 0, &mut rng).unwrap();
    assert!(s.face.iter().all(|&f| f % 2 == 1));
}

// ---------------------------------------------------------------- prune

#[test]
fn face_errors_max_and_nan() {
    let fe = face_errors(
        5,
        &[0, 0, 2, 2, 3, 7, 4],
        &[0.1, -0.3, f32::NAN, 0.5, 0.2, 9.0, f32::INFINITY],
    );
    assert_eq!(fe[0], (-0.3f32) * (-0.3f32));
    assert_eq!(fe[1], 0.0);
    assert_eq!(fe[2], f32::INFINITY);
    assert_eq!(fe[3], 0.2f32 * 0.2f32);
    assert_eq!(fe[4], f32::INFINITY);
    assert_eq!(fe.len(), 5);
    // mismatched lengths and out-of-range ids: ignored
    assert_eq!(face_errors(2, &[0, 1, 1], &[0.5]), vec![0.25, 0.0]);
    assert!(face_errors(0, &[0], &[1.0]).is_empty());
}

#[test]
fn prune_threshold() {
    let mut alive = vec![true, true, true, false, true];
    let fe = [0.0101, 0.01, f32::INFINITY, 1.0, 0.02];
    assert_eq!(prune(&mut alive, &fe, 0.1), 3);
    assert_eq!(alive, vec![false, true, false, false, false]);
    // stage 2: tau 0.05 -> e^2 > 0.005
    let mut alive = vec![true; 2];
    assert_eq!(prune(&mut alive, &[0.0051, 0.005], 0.05), 1);
    assert_eq!(alive, vec![false, true]);
    // NaN tau prunes nothing, short err slice
    let mut alive = vec![true; 3];
    assert_eq!(prune(&mut alive, &[1.0, 1.0, 1.0], f32::NAN), 0);
    assert_eq!(prune(&mut alive, &[1.0], 0.1), 1);
    assert_eq!(alive, vec![false, true, true]);
}

/// numpy's legacy `RandomState(seed).rand()`: MT19937 seeded with `init_genrand(seed)` and
/// 53-bit doubles `(a >> 5, b >> 6) -> (a * 2^26 + b) / 2^53`.
struct Mt19937 {
    mt: [u32; 624],
    idx: usize,
}

impl Mt19937 {
    fn new(seed: u32) -> Self {
        let mut mt = [0u32; 624];
        mt[0] = seed;
        for i in 1..624 {
            mt[i] = 1_812_433_253u32
                .wrapping_mul(mt[i - 1] ^ (mt[i - 1] >> 30))
                .wrapping_add(i as u32);
        }
        Mt19937 { mt, idx: 624 }
    }

    fn next_u32(&mut self) -> u32 {
        if self.idx >= 624 {
            for i in 0..624 {
                let y = (self.mt[i] & 0x8000_0000) | (self.mt[(i + 1) % 624] & 0x7fff_ffff);
                let mut v = self.mt[(i + 397) % 624] ^ (y >> 1);
                if y & 1 != 0 {
                    v ^= 0x9908_b0df;
                }
                self.mt[i] = v;
            }
            self.idx = 0;
        }
        let mut y = self.mt[self.idx];
        self.idx += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    fn rand(&mut self) -> f64 {
        let a = (self.next_u32() >> 5) as f64;
        let b = (self.next_u32() >> 6) as f64;
        (a * 67_108_864.0 + b) / 9_007_199_254_740_992.0
    }
}

#[test]
fn numpy_random_state_stream() {
    let mut r = Mt19937::new(0);
    assert_eq!(r.rand(), 0.5488135039273248);
    assert_eq!(r.rand(), 0.7151893663724195);
    assert_eq!(r.rand(), 0.6027633760716439);
}

fn centroids(v: &[[f32; 3]], f: &[[u32; 3]]) -> Vec<[f64; 3]> {
    f.iter()
        .map(|t| {
            let mut c = [0.0f64; 3];
            for k in 0..3 {
                c[k] = (v[t[0] as usize][k] as f64 + v[t[1] as usize][k] as f64 + v[t[2] as usize][k] as f64) / 3.0;
            }
            c
        })
        .collect()
}

fn vectors() -> serde_json::Value {
    serde_json::from_str(include_str!("testdata/prune_test_vectors.json")).unwrap()
}

/// prune_test_vectors.json case A: face error 0.02 where centroid z > 0.6, tau 0.1.
#[test]
fn prune_vectors_case_a() {
    let j = vectors();
    let a = &j["A"];
    let m = sphere2562();
    let c = centroids(&m.positions, &m.faces);
    // the vectors give the squared per-face error directly
    let fe: Vec<f32> = c.iter().map(|c| if c[2] > 0.6 { 0.02 } else { 0.0 }).collect();
    let mut alive = vec![true; m.faces.len()];
    let removed = prune(&mut alive, &fe, 0.1);
    assert_eq!(removed, 1028);
    let rep = cleanup(&m.faces, &mut alive);
    let kept = alive.iter().filter(|&&x| x).count();
    let bv = boundary_vertices(&m.faces, &alive);
    let pairs = boundary_pairs(&m.faces, &alive);
    std::println!(
        "case A: kept {kept} (threshold removed {removed}, cleanup removed {} pinch + {} single-use), \
         boundary vertices {}, pairs {}",
        rep.removed_pinch,
        rep.removed_single_use,
        bv.len(),
        pairs.len()
    );
    assert_eq!(kept as u64, a["kept_faces"].as_u64().unwrap());
    assert_eq!(bv.len() as u64, a["boundary_vertices"].as_u64().unwrap());
    assert_eq!(pairs.len() as u64, a["pairs"].as_u64().unwrap());
    assert_eq!(boundary_loops(&m.faces, &alive), 1);
}

/// prune_test_vectors.json case B: x > 0.7 cap plus 3% random faces
/// (`RandomState(0).rand(5120) < 0.03`), face error 0.02, tau 0.1.
#[test]
fn prune_vectors_case_b() {
    let j = vectors();
    let b = &j["B"];
    let m = sphere2562();
    let c = centroids(&m.positions, &m.faces);
    let mut mt = Mt19937::new(0);
    let rnd: Vec<f64> = (0..m.faces.len()).map(|_| mt.rand()).collect();
    let fe: Vec<f32> = (0..m.faces.len())
        .map(|f| if c[f][0] > 0.7 || rnd[f] < 0.03 { 0.02 } else { 0.0 })
        .collect();
    let mut alive = vec![true; m.faces.len()];
    prune(&mut alive, &fe, 0.1);
    let kept_threshold = alive.iter().filter(|&&x| x).count();
    assert_eq!(kept_threshold as u64, b["kept_after_threshold"].as_u64().unwrap());
    let rep = cleanup(&m.faces, &mut alive);
    let kept = alive.iter().filter(|&&x| x).count();
    let removed_ids: Vec<u64> = (0..alive.len() as u64).filter(|&f| !alive[f as usize]).collect();
    let expected_ids: Vec<u64> = b["removed_face_ids_after_cleanup"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    let bv = boundary_vertices(&m.faces, &alive);
    let pairs = boundary_pairs(&m.faces, &alive);
    let degrees = boundary_degrees(&m.faces, &alive, m.positions.len());
    let multi = degrees.iter().filter(|&&d| d > 2).count();
    std::println!(
        "case B: kept after threshold {kept_threshold}, after cleanup {kept} ({} pinch vertices -> {} faces, \
         {} single-use faces), removed ids {} (expected {}), boundary vertices {}, pairs {}, \
         surviving pinch vertices {multi}, boundary loops {}",
        rep.pinch_vertices.len(),
        rep.removed_pinch,
        rep.removed_single_use,
        removed_ids.len(),
        expected_ids.len(),
        bv.len(),
        pairs.len(),
        boundary_loops(&m.faces, &alive)
    );
    assert_eq!(kept as u64, b["kept_after_cleanup"].as_u64().unwrap());
    assert_eq!(removed_ids, expected_ids);
    assert_eq!(bv.len() as u64, b["boundary_vertices"].as_u64().unwrap());
    assert_eq!(pairs.len() as u64, b["pairs"].as_u64().unwrap());
    // pairs: d boundary edges -> d - 1 pairs
    let expect_pairs: u32 = degrees.iter().map(|&d| d.saturating_sub(1)).sum();
    assert_eq!(pairs.len() as u32, expect_pairs);
}

#[test]
fn cleanup_vertex_zero_quirk() {
    // Removed rows count as [0,0,0]: vertex 0 is never single-use once a row is removed.
    // Strip of 3 triangles: (0,1,2) (1,3,2) (2,3,4); vertices 0 and 4 are single-use.
    let faces = [[0, 1, 2], [1, 3, 2], [2, 3, 4], [5, 6, 7]];
    let mut alive = vec![true, true, true, false];
    let rep = cleanup(&faces, &mut alive);
    // row 3 is removed -> vertex 0 has 1 + 3 = 4 uses: face 0 survives; vertex 4 is single-use.
    assert_eq!(alive, vec![true, true, false, false]);
    assert_eq!(rep.removed_single_use, 1);
    // with no removed row, vertex 0 is single-use and its face goes too
    let mut alive = vec![true, true, true];
    let rep = cleanup(&faces[..3], &mut alive);
    assert_eq!(alive, vec![false, true, false]);
    assert_eq!(rep.removed_single_use, 2);
}

#[test]
fn cleanup_pinch_vertex() {
    // Two triangles touching only at vertex 0 ... use a bow-tie at vertex 9 (not 0).
    let faces = [[9, 1, 2], [9, 3, 4], [1, 2, 5], [3, 4, 6]];
    let mut alive = vec![true; 4];
    // vertex 9 is on 4 boundary edges -> pinch: both faces containing it are removed; then
    // vertices 1..6 counts: 1,2 used by face 2 only -> single -> face 2 removed, same for face 3
    let rep = cleanup(&faces, &mut alive);
    assert_eq!(rep.pinch_vertices, vec![9]);
    assert_eq!(rep.removed_pinch, 2);
    assert_eq!(rep.removed_single_use, 2);
    assert_eq!(alive, vec![false; 4]);
}

#[test]
fn cleanup_is_single_pass_on_grid() {
    let g = unit_square(4).unwrap();
    let mut alive = vec![true; g.faces.len()];
    let rep = cleanup(&g.faces, &mut alive);
    // corners (1,0) and (0,1) are single-use (vertex 0 and the far corner are used twice)
    assert!(rep.pinch_vertices.is_empty());
    assert_eq!(rep.removed_single_use, 2);
    assert_eq!(alive.iter().filter(|&&a| !a).count(), 2);
}

// ---------------------------------------------------------------- boundary

#[test]
fn boundary_of_closed_and_open() {
    let m = sphere2562();
    let alive = vec![true; m.faces.len()];
    assert!(boundary_edges(&m.faces, &alive).is_empty());
    assert!(boundary_pairs(&m.faces, &alive).is_empty());
    assert_eq!(boundary_loops(&m.faces, &alive), 0);
    let g = unit_square(3).unwrap();
    let all = vec![true; g.faces.len()];
    let e = boundary_edges(&g.faces, &all);
    assert_eq!(e.len(), 8);
    assert!(e.windows(2).all(|w| w[0] < w[1]));
    assert!(e.iter().all(|e| e[0] < e[1]));
    assert_eq!(boundary_vertices(&g.faces, &all), vec![0, 1, 2, 3, 5, 6, 7, 8]);
    let p = boundary_pairs(&g.faces, &all);
    assert_eq!(p.len(), 8);
    // vertex 0 (corner (0,0)) neighbours 1 and 3; vertex 1: 0 and 2
    assert_eq!(p[0], [0, 1, 3]);
    assert_eq!(p[1], [1, 0, 2]);
    assert_eq!(boundary_loops(&g.faces, &all), 1);
}

#[test]
fn boundary_pairs_pinch_rule() {
    // bow-tie at 9: neighbours 1, 2, 3, 4 -> (9,1,2), (9,2,3), (9,3,4); last write wins -> (9,3,4)
    let faces = [[9, 1, 2], [9, 3, 4]];
    let p = boundary_pairs(&faces, &[true, true]);
    let at9: Vec<[u32; 3]> = p.iter().copied().filter(|q| q[0] == 9).collect();
    assert_eq!(at9, vec![[9, 1, 2], [9, 2, 3], [9, 3, 4]]);
    assert_eq!(p.len(), 4 + 3);
    assert_eq!(boundary_loops(&faces, &[true, true]), 1);
}

#[test]
fn boundary_garbage_input() {
    // huge / repeated indices, short alive mask: no panic, no allocation by index value
    let faces = [[u32::MAX, 0, u32::MAX], [7, 7, 7], [1, 2, 3], [u32::MAX - 1, 5, 2]];
    let alive = [true, true, true];
    let e = boundary_edges(&faces, &alive);
    let p = boundary_pairs(&faces, &alive);
    let _ = boundary_loops(&faces, &alive);
    let _ = boundary_vertices(&faces, &alive);
    let _ = boundary_degrees(&faces, &alive, 4);
    assert!(!e.is_empty());
    for q in &p {
        assert!(e.iter().any(|e| e.contains(&q[0])));
    }
    // only self-loops: the authors' wrap-around would index out of bounds; we just pair
    let p = boundary_pairs(&[[7, 7, 7]], &[true]);
    // edge {7,7} appears 3 times in one face -> not a boundary edge at all
    assert!(p.is_empty());
    let mut alive = vec![true; faces.len()];
    let _ = cleanup(&faces, &mut alive);
    assert!(boundary_pairs(&[], &[]).is_empty());
    assert!(boundary_edges(&faces, &[]).is_empty());
}

// ---------------------------------------------------------------- refine

#[test]
fn refine_math_and_last_write_wins() {
    let mut v = vec![[0.0f32, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 5.0]];
    let orig = v.clone();
    let pairs = [[0, 1, 2], [1, 0, 2], [0, 2, 3]];
    let ab = [[0.5f32, 0.25], [0.1, -0.2], [-1.0, 1.0]];
    let x = boundary_refine_inputs(&v, &pairs);
    assert_eq!(x, vec![orig[0], orig[1], orig[0]]);
    assert_eq!(apply(&mut v, &pairs, &ab), 3);
    // vertex 0: last pair (0,2,3) wins, computed from the original positions
    let u1 = edge_unit(orig[0], orig[2]);
    let u2 = edge_unit(orig[0], orig[3]);
    let want0: Vec<f32> = (0..3).map(|k| (-u1[k] + u2[k]) + orig[0][k]).collect();
    assert_eq!(&v[0][..], &want0[..]);
    // vertex 1 uses the ORIGINAL p_0, not the moved one
    let u1 = edge_unit(orig[1], orig[0]);
    let u2 = edge_unit(orig[1], orig[2]);
    let want1: Vec<f32> = (0..3).map(|k| (0.1 * u1[k] + -0.2 * u2[k]) + orig[1][k]).collect();
    assert_eq!(&v[1][..], &want1[..]);
    assert_eq!(v[2], orig[2]);
    // the 1e-6 goes inside the norm, per component
    let u = edge_unit([0.0; 3], [2.0, 0.0, 0.0]);
    let norm = ((2.0f32 + 1e-6) * (2.0 + 1e-6) + 1e-12 + 1e-12).sqrt();
    assert_eq!(u, [2.0 / norm, 0.0, 0.0]);
    // coincident neighbour: u = 0, no NaN
    assert_eq!(edge_unit([1.0; 3], [1.0; 3]), [0.0; 3]);
}

#[test]
fn refine_garbage() {
    let mut v = vec![[0.0f32; 3], [1.0, 0.0, 0.0], [f32::NAN, f32::INFINITY, 0.0]];
    let pairs = [[0, 1, 2], [9, 0, 1], [1, 0, u32::MAX], [1, 0, 2]];
    let ab = [[f32::NAN, 1.0], [1.0, 1.0], [0.5, 0.5]];
    // mismatched length: only 3 pairs considered; two out of range -> skipped
    assert_eq!(apply(&mut v, &pairs, &ab), 1);
    assert!(v[0][0].is_nan());
    assert_eq!(v[1], [1.0, 0.0, 0.0]);
    let x = boundary_refine_inputs(&v, &pairs);
    assert_eq!(x.len(), 4);
    assert_eq!(x[1], [0.0; 3]);
    assert_eq!(apply(&mut v, &[], &[]), 0);
}

// ---------------------------------------------------------------- end to end robustness

/// Run the whole topology chain on garbage: NaN / inf / huge positions, NaN / random estimates.
#[test]
fn chain_never_panics_on_garbage() {
    let m = sphere2562();
    let mut junk = SplitMix64::new(0xBAD);
    for round in 0..12 {
        let mut v = m.positions.clone();
        for p in v.iter_mut() {
            for c in p.iter_mut() {
                let r = junk.next_u64();
                *c = match (round, r % 97) {
                    (0..=3, 0) => f32::NAN,
                    (4..=5, 1) => f32::INFINITY,
                    (6, _) => f32::from_bits(r as u32),
                    (7, _) => 0.0,
                    _ => *c * (1.0 + (r % 1000) as f32 * 1e-3),
                };
            }
        }
        let mut alive = vec![true; m.faces.len()];
        for stage in 1..=2u32 {
            let mut rng = SplitMix64::for_stage(DEFAULT_SEED, stage);
            let s = match sample_surface(&v, &m.faces, &alive, 10_000, round % 2, &mut rng) {
                Ok(s) => s,
                Err(e) => {
                    assert_eq!(e.kind(), ErrorKind::DegenerateMesh);
                    continue;
                }
            };
            assert!(s
                .face
                .iter()
                .all(|&f| (f as usize) < m.faces.len() && alive[f as usize]));
            let est: Vec<f32> = (0..s.len())
                .map(|_| {
                    let r = junk.next_u64();
                    match r % 11 {
                        0 => f32::NAN,
                        1 => f32::NEG_INFINITY,
                        _ => f32::from_bits((r >> 20) as u32) * 0.0 + (r % 1000) as f32 / 1000.0,
                    }
                })
                .collect();
            let fe = face_errors(m.faces.len(), &s.face, &est);
            prune(&mut alive, &fe, if stage == 1 { 0.1 } else { 0.05 });
            cleanup(&m.faces, &mut alive);
        }
        let pairs = boundary_pairs(&m.faces, &alive);
        assert!(pairs.iter().all(|p| p.iter().all(|&i| (i as usize) < v.len())));
        let x = boundary_refine_inputs(&v, &pairs);
        assert_eq!(x.len(), pairs.len());
        let ab: Vec<[f32; 2]> = (0..pairs.len())
            .map(|_| [f32::from_bits(junk.next_u64() as u32), f32::NAN])
            .collect();
        apply(&mut v, &pairs, &ab);
        let out = crate::mesh::Mesh::compact(&v, &m.faces, &alive).unwrap();
        assert!(out
            .faces
            .iter()
            .all(|f| f.iter().all(|&i| (i as usize) < out.positions.len())));
        let _ = crate::mesh::ply::write_binary(&out);
        let _ = crate::mesh::obj::write(&out);
    }
}
