//! `tmnet-lite inspect [MODEL]`: header, configuration, metadata, tensors, checksum.

use std::collections::BTreeMap;

use serde::Serialize;
use serde_json::{json, Value};
use tmnet_lite::format::{checksum64, MetaValue, HEADER_LEN};
use tmnet_lite::ModelConfig;

use crate::args::InspectArgs;
use crate::exit::{CliResult, Code};
use crate::model;

#[derive(Debug, Serialize)]
struct TensorJson {
    name: String,
    dtype: &'static str,
    shape: Vec<usize>,
    offset: usize,
    bytes: usize,
}

fn meta_json(v: &MetaValue) -> Value {
    match v {
        MetaValue::U32(x) => json!(x),
        MetaValue::F32(x) => json!(x),
        MetaValue::Str(s) => json!(s),
        MetaValue::U32s(a) => json!(a),
        MetaValue::F32s(a) => json!(a),
    }
}

fn config_json(c: &ModelConfig) -> Value {
    json!({
        "encoder": format!("{:?}", c.encoder).to_lowercase(),
        "input_size": c.input_size,
        "latent": c.latent,
        "head_widths": c.head_widths,
        "stages": c.stages,
        "tau": c.tau,
        "num_samples": c.num_samples,
        "background": c.background,
        "pixel_mean": c.pixel_mean,
        "pixel_std": c.pixel_std,
        "template": format!("{:?}", c.template).to_lowercase(),
        "estimator_input": c.estimator_input.name(),
        "name": c.name,
    })
}

pub fn run(a: &InspectArgs) -> CliResult<Code> {
    let (w, source) = model::load(a.model.as_deref())?;
    let bytes = w.as_bytes();
    let (major, minor) = w.version();
    let computed = checksum64(&bytes[HEADER_LEN.min(bytes.len())..]);
    let config = ModelConfig::from_metadata(w.metadata());
    let engine = tmnet_lite::Weights::from_bytes(bytes).and_then(|w2| tmnet_lite::Engine::new(w2, Default::default())).map(|_| ());
    let tensors: Vec<TensorJson> = w
        .tensors()
        .iter()
        .map(|t| TensorJson { name: t.name.clone(), dtype: t.dtype.name(), shape: t.shape.clone(), offset: t.offset, bytes: t.len })
        .collect();
    let params: usize = w.tensors().iter().map(|t| t.numel()).sum();
    let mut by_dtype: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for t in w.tensors() {
        let e = by_dtype.entry(t.dtype.name()).or_default();
        e.0 += 1;
        e.1 += t.numel();
    }
    if a.json {
        let meta: serde_json::Map<String, Value> = w.metadata().entries().iter().map(|(k, v)| (k.clone(), meta_json(v))).collect();
        let obj = json!({
            "source": source,
            "bundled_model_in_binary": model::has_bundled(),
            "format": "TMNW",
            "version": format!("{major}.{minor}"),
            "file_bytes": bytes.len(),
            "checksum": format!("{:016x}", w.checksum()),
            "checksum_ok": computed == w.checksum(),
            "metadata": meta,
            "config": config.as_ref().map(config_json).unwrap_or(Value::Null),
            "config_error": config.as_ref().err().map(|e| e.to_string()),
            "loadable": engine.is_ok(),
            "load_error": engine.as_ref().err().map(|e| e.to_string()),
            "tensor_count": tensors.len(),
            "parameters": params,
            "dtypes": by_dtype.iter().map(|(k, v)| (k.to_string(), json!({"tensors": v.0, "parameters": v.1}))).collect::<serde_json::Map<_, _>>(),
            "tensors": tensors,
        });
        outln!("{obj}");
    } else {
        outln!("model:     {}", source.describe());
        outln!("format:    TMNW v{major}.{minor}, {} bytes", bytes.len());
        outln!(
            "checksum:  {:016x} ({})",
            w.checksum(),
            if computed == w.checksum() { "verified" } else { "MISMATCH" }
        );
        match &config {
            Ok(c) => {
                outln!("config:    {} ({:?} encoder, input {}x{}, latent {}, heads {:?}, {} stage(s))", c.name, c.encoder, c.input_size, c.input_size, c.latent, c.head_widths, c.stages);
                outln!(
                    "           tau {:?}, {} samples, background {:?}, template {:?}, estimator input {}",
                    c.tau,
                    c.num_samples,
                    c.background,
                    c.template,
                    c.estimator_input.name()
                );
            }
            Err(e) => outln!("config:    INVALID: {e}"),
        }
        match &engine {
            Ok(()) => outln!("loadable:  yes"),
            Err(e) => outln!("loadable:  NO: {e}"),
        }
        outln!("metadata:");
        for (k, v) in w.metadata().entries() {
            let s = meta_json(v).to_string();
            let s = if s.len() > 100 { format!("{}...", &s[..97]) } else { s };
            outln!("  {k:<14} {s}");
        }
        let dt: Vec<String> = by_dtype.iter().map(|(k, v)| format!("{k}: {} tensors / {} values", v.0, v.1)).collect();
        outln!("tensors:   {} ({} parameters; {})", tensors.len(), params, dt.join(", "));
        if a.tensors {
            for t in &tensors {
                outln!("  {:<40} {:<5} {:<20} @{:<10} {} B", t.name, t.dtype, format!("{:?}", t.shape), t.offset, t.bytes);
            }
        } else {
            outln!("           (--tensors lists them)");
        }
    }
    Ok(if computed == w.checksum() && engine.is_ok() { Code::Ok } else { Code::Model })
}
