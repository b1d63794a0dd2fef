//! Export: compact file -> safetensors with the authors' key names and identity batch norms, so a
//! model trained or converted here can be fine-tuned in PyTorch (`load_state_dict(strict=False)`:
//! the unused STN of a tmnet-ae and absent heads of a partial model are simply missing).

use tmnet_lite::config::{EncoderKind, ModelConfig};
use tmnet_lite::Weights;

use crate::convert::{compact_blocks, fold_bn, identity_var, meta_keys, metadata_to_json, Bn, DEFAULT_EPS};
use crate::error::{ibail, ierr, Result};
use crate::tensor::{SourceFormat, StateDict, Tensor, TensorDType};

/// The compact file as a state dict (tensors exactly as stored; the metadata kept).
pub fn compact_to_state_dict(w: &Weights<'_>) -> Result<StateDict> {
    let mut sd = StateDict::new(SourceFormat::Compact);
    for info in w.tensors() {
        let v = w.get(&info.name).ok_or_else(|| ierr!(MissingKey, "tensor '{}' vanished", info.name))?;
        sd.tensors.push((info.name.clone(), Tensor { shape: info.shape.clone(), dtype: TensorDType::from_compact(info.dtype), data: v.bytes.to_vec() }));
    }
    sd.compact_metadata = Some(w.metadata().clone());
    Ok(sd)
}

/// The authors' state dict for a compact file (unfolded with identity batch norms), in the
/// authors' key order. Every identity batch norm is checked: folding it again (as [`crate::convert`]
/// does) gives back the compact file's f32 values bit for bit.
pub fn export_state_dict(w: &Weights<'_>) -> Result<StateDict> {
    let config = ModelConfig::from_metadata(w.metadata())?;
    let compact = compact_to_state_dict(w)?;
    let mut blocks = compact_blocks(&compact, &config);
    // The authors register their heads as decoder, decoder2, estimate, estimate2, refine.
    let rank = |b: &crate::layout::Block| {
        let conv = b.layers.first().map(|l| l.conv.as_str()).unwrap_or("");
        ["decoder.0.", "decoder2.0.", "estimate.", "estimate2.", "refine."].iter().position(|p| conv.starts_with(p)).unwrap_or(0)
    };
    blocks.sort_by_key(rank);
    let eps = DEFAULT_EPS;
    let var = identity_var(eps);
    let mut out = StateDict::new(SourceFormat::Safetensors);
    let mut order = Vec::new();
    for b in &blocks {
        let mut convs = Vec::new();
        let mut bns = Vec::new();
        for l in &b.layers {
            let wn = format!("{}.weight", l.canon);
            let bn_name = format!("{}.bias", l.canon);
            let wv = w.f32(&wn, &l.compact_shape())?;
            let bv = w.f32(&bn_name, &[l.out()])?;
            let out_c = l.out();
            let mut c = vec![(format!("{}.weight", l.conv), Tensor::from_f32(&l.weight_shape, &wv))];
            let mut n = Vec::new();
            match &l.bn {
                Some(bn) => {
                    let (conv_bias, beta) = if l.conv_bias { (Some(bv.to_vec()), vec![0f32; out_c]) } else { (None, bv.to_vec()) };
                    if let Some(cb) = &conv_bias {
                        c.push((format!("{}.bias", l.conv), Tensor::from_f32(&[out_c], cb)));
                    }
                    n.push((format!("{bn}.weight"), Tensor::from_f32(&[out_c], &vec![1.0; out_c])));
                    n.push((format!("{bn}.bias"), Tensor::from_f32(&[out_c], &beta)));
                    n.push((format!("{bn}.running_mean"), Tensor::from_f32(&[out_c], &vec![0.0; out_c])));
                    n.push((format!("{bn}.running_var"), Tensor::from_f32(&[out_c], &vec![var; out_c])));
                    n.push((format!("{bn}.num_batches_tracked"), Tensor::from_i64(&[], &[0])));
                    // Bit-exactness: fold the identity back.
                    let w64: Vec<f64> = wv.iter().map(|&x| x as f64).collect();
                    let cb64: Option<Vec<f64>> = conv_bias.as_ref().map(|b| b.iter().map(|&x| x as f64).collect());
                    let ones = vec![1.0f64; out_c];
                    let zeros = vec![0.0f64; out_c];
                    let beta64: Vec<f64> = beta.iter().map(|&x| x as f64).collect();
                    let vars = vec![var as f64; out_c];
                    let (fw, fb) = fold_bn(&w64, out_c, cb64.as_deref(), Some(&Bn { weight: &ones, bias: &beta64, mean: &zeros, var: &vars }), eps);
                    for (name, got, want) in [(&wn, &fw, &wv[..]), (&bn_name, &fb, &bv[..])] {
                        if let Some(i) = got.iter().zip(want).position(|(&g, &x)| (g as f32).to_bits() != x.to_bits()) {
                            ibail!(NotExact, "tensor '{}': element {} does not survive the identity batch norm exactly", name, i);
                        }
                    }
                }
                None => c.push((format!("{}.bias", l.conv), Tensor::from_f32(&[out_c], &bv))),
            }
            if b.convs_first {
                convs.extend(c);
                bns.extend(n);
            } else {
                convs.extend(c);
                convs.extend(n);
            }
        }
        order.extend(convs);
        order.extend(bns);
    }
    // Non-network tensors (embedded template) keep their names.
    for (n, t) in &compact.tensors {
        if n.starts_with("template.") {
            order.push((n.clone(), t.clone()));
        }
    }
    out.tensors = order;
    let rec: Vec<serde_json::Value> = w.tensors().iter().map(|t| serde_json::json!([t.name, t.dtype.name()])).collect();
    let (maj, min) = w.version();
    out.metadata = vec![
        ("format".into(), "pt".into()),
        (meta_keys::SOURCE.into(), format!("tmnet-lite compact v{maj}.{min}, checksum {:016x}", w.checksum())),
        (meta_keys::EPS.into(), format!("{eps:e}")),
        (
            "tmnet_lite.arch".into(),
            match config.encoder {
                EncoderKind::ResNet18 => "tmnet-svr".into(),
                EncoderKind::PointNet => "tmnet-ae".into(),
            },
        ),
        ("tmnet_lite.stages".into(), config.stages.to_string()),
        (meta_keys::METADATA.into(), metadata_to_json(w.metadata())),
        (meta_keys::TENSORS.into(), serde_json::Value::Array(rec).to_string()),
    ];
    Ok(out)
}

/// Export a compact file to safetensors bytes (see [`export_state_dict`]).
pub fn export_safetensors(w: &Weights<'_>) -> Result<Vec<u8>> {
    let sd = export_state_dict(w)?;
    crate::safetensors::write(&sd.tensors, &sd.metadata)
}
