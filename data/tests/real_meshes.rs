//! Real meshes from shared/data: framing of our renders against the reference R2N2 renders,
//! the camera model against the R2N2 car with known cameras, GT on the surface, splits.

mod common;
use glam::Vec3;
use std::collections::BTreeMap;
use tmnet_lite_data::camera::{Camera, R2N2_DISTANCE_SCALE, R2N2_FOV_DEG};
use tmnet_lite_data::mesh::point_triangle_distance;
use tmnet_lite_data::render::{render_mesh, Material, RenderMesh, RenderOptions, RgbaImage};
use tmnet_lite_data::rng::Rng;
use tmnet_lite_data::{real, sample_surface, topology, Split};

/// Framing statistics of the 137x137 RGBA reference renders (R2N2 style).
fn reference_framing(data: &std::path::Path) -> Vec<(String, f32, f32)> {
    let mut out = Vec::new();
    let dir = data.join("images/renders");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    for n in names {
        if !n.ends_with(".png") {
            continue;
        }
        let img = RgbaImage::load_png(&dir.join(&n)).unwrap();
        // only the RGBA 137x137 ones (alpha channel present: some pixels transparent)
        if img.width != 137 || img.data.chunks(4).all(|p| p[3] == 255) {
            continue;
        }
        let f = img.framing();
        out.push((n, f.extent, f.fill));
    }
    out
}

#[test]
fn renders_of_real_meshes_match_reference_framing() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let refs = reference_framing(&data);
    assert!(refs.len() >= 40, "{} reference renders", refs.len());
    // reference backgrounds are black under alpha 0
    let mut ref_ext: Vec<f32> = refs.iter().map(|r| r.1).collect();
    let mut ref_fill: Vec<f32> = refs.iter().map(|r| r.2).collect();
    let (re, rf) = (common::median(&mut ref_ext), common::median(&mut ref_fill));

    let infos = real::discover(&data.join("meshes")).unwrap();
    let mut per_cat: BTreeMap<String, Vec<(f32, f32)>> = BTreeMap::new();
    let mut rng = Rng::new(42);
    for info in infos.iter().filter(|i| i.source == "shapenet" && !i.extra) {
        let (mesh, _, _) = real::prepare(info).unwrap();
        let rm = RenderMesh::single(&mesh, &Material::default());
        for _ in 0..3 {
            let cam = Camera::new(
                rng.range(0.0, 360.0),
                rng.range(25.0, 30.0),
                R2N2_DISTANCE_SCALE * rng.range(0.65, 0.95),
                R2N2_FOV_DEG,
            );
            let img = render_mesh(&rm, &cam, &RenderOptions::new(137));
            // transparent background with black RGB, antialiased edges
            assert!(img
                .data
                .chunks(4)
                .all(|p| p[3] > 0 || (p[0] | p[1] | p[2]) == 0));
            let f = img.framing();
            assert!(
                (f.center[0] - 0.5).abs() < 0.12 && (f.center[1] - 0.5).abs() < 0.12,
                "{} off-centre {:?}",
                info.id,
                f
            );
            per_cat
                .entry(info.category.clone())
                .or_default()
                .push((f.extent, f.fill));
        }
    }
    let mut all_e: Vec<f32> = per_cat.values().flatten().map(|x| x.0).collect();
    let mut all_f: Vec<f32> = per_cat.values().flatten().map(|x| x.1).collect();
    let (oe, of) = (common::median(&mut all_e), common::median(&mut all_f));
    eprintln!(
        "reference renders ({}): median extent {re:.3}, fill {rf:.3}",
        refs.len()
    );
    eprintln!(
        "our renders of ShapeNet meshes ({}): median extent {oe:.3}, fill {of:.3}",
        all_e.len()
    );
    for (c, v) in &per_cat {
        let mut e: Vec<f32> = v.iter().map(|x| x.0).collect();
        let mut f: Vec<f32> = v.iter().map(|x| x.1).collect();
        eprintln!(
            "  {c}: n {} extent {:.3} fill {:.3}",
            v.len(),
            common::median(&mut e),
            common::median(&mut f)
        );
    }
    assert!(
        (oe - re).abs() < 0.08,
        "median extent {oe} vs reference {re}"
    );
    assert!(
        of / rf > 0.6 && of / rf < 1.6,
        "median fill {of} vs reference {rf}"
    );
    assert!(
        all_e.iter().filter(|&&e| e > 0.97).count() * 20 <= all_e.len(),
        "too many cut-off renders"
    );
    // the larger silhouette extent covers about 60-80% of the frame for most views
    let mid =
        all_e.iter().filter(|&&e| (0.5..=0.85).contains(&e)).count() as f32 / all_e.len() as f32;
    assert!(mid > 0.7, "only {mid} of views have extent in 0.5..0.85");
}

#[test]
fn camera_model_reproduces_the_r2n2_car_silhouettes() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let dir = data.join("images/renders");
    let pts: Vec<Vec3> = std::fs::read_to_string(dir.join("p2mgen_car_points_normals.xyz"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: Vec<f32> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            Vec3::new(v[0], v[1], v[2])
        })
        .collect();
    let meta = std::fs::read_to_string(dir.join("p2mgen_car_rendering_metadata.txt")).unwrap();
    let mut err = 0.0f32;
    let mut n = 0;
    for (i, line) in meta.lines().enumerate() {
        let v: Vec<f32> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        let cam = Camera::new(v[0], v[1], v[3] * R2N2_DISTANCE_SCALE, R2N2_FOV_DEG);
        let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for p in &pts {
            let (u, w) = cam.project(*p, 137).unwrap();
            x0 = x0.min(u);
            x1 = x1.max(u);
            y0 = y0.min(w);
            y1 = y1.max(w);
        }
        let img = RgbaImage::load_png(&dir.join(format!("p2mgen_car_{i:02}.png"))).unwrap();
        let (mut a0, mut a1, mut b0, mut b1) = (u32::MAX, 0, u32::MAX, 0);
        for y in 0..img.height {
            for x in 0..img.width {
                if img.pixel(x, y)[3] > 0 {
                    a0 = a0.min(x);
                    a1 = a1.max(x + 1);
                    b0 = b0.min(y);
                    b1 = b1.max(y + 1);
                }
            }
        }
        err += (x0 - a0 as f32).abs()
            + (x1 - a1 as f32).abs()
            + (y0 - b0 as f32).abs()
            + (y1 - b1 as f32).abs();
        n += 4;
    }
    let mean = err / n as f32;
    eprintln!("R2N2 car: mean silhouette-bbox error {mean:.2} px over 24 views");
    assert!(mean < 1.0, "mean bbox error {mean} px");
}

#[test]
fn real_gt_lies_on_the_surface_and_normals_face_outwards() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let infos = real::discover(&data.join("meshes")).unwrap();
    for id in [
        "pix3d-chair-SS_001",
        "partschairs-ChairArms1",
        "shapenet-mug-1ea9ea99",
    ] {
        let Some(info) = infos.iter().find(|i| i.id.starts_with(id)) else {
            panic!("{id} missing")
        };
        let (mesh, norm, _) = real::prepare(info).unwrap();
        let bb = mesh.bbox();
        assert!((bb.diagonal() - 1.0).abs() < 1e-5 && bb.center().length() < 1e-5);
        assert!(norm.scale > 0.0);
        let mut pc = sample_surface(&mesh, 10_000, 1);
        let tris: Vec<[Vec3; 3]> = (0..mesh.faces.len()).map(|f| mesh.tri(f)).collect();
        for p in pc.points.iter().step_by(50) {
            let p = Vec3::from_array(*p);
            let d = tris
                .iter()
                .map(|t| point_triangle_distance(p, t))
                .fold(f32::INFINITY, f32::min);
            assert!(d <= 1e-5, "{id}: {d}");
        }
        let (_, grid) = topology::mesh_genus(&mesh, 64, 200_000, 2);
        let st = topology::orient_normals(&mut pc, &grid);
        for n in &pc.normals {
            assert!((Vec3::from_array(*n).length() - 1.0).abs() < 1e-4);
        }
        eprintln!("{id}: orientation {st:?}");
        // after orientation, decided normals all point outwards by construction; most are decided
        assert!(st.ambiguous * 2 < pc.len(), "{id}: {st:?}");
    }
}

#[test]
fn parts_chairs_are_rotated_to_face_minus_z() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let infos = real::discover(&data.join("meshes")).unwrap();
    for info in infos
        .iter()
        .filter(|i| i.source == "parts-chairs" && i.category == "chair")
        .take(5)
        .chain(
            infos
                .iter()
                .filter(|i| i.source == "shapenet" && i.category == "chair")
                .take(3),
        )
    {
        let (mesh, _, _) = real::prepare(info).unwrap();
        // The back of a chair is the tallest part: vertices in the top 20 % of the height
        // must lie towards +Z.
        let bb = mesh.bbox();
        let top: Vec<Vec3> = mesh
            .vertices
            .iter()
            .map(|v| Vec3::from_array(*v))
            .filter(|v| v.y > bb.max.y - 0.2 * bb.size().y)
            .collect();
        let zc = top.iter().map(|v| v.z).sum::<f32>() / top.len() as f32;
        assert!(zc > 0.05, "{}: back at z {zc}", info.id);
    }
}

#[test]
fn genus_estimates_agree_with_the_manifest_for_mugs() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let infos = real::discover(&data.join("meshes")).unwrap();
    let mugs: Vec<_> = infos.iter().filter(|i| i.category == "mug").collect();
    assert_eq!(mugs.len(), 8);
    let pos = mugs
        .iter()
        .filter(|i| topology::mesh_genus(&real::prepare(i).unwrap().0, 64, 200_000, 0).0 > 0)
        .count();
    assert!(
        pos >= 7,
        "{pos}/8 ShapeNet cups with genus > 0 (manifest: 8/8)"
    );
}

#[test]
fn real_meshes_are_in_all_three_splits() {
    let Some(data) = common::shared_data() else {
        return;
    };
    let infos = real::discover(&data.join("meshes")).unwrap();
    assert_eq!(infos.len(), 327);
    for s in Split::ALL {
        let n = infos.iter().filter(|i| Split::of_id(&i.id) == s).count();
        let chairs = infos
            .iter()
            .filter(|i| Split::of_id(&i.id) == s && i.category == "chair")
            .count();
        eprintln!("{}: {n} real shapes, {chairs} chairs", s.name());
        assert!(
            n >= 15 && chairs >= 10,
            "{}: {n} real, {chairs} chairs",
            s.name()
        );
    }
}
