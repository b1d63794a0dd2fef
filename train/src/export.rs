//! Export to the core's compact weights format: batch norm folded (eps 1e-5) into the canonical
//! tensor names of `tmnet_lite::config::names`.

use anyhow::{anyhow, Result};
use burn::nn::BatchNorm;
use tmnet_lite::config::{names, EncoderKind};
use tmnet_lite::format::{DType, MetaValue};
use tmnet_lite::{ModelConfig, WeightsWriter};

use crate::config::{InputKind, TemplateChoice};

/// What kind of model an export declares: its encoder input and its template.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExportKind {
    /// Images (ResNet) or point clouds (PointNet).
    pub input: InputKind,
    /// The built-in sphere, or a template embedded in the file.
    pub template: TemplateChoice,
}

impl From<InputKind> for ExportKind {
    fn from(input: InputKind) -> Self {
        ExportKind { input, template: TemplateChoice::Sphere }
    }
}
use crate::loss::to_vec;
use crate::model::{Arch, Conv, Head, PointLayer, TmNet};

/// Folded `(scale, shift)` of a batch norm in eval mode.
fn bn_fold(bn: &BatchNorm) -> (Vec<f32>, Vec<f32>) {
    let g = to_vec(bn.gamma.val());
    let b = to_vec(bn.beta.val());
    let m = to_vec(bn.running_mean.value());
    let v = to_vec(bn.running_var.value());
    let eps = bn.epsilon as f32;
    let s: Vec<f32> = g.iter().zip(&v).map(|(g, v)| g / (v + eps).sqrt()).collect();
    let t: Vec<f32> = (0..s.len()).map(|i| b[i] - s[i] * m[i]).collect();
    (s, t)
}

/// Conv + BN folded: (weight `[out, in, k, k]`, bias `[out]`).
fn fold_conv(c: &Conv, bn: &BatchNorm) -> (Vec<f32>, Vec<usize>, Vec<f32>) {
    let w = to_vec(c.weight.val());
    let dims = c.weight.val().dims().to_vec();
    let (s, t) = bn_fold(bn);
    let per = w.len() / dims[0];
    let wf: Vec<f32> = w.iter().enumerate().map(|(i, &x)| x * s[i / per]).collect();
    (wf, dims, t)
}

/// A head's layers as (`weight [out, in]`, `bias [out]`) with BN folded; layer 1 has input
/// `[xyz; latent]`.
pub fn fold_head(h: &Head) -> Vec<(Vec<f32>, [usize; 2], Vec<f32>)> {
    let mut out = Vec::new();
    // [in, out] -> [out, in], scaled per output row.
    let tr = |w: &[f32], rows_in: usize, cols_out: usize, s: Option<&[f32]>| -> Vec<f32> {
        let mut o = vec![0f32; w.len()];
        for i in 0..rows_in {
            for j in 0..cols_out {
                o[j * rows_in + i] = w[i * cols_out + j] * s.map_or(1.0, |s| s[j]);
            }
        }
        o
    };
    let wx = to_vec(h.w1x.val());
    let wz = to_vec(h.w1z.val());
    let [pdim, h1] = h.w1x.val().dims();
    let latent = wz.len() / h1;
    let b1 = to_vec(h.b1.val());
    let (s, t) = bn_fold(&h.bn1);
    let mut w = Vec::with_capacity(wx.len() + wz.len());
    w.extend_from_slice(&wx);
    w.extend_from_slice(&wz);
    let wt = tr(&w, pdim + latent, h1, Some(&s));
    let bf: Vec<f32> = (0..h1).map(|j| s[j] * b1[j] + t[j]).collect();
    out.push((wt, [h1, pdim + latent], bf));
    for l in &h.hidden {
        let [i, o] = l.w.val().dims();
        let (s, t) = bn_fold(&l.bn);
        let b = to_vec(l.b.val());
        out.push((tr(&to_vec(l.w.val()), i, o, Some(&s)), [o, i], (0..o).map(|j| s[j] * b[j] + t[j]).collect()));
    }
    let [i, o] = h.wo.val().dims();
    out.push((tr(&to_vec(h.wo.val()), i, o, None), [o, i], to_vec(h.bo.val())));
    out
}

/// The model configuration a trained network declares.
pub fn model_config(arch: &Arch, stages: usize, tau: [f32; 2]) -> ModelConfig {
    let mut c = ModelConfig::authors_svr();
    c.input_size = arch.input_size;
    c.latent = arch.latent;
    c.head_widths = arch.head_widths.clone();
    c.encoder_width = arch.enc_widths[0];
    c.stages = stages.clamp(1, 3);
    c.tau = tau;
    c.estimator_input = arch.estimator_input();
    c.name = "tmnet-lite-default".into();
    c
}

/// A PointNet layer as (`weight [out, in]`, `bias [out]`) with its BN folded.
fn fold_point_layer(l: &PointLayer) -> (Vec<f32>, [usize; 2], Vec<f32>) {
    let [i, o] = l.w.val().dims();
    let (s, t) = bn_fold(&l.bn);
    let w = to_vec(l.w.val());
    let b = to_vec(l.b.val());
    let mut wt = vec![0f32; w.len()];
    for r in 0..i {
        for c in 0..o {
            wt[c * i + r] = w[r * o + c] * s[c];
        }
    }
    (wt, [o, i], (0..o).map(|c| s[c] * b[c] + t[c]).collect())
}

/// Serialize `model` (eval-mode statistics) to compact-format bytes: an image model (ResNet
/// encoder), or with `input` points a TMNet-AE model (PointNet encoder, `pointnet.*`).
pub fn export(model: &TmNet, arch: &Arch, stages: usize, tau: [f32; 2], dtype: DType, description: &str, kind: impl Into<ExportKind>) -> Result<Vec<u8>> {
    let ExportKind { input, template } = kind.into();
    let mut cfg = model_config(arch, stages, tau);
    if input == InputKind::Points {
        cfg.encoder = EncoderKind::PointNet;
        cfg.name = "tmnet-lite-ae".into();
    }
    if template != TemplateChoice::Sphere {
        cfg.template = tmnet_lite::config::TemplateKind::Embedded;
        cfg.name.push_str("-square");
    }
    cfg.validate().map_err(|e| anyhow!("{e}"))?;
    let mut w = WeightsWriter::new();
    w.meta_all(&cfg.to_metadata());
    w.meta("description", MetaValue::Str(description.into()));
    w.meta("source", MetaValue::Str("tmnet-lite-train (burn 0.22, Flex backend)".into()));
    let e = anyhow_fmt;
    if template != TemplateChoice::Sphere {
        // Always f32: the template is the deformation's input, stored exactly as trained on.
        let m = template.mesh();
        let pv: Vec<f32> = m.positions.iter().flatten().copied().collect();
        let fv: Vec<u32> = m.faces.iter().flatten().copied().collect();
        w.f32("template.vertices", &[m.positions.len(), 3], &pv, DType::F32).map_err(e)?;
        w.u32("template.faces", &[m.faces.len(), 3], &fv).map_err(e)?;
    }
    if input == InputKind::Points {
        let pn = model.pointnet.as_ref().ok_or_else(|| anyhow!("a points run's checkpoint has no PointNet"))?;
        let layers = pn.layers.iter().enumerate().map(|(k, l)| (format!("pointnet.conv{}", k + 1), l)).chain(std::iter::once(("pointnet.fc".to_string(), &pn.fc)));
        for (name, l) in layers {
            let (lw, shape, lb) = fold_point_layer(l);
            w.f32(&format!("{name}.weight"), &shape, &lw, dtype).map_err(e)?;
            w.f32(&format!("{name}.bias"), &[shape[0]], &lb, dtype).map_err(e)?;
        }
        write_heads(&mut w, model, stages, dtype)?;
        return Ok(w.to_bytes());
    }
    let enc = &model.encoder;
    let (cw, cd, cb) = fold_conv(&enc.conv1, &enc.bn1);
    w.f32("encoder.conv1.weight", &cd, &cw, dtype).map_err(e)?;
    w.f32("encoder.conv1.bias", &[cb.len()], &cb, dtype).map_err(e)?;
    for (li, layer) in enc.layers.iter().enumerate() {
        for (bi, b) in layer.iter().enumerate() {
            for (ci, (c, bn)) in [(&b.conv1, &b.bn1), (&b.conv2, &b.bn2)].into_iter().enumerate() {
                let (cw, cd, cb) = fold_conv(c, bn);
                let name = names::encoder_block_conv(li + 1, bi, ci + 1);
                w.f32(&format!("{name}.weight"), &cd, &cw, dtype).map_err(e)?;
                w.f32(&format!("{name}.bias"), &[cb.len()], &cb, dtype).map_err(e)?;
            }
            if let (Some(c), Some(bn)) = (&b.down, &b.down_bn) {
                let (cw, cd, cb) = fold_conv(c, bn);
                let name = names::encoder_downsample(li + 1);
                w.f32(&format!("{name}.weight"), &cd, &cw, dtype).map_err(e)?;
                w.f32(&format!("{name}.bias"), &[cb.len()], &cb, dtype).map_err(e)?;
            }
        }
    }
    // fc: [in, latent] -> [latent, in].
    let fw = to_vec(enc.fc_w.val());
    let [fin, fout] = enc.fc_w.val().dims();
    let mut ft = vec![0f32; fw.len()];
    for i in 0..fin {
        for j in 0..fout {
            ft[j * fin + i] = fw[i * fout + j];
        }
    }
    w.f32("encoder.fc.weight", &[fout, fin], &ft, dtype).map_err(e)?;
    w.f32("encoder.fc.bias", &[fout], &to_vec(enc.fc_b.val()), dtype).map_err(e)?;
    write_heads(&mut w, model, stages, dtype)?;
    Ok(w.to_bytes())
}

fn write_heads(w: &mut WeightsWriter, model: &TmNet, stages: usize, dtype: DType) -> Result<()> {
    let used_heads = match stages {
        1 => 2,
        2 => 4,
        _ => 5,
    };
    for (hi, h) in model.heads.iter().enumerate().take(used_heads) {
        for (li, (lw, shape, lb)) in fold_head(h).into_iter().enumerate() {
            w.f32(&names::head_weight(names::HEADS[hi], li + 1), &shape, &lw, dtype).map_err(anyhow_fmt)?;
            w.f32(&names::head_bias(names::HEADS[hi], li + 1), &[shape[0]], &lb, dtype).map_err(anyhow_fmt)?;
        }
    }
    Ok(())
}

fn anyhow_fmt(e: tmnet_lite::Error) -> anyhow::Error {
    anyhow!("{e}")
}
