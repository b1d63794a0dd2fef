//! Warm start from a compact model file (`start --init MODEL.tmw`): the inverse of
//! [`crate::export`], so a shipped model can be trained further without the run directory that
//! made it (a training checkpoint lives outside the repository and can be lost; the model file is
//! committed).
//!
//! Export folds every batch norm into the layer before it, so the statistics are gone: each
//! imported layer carries the folded weight, and its batch norm is the identity in eval mode
//! (running mean 0, running variance `1 - eps`, gamma 1, beta = the folded bias). In eval mode the
//! imported network computes the file's function (up to one rounding per layer); modules a stage
//! freezes run in eval mode, so they stay exact. A module a stage trains runs its batch norms in
//! train mode, which normalises by the batch's statistics: its first steps see a changed function
//! and the running statistics are re-learned from there (momentum 0.1).

use anyhow::{anyhow, bail, Context, Result};
use burn::module::{Param, RunningState};
use burn::nn::{BatchNorm, BatchNormConfig};
use burn::tensor::{Device, Tensor, TensorData};
use tmnet_lite::config::{names, EncoderKind, TemplateKind};
use tmnet_lite::{ModelConfig, Weights};

use crate::config::{InputKind, TemplateChoice};
use crate::model::{Arch, Head, PointLayer, TmNet};

/// What a model file declares, as the trainer needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    /// Network shape.
    pub arch: Arch,
    /// Images or point clouds.
    pub input: InputKind,
    /// Sphere or the embedded unit-square grid.
    pub template: TemplateChoice,
    /// Stages the file holds trained heads for (1 to 3).
    pub stages: usize,
    /// The file's pruning thresholds.
    pub tau: [f32; 2],
}

/// Parses (and checksums) a model file's bytes.
pub fn parse(bytes: &[u8]) -> Result<Weights<'_>> {
    Weights::from_bytes(bytes).map_err(|e| anyhow!("{e}"))
}

/// Reads the model configuration of `w` and checks the trainer can continue it: the canonical
/// layout and the preprocessing this trainer's data pipeline produces.
pub fn describe(w: &Weights<'_>) -> Result<Imported> {
    let cfg = ModelConfig::from_metadata(w.metadata()).map_err(|e| anyhow!("{e}"))?;
    let arch = Arch {
        input_size: cfg.input_size,
        latent: cfg.latent,
        head_widths: cfg.head_widths.clone(),
        enc_widths: [1, 2, 4, 8].map(|m| m * cfg.encoder_width),
        est_stretch: cfg.estimator_input.stretch,
        est_fourier: cfg.estimator_input.fourier,
    };
    let input = match cfg.encoder {
        EncoderKind::ResNet18 => InputKind::Image,
        EncoderKind::PointNet => InputKind::Points,
    };
    let template = match cfg.template {
        TemplateKind::Sphere2562 => TemplateChoice::Sphere,
        TemplateKind::Embedded => {
            let n = w.get("template.vertices").map(|t| t.info.numel() / 3).unwrap_or(0);
            let square = TemplateChoice::Square.mesh();
            if n != square.positions.len() {
                bail!("the model's embedded template has {n} vertices; the trainer can continue only the sphere or its {}-vertex unit square", square.positions.len());
            }
            TemplateChoice::Square
        }
    };
    // The trainer feeds images the way its exports declare them; another preprocessing (the
    // authors' checkpoints normalise differently) would train on inputs inference never sees.
    let ours = crate::export::model_config(&arch, cfg.stages, cfg.tau, crate::export::ExportKind { input, template })?;
    if input == InputKind::Image && (cfg.background != ours.background || cfg.pixel_mean != ours.pixel_mean || cfg.pixel_std != ours.pixel_std) {
        bail!(
            "the model's preprocessing (background {:?}, mean {:?}, std {:?}) is not the trainer's ({:?}, {:?}, {:?})",
            cfg.background,
            cfg.pixel_mean,
            cfg.pixel_std,
            ours.background,
            ours.pixel_mean,
            ours.pixel_std
        );
    }
    Ok(Imported { arch, input, template, stages: cfg.stages, tau: cfg.tau })
}

/// The network of a model file, on `dev`; `seed` initialises what the file does not hold (heads
/// of stages it lacks, a PointNet's absence). Every tensor's shape is checked.
pub fn import(w: &Weights<'_>, seed: u64, dev: &Device) -> Result<(TmNet, Imported)> {
    import_fresh(w, None, &[], seed, dev)
}

/// [`import`] into the architecture `arch` (default: the file's), leaving the heads named in
/// `fresh` at their seeded initialisation. `arch` may differ from the file's only by the
/// estimators' input, and only by adding to it (`widens`): the estimators' first layer gets zero
/// weights on the new inputs, so the imported network computes the file's function and training
/// starts from there.
pub fn import_fresh(w: &Weights<'_>, arch: Option<&Arch>, fresh: &[String], seed: u64, dev: &Device) -> Result<(TmNet, Imported)> {
    let info = describe(w)?;
    let points = info.input == InputKind::Points;
    let target = arch.unwrap_or(&info.arch).clone();
    if (Arch { est_stretch: info.arch.est_stretch, est_fourier: info.arch.est_fourier, ..target.clone() }) != info.arch {
        bail!("the model file declares {:?}, the run {:?}", info.arch, target);
    }
    if !widens(info.arch.estimator_input(), target.estimator_input()) {
        bail!(
            "the model file's estimators take '{}', the run's '{}': a run may only add inputs after the file's (stretch before any Fourier octaves, more octaves)",
            info.arch.estimator_input().name(),
            target.estimator_input().name()
        );
    }
    let mut model = TmNet::with_pointnet(&target, seed, points, dev);
    let get = |name: &str, shape: &[usize]| -> Result<Vec<f32>> {
        Ok(w.f32(name, shape).map_err(|e| anyhow!("{e}")).with_context(|| format!("importing {name}"))?.into_owned())
    };
    if points {
        let pn = model.pointnet.as_mut().ok_or_else(|| anyhow!("a points model needs the PointNet"))?;
        for (k, l) in pn.layers.iter_mut().enumerate().map(|(k, l)| (format!("pointnet.conv{}", k + 1), l)).chain(std::iter::once((String::from("pointnet.fc"), &mut pn.fc))) {
            set_point_layer(l, &get, &k, dev)?;
        }
    } else {
        let enc = &mut model.encoder;
        let cd = enc.conv1.weight.val().dims();
        enc.conv1.weight = param(get("encoder.conv1.weight", &cd)?, cd, dev);
        enc.bn1 = identity_bn(get("encoder.conv1.bias", &[cd[0]])?, dev);
        for (li, layer) in enc.layers.iter_mut().enumerate() {
            for (bi, b) in layer.iter_mut().enumerate() {
                for (ci, (c, bn)) in [(&mut b.conv1, &mut b.bn1), (&mut b.conv2, &mut b.bn2)].into_iter().enumerate() {
                    let name = names::encoder_block_conv(li + 1, bi, ci + 1);
                    let d = c.weight.val().dims();
                    c.weight = param(get(&format!("{name}.weight"), &d)?, d, dev);
                    *bn = identity_bn(get(&format!("{name}.bias"), &[d[0]])?, dev);
                }
                if let (Some(c), Some(bn)) = (b.down.as_mut(), b.down_bn.as_mut()) {
                    let name = names::encoder_downsample(li + 1);
                    let d = c.weight.val().dims();
                    c.weight = param(get(&format!("{name}.weight"), &d)?, d, dev);
                    *bn = identity_bn(get(&format!("{name}.bias"), &[d[0]])?, dev);
                }
            }
        }
        let [fin, fout] = enc.fc_w.val().dims();
        let fw = get("encoder.fc.weight", &[fout, fin])?;
        enc.fc_w = param(transpose(&fw, fout, fin), [fin, fout], dev);
        enc.fc_b = param(get("encoder.fc.bias", &[fout])?, [fout], dev);
    }
    let used = match info.stages {
        1 => 2,
        2 => 4,
        _ => 5,
    };
    for (hi, h) in model.heads.iter_mut().enumerate().take(used) {
        if fresh.iter().any(|f| f == names::HEADS[hi]) {
            if crate::model::HEAD_IDS[hi] == crate::model::HeadId::Refine {
                // A fresh refinement on a trained model starts as the identity (output layer 0:
                // tanh(0) moves no vertex), so its first steps do not make the file's meshes worse;
                // the hidden layers keep their seeded values, so the output layer's gradient is not 0.
                let [hl, k] = h.wo.val().dims();
                h.wo = param(vec![0.0; hl * k], [hl, k], dev);
                h.bo = param(vec![0.0; k], [k], dev);
            }
            continue;
        }
        set_head(h, names::HEADS[hi], info.arch.point_dim(crate::model::HEAD_IDS[hi]), &get, dev)?;
    }
    let info = Imported { arch: target, ..info };
    Ok((model, info))
}

/// Whether `to`'s estimator rows start with `from`'s (`topology::features` layout: xyz, stretch,
/// octave 0, 1, ...), so that zero weights on the rest keep `from`'s function.
pub fn widens(from: tmnet_lite::config::EstimatorInput, to: tmnet_lite::config::EstimatorInput) -> bool {
    let stretch_ok = from.stretch == to.stretch || (!from.stretch && from.fourier == 0);
    stretch_ok && to.fourier >= from.fourier
}

fn param<const D: usize>(v: Vec<f32>, shape: [usize; D], dev: &Device) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::from_data(TensorData::new(v, shape), dev))
}

/// `[rows, cols]` row-major -> `[cols, rows]`.
fn transpose(v: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut o = vec![0f32; v.len()];
    for r in 0..rows {
        for c in 0..cols {
            o[c * rows + r] = v[r * cols + c];
        }
    }
    o
}

/// A batch norm that is `x + shift` in eval mode (see the module docs).
fn identity_bn(shift: Vec<f32>, dev: &Device) -> BatchNorm {
    let n = shift.len();
    let mut bn = BatchNormConfig::new(n).with_epsilon(1e-5).with_momentum(0.1).init(dev);
    bn.beta = param(shift, [n], dev);
    let var = 1.0 - bn.epsilon as f32;
    bn.running_var = RunningState::new(Tensor::from_data(TensorData::new(vec![var; n], [n]), dev));
    bn
}

type Get<'a> = dyn Fn(&str, &[usize]) -> Result<Vec<f32>> + 'a;

/// A head from `<head>.l<i>.{weight,bias}` (`[out, in]`, layer 1 on `[row; latent]` with `p_file`
/// per-point values, `topology::features`). A head wider than the file's gets zero rows for the
/// extra inputs.
fn set_head(h: &mut Head, head: &str, p_file: usize, get: &Get<'_>, dev: &Device) -> Result<()> {
    let [p, h1] = h.w1x.val().dims();
    let [latent, _] = h.w1z.val().dims();
    let l1 = get(&names::head_weight(head, 1), &[h1, p_file + latent])?;
    let t = transpose(&l1, h1, p_file + latent); // [p_file + latent, h1]: per-point rows first
    if p < p_file {
        bail!("{head}: the file's first layer takes {p_file} per-point inputs, the run's {p}");
    }
    let mut wx = t[..p_file * h1].to_vec();
    wx.resize(p * h1, 0.0);
    h.w1x = param(wx, [p, h1], dev);
    h.w1z = param(t[p_file * h1..].to_vec(), [latent, h1], dev);
    h.b1 = param(vec![0.0; h1], [h1], dev);
    h.bn1 = identity_bn(get(&names::head_bias(head, 1), &[h1])?, dev);
    for (k, l) in h.hidden.iter_mut().enumerate() {
        let [i, o] = l.w.val().dims();
        let lw = get(&names::head_weight(head, k + 2), &[o, i])?;
        l.w = param(transpose(&lw, o, i), [i, o], dev);
        l.b = param(vec![0.0; o], [o], dev);
        l.bn = identity_bn(get(&names::head_bias(head, k + 2), &[o])?, dev);
    }
    let last = h.hidden.len() + 2;
    let [i, o] = h.wo.val().dims();
    let lw = get(&names::head_weight(head, last), &[o, i])?;
    h.wo = param(transpose(&lw, o, i), [i, o], dev);
    h.bo = param(get(&names::head_bias(head, last), &[o])?, [o], dev);
    Ok(())
}

fn set_point_layer(l: &mut PointLayer, get: &Get<'_>, name: &str, dev: &Device) -> Result<()> {
    let [i, o] = l.w.val().dims();
    let lw = get(&format!("{name}.weight"), &[o, i])?;
    l.w = param(transpose(&lw, o, i), [i, o], dev);
    l.b = param(vec![0.0; o], [o], dev);
    l.bn = identity_bn(get(&format!("{name}.bias"), &[o])?, dev);
    Ok(())
}
