//! Conversion: key maps, folding against PyTorch outputs, stage handling, dtypes, export round trips,
//! verification problems.

mod common;

use common::*;
use tmnet_lite::config::EncoderKind;
use tmnet_lite::{DType, ModelConfig, Weights};
use tmnet_lite_weights::*;

fn sd_of(name: &str) -> StateDict {
    read_checkpoint(&read_fixture(name)).unwrap()
}

fn conv(sd: &StateDict, o: ConvertOptions) -> (Weights<'static>, ConvertReport) {
    let (bytes, rep) = convert(sd, &o).unwrap_or_else(|e| panic!("{e}"));
    (Weights::from_vec(bytes).unwrap(), rep)
}

fn check_heads(w: &Weights, heads: &[&str]) {
    let g = &expected()["svr_golden"];
    let inputs: Vec<Vec<f32>> = g["head_input"].as_array().unwrap().iter().map(|p| json_f64s(p).into_iter().map(|x| x as f32).collect()).collect();
    for &canon in heads {
        let src = head_source(canon).unwrap();
        let want = g["heads"][src].as_array().unwrap();
        for (x, y) in inputs.iter().zip(want) {
            close(&common::head(w, canon, x), &json_f64s(y), 2e-5, canon);
        }
    }
}

#[test]
fn svr_legacy_and_zip_convert_to_models_matching_pytorch() {
    let mut tensors = Vec::new();
    for name in ["svr_tiny_legacy.pth", "svr_tiny_zip.pth", "svr_tiny.safetensors"] {
        let sd = sd_of(name);
        assert_eq!(detect_layout(&sd), Layout::SvrTmnet { stages_present: 3, untrained: vec![], absent: vec![] });
        let (w, rep) = conv(&sd, ConvertOptions { name: Some("tiny".into()), ..Default::default() });
        let c = ModelConfig::from_metadata(w.metadata()).unwrap();
        assert_eq!((c.stages, c.latent, c.head_widths.clone(), c.name.as_str()), (3, 5, vec![8, 4, 2], "tiny"));
        assert!(w.metadata().str("source").unwrap().contains("svr-tmnet"));
        // 21 encoder layers + 5 heads x 4 layers, weight + bias each.
        assert_eq!(w.tensors().len(), 2 * (21 + 20));
        assert_eq!(rep.tensors.len(), w.tensors().len());
        assert!(rep.max_abs_err() < 1e-6, "f32 rounding only: {}", rep.max_abs_err());
        check_heads(&w, &["deform1", "estimate1", "deform2", "estimate2", "refine"]);
        // conv1 + bn1 on a 7x7 patch, and layer2's downsample + BN on one pixel.
        let g = &expected()["svr_golden"];
        let patch: Vec<f32> = json_f64s(&g["conv1_patch"]).into_iter().map(|x| x as f32).collect();
        close(&dense(&w, "encoder.conv1", &patch), &json_f64s(&g["conv1_bn1"]), 2e-5, "conv1+bn1");
        let px: Vec<f32> = json_f64s(&g["layer2_ds_input"]).into_iter().map(|x| x as f32).collect();
        close(&dense(&w, "encoder.layer2.0.downsample", &px), &json_f64s(&g["layer2_ds"]), 2e-5, "downsample");
        assert_eq!(w.get("encoder.layer2.0.downsample.weight").unwrap().info.shape, vec![4, 2, 1, 1]);
        assert_eq!(w.get("deform1.l1.weight").unwrap().info.shape, vec![8, 8]);
        tensors.push(w.tensors().iter().map(|t| (t.name.clone(), w.get(&t.name).unwrap().bytes.to_vec())).collect::<Vec<_>>());
    }
    assert_eq!(tensors[0], tensors[1], "legacy and zip give the same weights");
    assert_eq!(tensors[0], tensors[2], "safetensors gives the same weights");
}

#[test]
fn subnet1_checkpoint_is_refused_or_built_as_asked() {
    let sd = sd_of("svr_tiny_subnet1.pth");
    let lay = detect_layout(&sd);
    assert_eq!(
        lay,
        Layout::SvrTmnet { stages_present: 1, untrained: vec!["decoder2.0".into(), "estimate2".into(), "refine".into()], absent: vec![] }
    );
    let e = convert(&sd, &ConvertOptions::default()).unwrap_err();
    assert_eq!(e.kind(), ImportErrorKind::Untrained);
    assert!(e.message().contains("decoder2.0.*") && e.message().contains("subnet-1") && e.message().contains("--stages 1"), "{e}");
    let e = convert(&sd, &ConvertOptions { stages: Some(2), ..Default::default() }).unwrap_err();
    assert_eq!(e.kind(), ImportErrorKind::Untrained, "{e}");
    let (w, _) = conv(&sd, ConvertOptions { stages: Some(1), ..Default::default() });
    assert_eq!(ModelConfig::from_metadata(w.metadata()).unwrap().stages, 1);
    assert!(w.get("deform1.l1.weight").is_some() && w.get("estimate1.l4.bias").is_some());
    assert!(w.get("deform2.l1.weight").is_none() && w.get("refine.l1.weight").is_none());
    let (w, rep) = conv(&sd, ConvertOptions { stages: Some(3), force: true, ..Default::default() });
    assert!(w.get("refine.l4.weight").is_some());
    assert!(rep.warnings.iter().any(|m| m.contains("untrained")), "{:?}", rep.warnings);
    let problems = verify(&sd);
    assert!(problems.iter().any(|p| p.key.as_deref() == Some("refine.*") && p.severity == Severity::Warning), "{problems:?}");
    assert!(!problems.iter().any(|p| p.severity == Severity::Error), "{problems:?}");
}

#[test]
fn pretrain_autoencoder_becomes_tmnet_ae_and_matches_pytorch() {
    let sd = sd_of("pretrain_tiny.pth");
    assert_eq!(detect_layout(&sd), Layout::PretrainAE);
    let (w, rep) = conv(&sd, ConvertOptions::default());
    let c = ModelConfig::from_metadata(w.metadata()).unwrap();
    assert_eq!((c.encoder, c.stages, c.latent), (EncoderKind::PointNet, 1, 5));
    assert!(w.get("encoder.conv1.weight").is_none(), "the ResNet is not part of a tmnet-ae");
    assert_eq!(w.get("pointnet.conv1.weight").unwrap().info.shape, vec![4, 3]);
    assert_eq!(w.get("pointnet.fc.weight").unwrap().info.shape, vec![5, 10]);
    assert!(rep.notes.iter().any(|n| n.contains("STN")), "{:?}", rep.notes);
    // PointNet: ReLU after conv1, conv2; none after conv3; max over points; fc + BN + ReLU.
    let g = &expected()["pretrain_golden"];
    let pts: Vec<Vec<f32>> = g["points"].as_array().unwrap().iter().map(|p| json_f64s(p).into_iter().map(|x| x as f32).collect()).collect();
    let mut feat = vec![f32::NEG_INFINITY; 10];
    for p in &pts {
        let h = relu(dense(&w, "pointnet.conv1", p));
        let h = relu(dense(&w, "pointnet.conv2", &h));
        let h = dense(&w, "pointnet.conv3", &h);
        for (f, v) in feat.iter_mut().zip(h) {
            *f = f.max(v);
        }
    }
    let z = relu(dense(&w, "pointnet.fc", &feat));
    close(&z, &json_f64s(&g["latent"]), 2e-5, "pointnet latent");
    // The same file as an image model: its ResNet + decoder.0.
    let (w, rep) = conv(&sd, ConvertOptions { target: Target::Svr, ..Default::default() });
    assert_eq!(ModelConfig::from_metadata(w.metadata()).unwrap().encoder, EncoderKind::ResNet18);
    assert!(w.get("encoder.fc.weight").is_some() && w.get("pointnet.fc.weight").is_none());
    assert!(!rep.warnings.is_empty());
    let e = convert(&sd, &ConvertOptions { stages: Some(2), ..Default::default() }).unwrap_err();
    assert_eq!(e.kind(), ImportErrorKind::MissingKey, "{e}");
}

#[test]
fn atlasnet_and_torchvision_layouts() {
    let sd = sd_of("atlas_tiny.pth");
    assert_eq!(detect_layout(&sd), Layout::AtlasNetSphere);
    assert!(sd.get("encoder.bn1.num_batches_tracked").is_none());
    let (w, rep) = conv(&sd, ConvertOptions::default());
    assert_eq!(ModelConfig::from_metadata(w.metadata()).unwrap().stages, 1);
    assert!(w.get("deform1.l4.weight").is_some() && w.get("estimate1.l1.weight").is_none());
    assert!(rep.warnings.iter().any(|m| m.contains("stage-1-only")));

    let sd = sd_of("resnet18_tiny.pth");
    assert_eq!(detect_layout(&sd), Layout::TorchvisionResnet18);
    let (w, rep) = conv(&sd, ConvertOptions::default());
    assert_eq!(w.get("encoder.fc.weight").unwrap().info.shape, vec![10, 16]);
    assert_eq!(w.get("encoder.conv1.weight").unwrap().info.shape, vec![2, 3, 7, 7]);
    assert!(w.get("deform1.l1.weight").is_none());
    assert!(rep.warnings.iter().any(|m| m.contains("encoder-only")), "{:?}", rep.warnings);
    assert!(w.metadata().str("description").unwrap().contains("encoder only"));
}

#[test]
fn f16_bf16_and_int8_report_per_tensor_error() {
    let sd = sd_of("svr_tiny_legacy.pth");
    let (w32, r32) = conv(&sd, ConvertOptions::default());
    for dt in [DType::F16, DType::BF16, DType::I8] {
        let (w, rep) = conv(&sd, ConvertOptions { dtype: Some(dt), ..Default::default() });
        let mut worst = 0f64;
        for t in &rep.tensors {
            if t.name.ends_with(".scale") {
                assert_eq!(t.dtype, DType::F32);
                continue;
            }
            let want = if dt == DType::I8 && t.name.ends_with(".bias") { DType::F32 } else { dt };
            assert_eq!(t.dtype, want, "{}", t.name);
            let step = match want {
                DType::F16 => 2f64.powi(-11) * t.max_abs * 1.01 + 6e-8,
                DType::BF16 => 2f64.powi(-8) * t.max_abs * 1.01,
                DType::I8 => t.max_abs / 254.0 * 1.001,
                _ => 1e-6 * t.max_abs + 1e-30,
            };
            assert!(t.max_abs_err <= step, "{} {:?}: err {} > {}", t.name, dt, t.max_abs_err, step);
            worst = worst.max(t.max_abs_err);
        }
        assert!(worst > r32.max_abs_err(), "{dt:?} must report a larger error than f32");
        assert!(w.as_bytes().len() < w32.as_bytes().len());
        // The core reads it back.
        assert!(w.f32("deform1.l1.weight", &[8, 8]).is_ok());
    }
}

#[test]
fn compact_to_safetensors_to_compact_is_bit_identical() {
    let sd = sd_of("svr_tiny_legacy.pth");
    let opts_list = [
        ConvertOptions::default(),
        ConvertOptions { dtype: Some(DType::F16), ..Default::default() },
        ConvertOptions { dtype: Some(DType::BF16), stages: Some(2), name: Some("x".into()), ..Default::default() },
    ];
    for o in opts_list {
        let (compact, _) = convert(&sd, &o).unwrap();
        let w = Weights::from_bytes(&compact).unwrap();
        let st = export_safetensors(&w).unwrap();
        let back = read_checkpoint(&st).unwrap();
        assert_eq!(back.format, SourceFormat::Safetensors);
        assert!(matches!(detect_layout(&back), Layout::SvrTmnet { .. }));
        let (again, rep) = convert(&back, &ConvertOptions::default()).unwrap();
        assert!(again == compact, "{:?}: round trip differs", o.dtype);
        // (the report measures against the f64 fold of the identity BN, 1 +- 2^-26 away)
        assert!(rep.tensors.iter().all(|t| t.max_abs_err <= t.max_abs * 2e-8), "{:?}", o.dtype);
    }
    // The export of a full f32 model lists exactly the authors' keys in the authors' order.
    let (compact, _) = convert(&sd, &ConvertOptions::default()).unwrap();
    let exported = export_state_dict(&Weights::from_bytes(&compact).unwrap()).unwrap();
    let names: Vec<&str> = exported.tensors.iter().map(|(n, _)| n.as_str()).collect();
    let orig: Vec<&str> = sd.tensors.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, orig);
    for (n, t) in &exported.tensors {
        assert_eq!(t.shape, sd.get(n).unwrap().shape, "{n}");
    }
    // Identity batch norm: var chosen so that var + eps rounds to exactly 1 in f32.
    let v = identity_var(1e-5);
    assert_eq!(v + 1e-5f32, 1.0);
    assert!((1.0 / (v as f64 + 1e-5).sqrt() - 1.0).abs() < 2f64.powi(-26));
    // A compact file is itself a checkpoint: converting it without options changes nothing.
    let (same, _) = convert(&read_checkpoint(&compact).unwrap(), &ConvertOptions::default()).unwrap();
    assert!(same == compact);
    // ... and with options it re-encodes.
    let (half, rep) = convert(&read_checkpoint(&compact).unwrap(), &ConvertOptions { dtype: Some(DType::F16), stages: Some(1), ..Default::default() }).unwrap();
    let hw = Weights::from_bytes(&half).unwrap();
    assert!(hw.get("deform2.l1.weight").is_none());
    assert!(rep.tensors.iter().all(|t| t.dtype == DType::F16));
}

#[test]
fn int8_round_trip_is_close_and_other_layouts_export() {
    let sd = sd_of("svr_tiny_zip.pth");
    let (compact, _) = convert(&sd, &ConvertOptions { dtype: Some(DType::I8), ..Default::default() }).unwrap();
    let w = Weights::from_bytes(&compact).unwrap();
    let st = export_safetensors(&w).unwrap();
    let (again, rep) = convert(&read_checkpoint(&st).unwrap(), &ConvertOptions::default()).unwrap();
    let w2 = Weights::from_bytes(&again).unwrap();
    for t in w.tensors() {
        let a = w.f32(&t.name, &t.shape).unwrap();
        let b = w2.f32(&t.name, &t.shape).unwrap();
        let m = a.iter().fold(0f32, |m, x| m.max(x.abs()));
        for (x, y) in a.iter().zip(b.iter()) {
            assert!((x - y).abs() <= m * 1e-6, "{}: {x} vs {y}", t.name);
        }
    }
    assert!(rep.tensors.iter().any(|t| t.dtype == DType::I8));
    // AE and AtlasNet models export and come back identical.
    for (name, o) in [("pretrain_tiny.pth", ConvertOptions::default()), ("atlas_tiny.pth", ConvertOptions::default())] {
        let (compact, _) = convert(&sd_of(name), &o).unwrap();
        let st = export_safetensors(&Weights::from_bytes(&compact).unwrap()).unwrap();
        let (again, _) = convert(&read_checkpoint(&st).unwrap(), &ConvertOptions::default()).unwrap();
        assert!(again == compact, "{name}");
    }
}

#[test]
fn verify_lists_every_problem_with_pytorch_names() {
    let mut sd = sd_of("svr_tiny_legacy.pth");
    sd.tensors.retain(|(n, _)| n != "decoder.0.bn2.running_var" && n != "encoder.layer3.1.conv2.weight");
    for (n, t) in &mut sd.tensors {
        if n == "refine.conv1.weight" {
            t.shape = vec![8, 7, 1];
            t.data.truncate(8 * 7 * 4);
        }
        if n == "estimate.bn1.running_var" {
            t.data[0..4].copy_from_slice(&(-1.0f32).to_le_bytes());
        }
        if n == "encoder.fc.bias" {
            t.data[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
        }
    }
    sd.tensors.push(("decoder.0.extra".into(), Tensor::from_f32(&[1], &[0.0])));
    let problems = verify(&sd);
    let find = |k: &str| problems.iter().find(|p| p.key.as_deref() == Some(k)).unwrap_or_else(|| panic!("{k} not reported: {problems:#?}"));
    assert!(find("decoder.0.bn2.running_var").message.contains("missing"));
    assert!(find("encoder.layer3.1.conv2.weight").message.contains("missing (expected shape 8x8x3x3)"));
    assert!(find("refine.conv1.weight").message.contains("shape 8x7x1 but the layout needs 8x8x1"));
    assert!(find("estimate.bn1.running_var").message.contains("negative"));
    assert!(find("encoder.fc.bias").message.contains("not finite"));
    assert_eq!(find("decoder.0.extra").severity, Severity::Warning);
    // convert refuses with the same list.
    let e = convert(&sd, &ConvertOptions::default()).unwrap_err();
    assert_eq!(e.kind(), ImportErrorKind::Invalid);
    let errs = e.problems().iter().filter(|p| p.severity == Severity::Error).count();
    assert_eq!(errs, 5, "{e}");
    for k in ["decoder.0.bn2.running_var", "encoder.layer3.1.conv2.weight", "refine.conv1.weight", "estimate.bn1.running_var", "encoder.fc.bias"] {
        assert!(e.message().contains(k), "{k} not in: {e}");
    }
    // A dtype problem: an int weight.
    let mut sd = sd_of("atlas_tiny.pth");
    for (n, t) in &mut sd.tensors {
        if n == "decoder.0.conv4.bias" {
            *t = Tensor::from_i64(&[3], &[1, 2, 3]);
        }
    }
    let p = verify(&sd);
    assert!(p.iter().any(|p| p.key.as_deref() == Some("decoder.0.conv4.bias") && p.message.contains("not floating point")), "{p:?}");
    // Options out of range are errors too.
    let sd = sd_of("atlas_tiny.pth");
    assert_eq!(convert(&sd, &ConvertOptions { stages: Some(4), ..Default::default() }).unwrap_err().kind(), ImportErrorKind::InvalidOptions);
    assert_eq!(convert(&sd, &ConvertOptions { eps: -1.0, ..Default::default() }).unwrap_err().kind(), ImportErrorKind::InvalidOptions);
    assert_eq!(convert(&sd, &ConvertOptions { dtype: Some(DType::U32), ..Default::default() }).unwrap_err().kind(), ImportErrorKind::InvalidOptions);
    assert_eq!(convert(&sd, &ConvertOptions { target: Target::Ae, ..Default::default() }).unwrap_err().kind(), ImportErrorKind::InvalidOptions);
}

#[test]
fn fold_matches_the_definition() {
    let w = [1.0, 2.0, 3.0, 4.0];
    let (wf, bf) = fold_bn(
        &w,
        2,
        Some(&[0.5, -0.5]),
        Some(&Bn { weight: &[2.0, 1.0], bias: &[0.1, 0.2], mean: &[1.0, -1.0], var: &[3.0, 0.0] }),
        1e-5,
    );
    let s0 = 2.0 / (3.0f64 + 1e-5).sqrt();
    let s1 = 1.0 / (1e-5f64).sqrt();
    assert_eq!(wf, vec![s0, 2.0 * s0, 3.0 * s1, 4.0 * s1]);
    assert_eq!(bf, vec![s0 * (0.5 - 1.0) + 0.1, s1 * (-0.5 + 1.0) + 0.2]);
    let (wf, bf) = fold_bn(&w, 2, None, None, 1e-5);
    assert_eq!((wf, bf), (w.to_vec(), vec![0.0, 0.0]));
}

#[test]
fn converted_files_load_in_the_core_engine_and_match_pytorch() {
    use tmnet_lite::{Engine, EngineOptions, Head};
    let g = &expected()["svr_golden"];
    let img: Vec<f32> = json_f64s(&g["image32"]).into_iter().map(|x| x as f32).collect();
    let rows: Vec<Vec<f64>> = g["head_input"].as_array().unwrap().iter().map(json_f64s).collect();
    let points: Vec<[f32; 3]> = rows.iter().map(|r| [r[0] as f32, r[1] as f32, r[2] as f32]).collect();
    let latent: Vec<f32> = rows[0][3..].iter().map(|&x| x as f32).collect();
    for (dt, tol) in [(None, 1e-4), (Some(DType::F16), 2e-2)] {
        for name in ["svr_tiny_legacy.pth", "svr_tiny_zip.pth"] {
            let o = ConvertOptions { input_size: Some(32), dtype: dt, ..Default::default() };
            let (bytes, _) = convert(&sd_of(name), &o).unwrap();
            let engine = Engine::new(Weights::from_vec(bytes).unwrap(), EngineOptions { threads: 1, ..Default::default() }).unwrap();
            assert_eq!(engine.config().encoder_width, 2);
            let z = engine.encode_tensor(&img).unwrap();
            let want = json_f64s(&g["latent32"]);
            let scale = want.iter().fold(0f64, |m, x| m.max(x.abs()));
            for (a, b) in z.iter().zip(&want) {
                assert!((*a as f64 - b).abs() <= tol * scale, "{name} {dt:?} encoder: {a} vs {b}");
            }
            for (h, src) in [(Head::Deform1, "decoder.0"), (Head::Estimate1, "estimate"), (Head::Deform2, "decoder2.0"), (Head::Estimate2, "estimate2"), (Head::Refine, "refine")] {
                let got = engine.head(h, &latent, &points).unwrap();
                let want: Vec<f64> = g["heads"][src].as_array().unwrap().iter().flat_map(json_f64s).collect();
                close(&got, &want, if dt.is_none() { 1e-5 } else { 2e-2 }, src);
            }
        }
    }
    // int8 loads too.
    let (bytes, _) = convert(&sd_of("svr_tiny_legacy.pth"), &ConvertOptions { input_size: Some(32), dtype: Some(DType::I8), ..Default::default() }).unwrap();
    assert!(Engine::new(Weights::from_vec(bytes).unwrap(), EngineOptions::default()).is_ok());
}

#[test]
fn canonical_files_with_fourier_estimators_re_encode() {
    // The shipped model's estimators read xyz + 6 Fourier octaves (first layer 3 + 36 + latent wide);
    // canonical-name inputs (compact files, safetensors from train/torch/tmnet_train.py) must be
    // checked against that width, not the authors' 3 + latent.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/tmnet-lite-default.tmw");
    let bytes = std::fs::read(&path).unwrap();
    let sd = read_checkpoint(&bytes).unwrap();
    let (w, _) = conv(&sd, ConvertOptions { dtype: Some(DType::F32), stages: Some(2), ..Default::default() });
    let cfg = ModelConfig::from_metadata(w.metadata()).unwrap();
    assert_eq!(cfg.estimator_input.fourier, 6);
    let first = w.get("estimate1.l1.weight").unwrap();
    assert_eq!(first.info.shape, vec![cfg.head_widths[0], 3 + 36 + cfg.latent]);
    assert!(w.get("refine.l1.weight").is_none());
}
