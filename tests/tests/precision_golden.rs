//! What f16, bf16 and int8 storage do to the golden reconstruction. The authors' architecture with
//! deterministic weights (tests/gen/detweights.py) is converted by the weights-tool to f32, f16,
//! bf16 and int8; each runs the same full reconstruction (the golden input tensor, the golden
//! sampling seed, 10 000 samples, tau 0.1 / 0.05); each final mesh is compared with the f32 mesh
//! and with PyTorch's golden mesh (`pipeline_full`: V3 on the faces kept after prune 2), by the
//! Chamfer distance on seeded surface samples.
//!
//! `cargo test --release -p tmnet-lite-tests --test precision_golden -- --nocapture` prints the
//! figures (docs/weights-tool.md quotes them).

use tmnet_lite::{DType, ReconstructOptions};
use tmnet_lite_tests::detweights::{svr_tmnet_state_dict, ArchCfg, NamedTensor, TensorData, DEFAULT_SEED};
use tmnet_lite_tests::golden::Bundle;
use tmnet_lite_weights::{compare_models, convert, figures_table, CompareInput, CompareOptions, ConvertOptions, SourceFormat, StateDict, Tensor};

fn state_dict(tensors: &[NamedTensor]) -> StateDict {
    let mut sd = StateDict::new(SourceFormat::Safetensors);
    for t in tensors {
        let tensor = match &t.data {
            TensorData::F32(v) => Tensor::from_f32(&t.shape, v),
            TensorData::I64(v) => Tensor::from_i64(&t.shape, v),
        };
        sd.push(t.name.clone(), tensor).unwrap();
    }
    sd
}

/// PyTorch's golden final mesh (reference_pipeline.py): V3 on the template faces alive after prune 2.
fn torch_mesh() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let p = Bundle::load("pipeline_full");
    let t = Bundle::load("template");
    let faces = t.idx3("F0").into_iter().zip(p.u8("kept2")).filter(|(_, k)| *k == 1).map(|(f, _)| f).collect();
    (p.f32x3("V3"), faces)
}

#[test]
fn reduced_precision_changes_the_golden_reconstruction_little() {
    let sd = state_dict(&svr_tmnet_state_dict(DEFAULT_SEED, &ArchCfg::FULL));
    let mut models = Vec::new();
    for (dt, l1) in [(DType::F32, None), (DType::F16, None), (DType::BF16, None), (DType::I8, None), (DType::I8, Some(DType::F16))] {
        let (bytes, report) = convert(&sd, &ConvertOptions { dtype: Some(dt), i8_head_l1: l1, ..Default::default() }).unwrap();
        let worst = report.tensors.iter().max_by(|a, b| a.max_abs_err.total_cmp(&b.max_abs_err)).unwrap();
        let label = if l1.is_some() { "i8/l1:f16".to_string() } else { dt.name().to_string() };
        eprintln!("{label}: {} bytes, per-tensor max abs error up to {:.3e} ({})", bytes.len(), worst.max_abs_err, worst.name);
        // Every tensor's error is reported, and none exceeds what the storage type allows.
        assert_eq!(report.tensors.iter().filter(|t| !t.name.ends_with(".scale")).count(), 82);
        for t in &report.tensors {
            let bound = match t.dtype {
                DType::F32 => 2f64.powi(-24) * t.max_abs,
                DType::F16 => 2f64.powi(-11) * t.max_abs + 2f64.powi(-25),
                DType::BF16 => 2f64.powi(-8) * t.max_abs,
                // Per output row: half a step of scale max|row| / 127.
                _ => t.max_abs / 254.0 * 1.0001,
            };
            assert!(t.max_abs_err <= bound, "{} {}: error {:.3e} above {:.3e}", dt.name(), t.name, t.max_abs_err, bound);
        }
        models.push((label, bytes));
    }

    let enc = Bundle::load("encoder_full");
    let g = Bundle::load("pipeline_full");
    let seed = u64::from_str_radix(g.meta_at(&["sampling_seed"]).as_str().unwrap().trim_start_matches("0x"), 16).unwrap();
    let n = g.meta_at(&["n_samples"]).as_u64().unwrap() as usize;
    let tau = [g.meta_at(&["tau1"]).as_f64().unwrap() as f32, g.meta_at(&["tau2"]).as_f64().unwrap() as f32];
    let opts = CompareOptions { reconstruct: ReconstructOptions { seed, num_samples: Some(n), tau: Some(tau), ..Default::default() }, threads: 2, cd_points: 100_000, ..Default::default() };
    let (tv, tf) = torch_mesh();
    let target = tmnet_lite_eval::sample_mesh(&tv, &tf, opts.cd_points, opts.cd_seed);
    let input = enc.f32("input");
    let refs: Vec<(String, &[u8])> = models.iter().map(|(l, b)| (l.clone(), b.as_slice())).collect();
    let figs = compare_models(&refs, &CompareInput::Tensor(&input), Some(&target), &opts).unwrap();
    eprint!("{}", figures_table(&figs));

    let f32m = &figs[0];
    // Our f32 reconstruction is PyTorch's: a handful of faces flip (see engine_golden), and 100 000
    // samples on two surfaces leave a CD floor of about 3e-5.
    let floor = f32m.cd_to_target.unwrap().cd;
    assert!(floor < 1e-4, "f32 vs PyTorch: CD {floor:e}");
    assert_eq!(f32m.cd_to_reference.cd, 0.0);
    // Bounds about 5x above what a healthy build measures (docs/weights-tool.md quotes the
    // figures). `base`: the deform-only meshes (template topology, so no pruning flips and no
    // sampling noise); the full pipeline's CD is dominated by faces pruned differently (the golden
    // model's estimator outputs sit within 3e-6 of the thresholds). A broken f16 / int8 path
    // (wrong scales, rows, rounding) moves the vertices by tenths and the CDs to 1e-2 or more.
    let get = |label: &str| figs.iter().find(|m| m.label == label).unwrap();
    for (label, max_base, max_cd, max_faces) in [("f16", 5e-5, 2e-3, 500), ("bf16", 4e-4, 2e-3, 800), ("i8", 2e-2, 3e-2, 2000), ("i8/l1:f16", 1e-3, 3e-3, 1000)] {
        let m = get(label);
        let (_, base) = m.deform_only.unwrap();
        assert!(base.cd <= max_base, "{label}: deform-only CD to the f32 mesh {:e} above {max_base:e}", base.cd);
        assert!(m.cd_to_reference.cd <= max_cd, "{label}: CD to the f32 mesh {:e} above {max_cd:e}", m.cd_to_reference.cd);
        assert!(m.faces_differing <= max_faces, "{label}: {} template faces pruned differently", m.faces_differing);
        assert!(base.cd > 0.0 && m.target_change(f32m).unwrap().is_finite(), "{label}: the mesh should differ from f32 at least a little");
    }
    // One int8 scale per row of a head's first layer loses its latent columns (the xyz columns set
    // the scale); keeping that layer in f16 is much closer.
    assert!(get("i8/l1:f16").deform_only.unwrap().1.cd * 5.0 < get("i8").deform_only.unwrap().1.cd);
}
