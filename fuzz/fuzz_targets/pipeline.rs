//! The mesh pipeline fed arbitrary head outputs. Two modes (first byte):
//!
//! * **topology**: a template (icosphere 1 or 2, or arbitrary faces with any indices), positions
//!   with any f32 bits (NaN, infinities), an arbitrary alive mask, estimator outputs and refinement
//!   outputs from the input, run through sampling, per-face errors, pruning, cleanup, boundary
//!   extraction, refinement and compaction exactly as `pipeline::run` chains them;
//! * **engine**: the tiny model with head weights (and sometimes the template) taken from the input,
//!   so every head can output NaN or infinity, reconstructed from an arbitrary latent with arbitrary
//!   options.
//!
//! Either way no step may panic, hang (libFuzzer `-timeout`), or produce an out-of-range index.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tmnet_lite::mesh::template::icosphere;
use tmnet_lite::topology::{boundary, boundary_edges, boundary_pairs, boundary_refine_inputs, cleanup, face_errors, prune, refine, sample_surface, SplitMix64};
use tmnet_lite::{DType, Engine, Mesh, ReconstructOptions, Weights};
use tmnet_lite_fuzz::{assert_mesh_indices, check_reconstruction, engine_opts, tiny_model, Input};

fn topology(inp: &mut Input<'_>) {
    let kind = inp.u8();
    let (mut pos, faces): (Vec<[f32; 3]>, Vec<[u32; 3]>) = match kind % 4 {
        0 | 1 => {
            let m = icosphere(1 + (kind % 2) as u32).unwrap();
            (m.positions, m.faces)
        }
        _ => {
            let nv = inp.u8() as usize % 40;
            let nf = inp.u8() as usize % 80;
            let pos = (0..nv).map(|_| [inp.f32_mixed(), inp.f32_mixed(), inp.f32_mixed()]).collect();
            // Indices mostly in range, sometimes anything.
            let idx = |inp: &mut Input<'_>| if inp.u8() & 15 == 0 { inp.u32() } else { inp.u8() as u32 % (nv as u32 + 2) };
            let faces = (0..nf).map(|_| [idx(inp), idx(inp), idx(inp)]).collect();
            (pos, faces)
        }
    };
    // Deformation output: perturb some vertices with any bits.
    let perturb = inp.u8() as usize;
    for _ in 0..perturb % 16 {
        let v = inp.u16() as usize % pos.len().max(1);
        if let Some(p) = pos.get_mut(v) {
            p[inp.u8() as usize % 3] = inp.f32_bits();
        }
    }
    let mut alive: Vec<bool> = faces.iter().map(|_| true).collect();
    let kills = inp.u8();
    for _ in 0..kills % 32 {
        let f = inp.u16() as usize % faces.len().max(1);
        if let Some(a) = alive.get_mut(f) {
            *a = false;
        }
    }
    let n = 1 + inp.u16() as usize % 600;
    let min_per_face = inp.u8() as usize % 3;
    let tau = inp.f32_mixed().abs();
    let mut rng = SplitMix64::new(inp.u64());
    for _stage in 0..2 {
        let Ok(s) = sample_surface(&pos, &faces, &alive, n, min_per_face, &mut rng) else {
            break;
        };
        assert_eq!(s.points.len(), s.face.len());
        for &f in &s.face {
            assert!((f as usize) < faces.len() && alive[f as usize], "sample on a dead or missing face {f}");
        }
        assert!(s.face.windows(2).all(|w| w[0] <= w[1]));
        // Estimator output: one value per sample (sometimes fewer or more), any bits.
        let ne = match inp.u8() % 8 {
            0 => s.len() / 2,
            1 => s.len() + 3,
            _ => s.len(),
        };
        let e: Vec<f32> = (0..ne).map(|_| inp.f32_mixed()).collect();
        let fe = face_errors(faces.len(), &s.face, &e);
        assert_eq!(fe.len(), faces.len());
        assert!(fe.iter().all(|v| !v.is_nan() && *v >= 0.0), "face error NaN or negative");
        let before = alive.clone();
        prune(&mut alive, &fe, tau);
        cleanup(&faces, &mut alive);
        assert!(alive.iter().zip(&before).all(|(&a, &b)| !a || b), "pruning revived a face");
    }
    let edges = boundary_edges(&faces, &alive);
    assert!(edges.iter().all(|e| e[0] <= e[1]));
    let _ = boundary::boundary_loops(&faces, &alive);
    let _ = boundary::boundary_degrees(&faces, &alive, pos.len());
    let pairs = boundary_pairs(&faces, &alive);
    let live_verts: Vec<u32> = {
        let mut v: Vec<u32> = faces.iter().zip(&alive).filter(|(_, &a)| a).flat_map(|(f, _)| *f).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    for p in &pairs {
        assert!(p.iter().all(|v| live_verts.binary_search(v).is_ok()), "boundary pair {p:?} off the live faces");
    }
    let inputs = boundary_refine_inputs(&pos, &pairs);
    assert_eq!(inputs.len(), pairs.len());
    let ab: Vec<[f32; 2]> = (0..pairs.len()).map(|_| [inp.f32_mixed(), inp.f32_mixed()]).collect();
    let nv = pos.len();
    refine::apply(&mut pos, &pairs, &ab);
    assert_eq!(pos.len(), nv);
    match Mesh::compact_with_maps(&pos, &faces, &alive) {
        Ok(c) => {
            assert_mesh_indices(&c.mesh);
            assert_eq!(c.mesh.faces.len(), alive.iter().filter(|&&a| a).count());
            assert!(c.face_ids.iter().all(|&f| (f as usize) < faces.len()));
            assert!(c.vertex_ids.iter().all(|&v| (v as usize) < nv));
            let _ = tmnet_lite::mesh::obj::write(&c.mesh);
            let _ = tmnet_lite::mesh::ply::write_ascii(&c.mesh);
        }
        Err(_) => {
            // Only a live face with an out-of-range index may be refused.
            assert!(faces.iter().zip(&alive).any(|(f, &a)| a && f.iter().any(|&v| v as usize >= nv)));
        }
    }
}

fn engine(inp: &mut Input<'_>) {
    let flags = inp.u8();
    let head_dtype = [DType::F32, DType::F16, DType::BF16, DType::I8][(flags & 3) as usize];
    let ico = icosphere(1).unwrap();
    let (mut tv, mut tf) = (ico.positions, ico.faces);
    if flags & 4 != 0 {
        for _ in 0..inp.u8() % 8 {
            let i = inp.u8() as usize % tv.len();
            tv[i][inp.u8() as usize % 3] = inp.f32_mixed();
        }
        for _ in 0..inp.u8() % 4 {
            let i = inp.u8() as usize % tf.len();
            tf[i][inp.u8() as usize % 3] = inp.u8() as u32;
        }
    }
    let weight_bytes = inp.bytes(1024);
    let mut wi = Input::new(weight_bytes);
    let mut value = |name: &str, i: usize| -> f32 {
        // Encoder weights stay fixed (the latent is given); head weights come from the input.
        if !name.starts_with("encoder") && !wi.is_empty() {
            wi.f32_mixed()
        } else {
            ((i as f32) * 0.37).sin() * 0.5
        }
    };
    let bytes = tiny_model(&mut value, (&tv, &tf), head_dtype);
    let w = Weights::from_bytes(&bytes).expect("the writer's output parses");
    let Ok(e) = Engine::new(w, engine_opts()) else {
        return;
    };
    let z: Vec<f32> = (0..e.config().latent).map(|_| inp.f32_mixed()).collect();
    let opts = ReconstructOptions {
        stages: Some(1 + inp.u8() as usize % 3),
        prune: inp.u8() % 4 != 0,
        tau: if inp.bool() { Some([inp.f32_mixed().abs(), inp.f32_mixed().abs()]) } else { None },
        num_samples: Some(1 + inp.u16() as usize % 500),
        min_samples_per_face: inp.u8() as usize % 3,
        seed: inp.u64(),
        keep_stages: inp.bool(),
    };
    if let Ok(r) = e.reconstruct_latent(&z, &opts) {
        check_reconstruction(&e, &r);
    }
}

fuzz_target!(|data: &[u8]| {
    let mut inp = Input::new(data);
    if inp.u8() & 1 == 0 {
        topology(&mut inp);
    } else {
        engine(&mut inp);
    }
});
