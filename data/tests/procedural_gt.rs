//! Ground truth of procedural shapes: on the source surface, never inside another part,
//! unit outward normals; normalization; topology.

mod common;
use glam::Vec3;
use tmnet_lite_data::dataset::procedural_shape;
use tmnet_lite_data::mesh::point_triangle_distance;
use tmnet_lite_data::procedural::CATEGORIES;
use tmnet_lite_data::topology::GENUS_RES;

const SHAPES_PER_CATEGORY: usize = 5;

#[test]
fn gt_points_lie_on_the_outer_surface_with_outward_normals() {
    for cat in CATEGORIES {
        for index in 0..SHAPES_PER_CATEGORY {
            let g = procedural_shape(cat, index, 11).unwrap();
            let s = &g.shape;
            for p in &s.parts {
                assert!(
                    p.convexity_error() < 1e-5,
                    "{cat}/{index}: non-convex part ({})",
                    p.convexity_error()
                );
            }
            let (mesh, _, _) = s.mesh();
            let bb = mesh.bbox();
            assert!(
                (bb.diagonal() - 1.0).abs() < 1e-5 && bb.center().length() < 1e-5,
                "{cat}/{index}: normalization"
            );
            let (pc, owner) = s.sample_outer(10_000, 5).unwrap();
            assert_eq!(pc.len(), 10_000);
            let tris: Vec<[Vec3; 3]> = (0..mesh.faces.len()).map(|f| mesh.tri(f)).collect();
            for (i, ((p, n), o)) in pc.points.iter().zip(&pc.normals).zip(&owner).enumerate() {
                let p = Vec3::from_array(*p);
                let n = Vec3::from_array(*n);
                assert!(p.abs().max_element() <= 0.5 + 1e-5);
                assert!(
                    (n.length() - 1.0).abs() < 1e-4,
                    "{cat}/{index}: normal length {}",
                    n.length()
                );
                let own = &s.parts[*o as usize];
                // outward: pointing away from the (convex) part's interior
                assert!(
                    n.dot(p - own.centroid()) > 0.0,
                    "{cat}/{index}: inward normal"
                );
                assert!(
                    own.plane_distance(p + n * 1e-4) > 0.0,
                    "{cat}/{index}: normal does not leave its part"
                );
                assert!(
                    own.plane_distance(p).abs() < 1e-5,
                    "{cat}/{index}: not on its part"
                );
                // not inside (nor on) any other part
                for (j, q) in s.parts.iter().enumerate() {
                    if j != *o as usize {
                        assert!(
                            q.plane_distance(p) > 0.0,
                            "{cat}/{index}: point {i} inside part {j}"
                        );
                    }
                }
                // on the source surface (the union mesh): checked on a subsample
                if i % 20 == 0 {
                    let d = tris
                        .iter()
                        .map(|t| point_triangle_distance(p, t))
                        .fold(f32::INFINITY, f32::min);
                    assert!(
                        d <= 1e-5,
                        "{cat}/{index}: point {i} is {d} from the surface"
                    );
                }
            }
        }
    }
}

#[test]
fn chairs_tables_and_benches_are_mostly_genus_positive() {
    for (cat, min_frac) in [("chair", 0.6), ("table", 0.5), ("bench", 0.6), ("mug", 0.7)] {
        let n = 24;
        let pos = (0..n)
            .filter(|&i| {
                procedural_shape(cat, i, 3)
                    .unwrap()
                    .shape
                    .occupancy(GENUS_RES)
                    .genus()
                    > 0
            })
            .count();
        let f = pos as f32 / n as f32;
        assert!(f >= min_frac, "{cat}: genus>0 fraction {f}");
    }
    // aeroplanes are genus 0
    let pos = (0..8)
        .filter(|&i| {
            procedural_shape("plane", i, 3)
                .unwrap()
                .shape
                .occupancy(GENUS_RES)
                .genus()
                > 0
        })
        .count();
    assert!(pos <= 1);
}

#[test]
fn generation_is_deterministic_and_varied() {
    let a = procedural_shape("chair", 3, 9).unwrap();
    let b = procedural_shape("chair", 3, 9).unwrap();
    assert_eq!(a.shape.mesh().0, b.shape.mesh().0);
    assert_eq!(a.style, b.style);
    let styles: std::collections::BTreeSet<String> = (0..30)
        .map(|i| procedural_shape("chair", i, 9).unwrap().style.join(" "))
        .collect();
    assert!(
        styles.len() >= 20,
        "only {} distinct chair styles",
        styles.len()
    );
}
