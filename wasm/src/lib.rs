//! # tmnet-lite-wasm
//!
//! JavaScript bindings of the [`tmnet_lite`] engine, for `wasm32-unknown-unknown` through
//! wasm-bindgen (`--target web`). This crate holds **no math**: every function converts JS values
//! to core types, calls the core, and converts the result (or the core's [`tmnet_lite::Error`])
//! back. Images are framed by the core's [`tmnet_lite::framing`] before they are reconstructed
//! (the silhouette from a mask, the alpha channel or the border; crop, centre, composite), exactly
//! as the CLI and the C API frame them, so one photo gives one mesh in every front end. Bad input
//! never traps: it raises a JavaScript `Error` whose `name` is `"TmnetError"`, whose `message` is
//! the core's message and whose `kind` is the core's
//! [`ErrorKind::as_str`](tmnet_lite::ErrorKind::as_str) (`"format"`, `"invalid-image"`, ...;
//! `"out-of-memory"` when wasm memory cannot grow for a buffer of the core).
//!
//! ```js
//! import init, { Reconstructor, isSimdBuild } from "./pkg/simd/tmnet_lite_wasm.js";
//! await init();
//! const rec = new Reconstructor(new Uint8Array(await (await fetch(modelUrl)).arrayBuffer()));
//! const mesh = rec.reconstruct(imageData.data, imageData.width, imageData.height, { seed: 7 });
//! mesh.positions();  // Float32Array, xyz per vertex of the final (compacted) mesh
//! mesh.indices();    // Uint32Array, three per triangle
//! mesh.toObj();      // Uint8Array, OBJ text
//! mesh.framing();    // { maskSource: "alpha", crop, bbox, warnings: [...] }
//! ```
//!
//! Three builds are shipped (see `docs/wasm.md`): `relaxed` (`-C
//! target-feature=+simd128,+relaxed-simd`: the core's simd128 kernels with `f32x4.relaxed_madd` as
//! their multiply-add), `simd` (`+simd128`) and `baseline` (neither: the generic kernels); the page
//! picks the first one the engine validates (`WebAssembly.validate` on tiny probe modules).
//! [`build_flavour`] and [`is_simd_build`] say which one is running.
#![deny(missing_docs)]

use js_sys::{Array, Float32Array, Object, Reflect, Uint32Array, Uint8Array, Uint8ClampedArray};
use wasm_bindgen::prelude::*;

use tmnet_lite::config::{EncoderKind, ModelConfig, TemplateKind};
use tmnet_lite::framing::{self, Framed, FramingOptions, MaskView};
use tmnet_lite::segment::{self, Prompt, Rect, SegmentOptions};
use tmnet_lite::topology::boundary;
use tmnet_lite::{
    Engine, EngineOptions, Error, ErrorKind, ImageView, Isa, ReconstructOptions, Reconstruction,
    Weights,
};

#[wasm_bindgen]
extern "C" {
    /// `performance.now()` of the global scope (window, worker or Node).
    #[wasm_bindgen(js_namespace = performance, js_name = now)]
    fn performance_now() -> f64;
}

/// The engine's clock: `std::time::Instant` panics on wasm32-unknown-unknown.
fn clock() -> f64 {
    performance_now()
}

/// Install the panic hook (feature `panic-hook`) when the module is instantiated.
#[cfg(feature = "panic-hook")]
#[wasm_bindgen(start)]
pub fn start() {
    console_error_panic_hook::set_once();
}

/// A core error as a JS `Error` (`name` "TmnetError", `message`, `kind`).
fn js_error(e: Error) -> JsValue {
    let err = js_sys::Error::new(&e.to_string());
    err.set_name("TmnetError");
    // Reflect::set on a fresh Error object cannot fail.
    let _ = Reflect::set(
        &err,
        &JsValue::from_str("kind"),
        &JsValue::from_str(e.kind().as_str()),
    );
    err.into()
}

fn invalid(kind: ErrorKind, msg: String) -> JsValue {
    js_error(Error::new(kind, msg))
}

/// Crate version (the workspace version shared with the core).
#[wasm_bindgen]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}

/// True when this module was compiled with `+simd128` (the core's simd128 kernels are in it).
#[wasm_bindgen(js_name = isSimdBuild)]
pub fn is_simd_build() -> bool {
    cfg!(target_feature = "simd128")
}

/// True when this module was compiled with `+relaxed-simd` too (the kernels' multiply-add is
/// `f32x4.relaxed_madd`, fused where the CPU has FMA).
#[wasm_bindgen(js_name = isRelaxedSimdBuild)]
pub fn is_relaxed_simd_build() -> bool {
    cfg!(all(
        target_feature = "simd128",
        target_feature = "relaxed-simd"
    ))
}

/// Which of the shipped builds this is: `"relaxed"` (`+simd128,+relaxed-simd`), `"simd"`
/// (`+simd128`) or `"baseline"` (neither).
#[wasm_bindgen(js_name = buildFlavour)]
pub fn build_flavour() -> String {
    if is_relaxed_simd_build() {
        "relaxed"
    } else if is_simd_build() {
        "simd"
    } else {
        "baseline"
    }
    .to_string()
}

/// Names of the instruction sets this module can run (best first), e.g. `["simd128", "generic"]`.
#[wasm_bindgen(js_name = availableIsas)]
pub fn available_isas() -> Array {
    Isa::available()
        .into_iter()
        .map(|i| JsValue::from_str(i.name()))
        .collect()
}

/// Cut the object inside `box` (`[x, y, width, height]` in pixels) out of an RGBA8 image: the
/// core's `segment::grabcut`, the same cut as `reconstruct(..., { box, strokes })`, the CLI's
/// `--box` and the C API's `tmnet_segment_box`. Returns the mask, `width * height` bytes (255
/// object, 0 background, soft along edges; object from 128), to show the user the cut-out.
/// `strokes` (optional): one value per pixel, 0 none, 1 background, 2 object. Errors: a typed
/// error (`kind` `invalid-prompt` for the box or strokes, `invalid-image`, `limit-exceeded`).
#[wasm_bindgen(js_name = segmentBox)]
pub fn segment_box(
    rgba: &[u8],
    width: u32,
    height: u32,
    r#box: JsValue,
    strokes: JsValue,
) -> Result<Uint8Array, JsValue> {
    let rect = to_rect(&r#box, "box")?;
    let strokes = if strokes.is_undefined() || strokes.is_null() {
        None
    } else {
        Some(to_strokes(&strokes, "strokes")?)
    };
    let mut p = Prompt::new(rect);
    if let Some(s) = &strokes {
        p = p.with_strokes(s);
    }
    let image = ImageView::rgba(rgba, width as usize, height as usize);
    let seg = segment::grabcut(&image, &p, &SegmentOptions::default()).map_err(js_error)?;
    Ok(Uint8Array::from(seg.alpha.as_slice()))
}

// ---------------------------------------------------------------------------------------------
// Reading JS option objects (conversions only: type checks and range checks of integers).
// ---------------------------------------------------------------------------------------------

/// The own enumerable keys of `obj`, each of which must be in `known`.
fn check_keys(obj: &JsValue, known: &[&str], what: &str) -> Result<(), JsValue> {
    if obj.is_undefined() || obj.is_null() {
        return Ok(());
    }
    if !obj.is_object() || Array::is_array(obj) {
        return Err(invalid(
            ErrorKind::InvalidOptions,
            format!("{what} must be an object, undefined or null"),
        ));
    }
    for k in Object::keys(obj.unchecked_ref::<Object>()).iter() {
        let k = k.as_string().unwrap_or_default();
        if !known.contains(&k.as_str()) {
            return Err(invalid(
                ErrorKind::InvalidOptions,
                format!("unknown {what} key '{k}' (known: {})", known.join(", ")),
            ));
        }
    }
    Ok(())
}

/// `obj[key]`, or `None` when `obj` is not an object or the value is undefined or null.
fn field(obj: &JsValue, key: &str) -> Option<JsValue> {
    if !obj.is_object() {
        return None;
    }
    let v = Reflect::get(obj, &JsValue::from_str(key)).ok()?;
    if v.is_undefined() || v.is_null() {
        None
    } else {
        Some(v)
    }
}

/// A non-negative integer up to `max` from a JS number (or a BigInt when `bigint` is allowed).
fn to_uint(v: &JsValue, key: &str, max: u64) -> Result<u64, JsValue> {
    let bad = || {
        invalid(
            ErrorKind::InvalidOptions,
            format!("option '{key}' must be an integer in 0..={max}"),
        )
    };
    if v.is_bigint() {
        let b: js_sys::BigInt = v.clone().unchecked_into();
        let n = u64::try_from(b).map_err(|_| bad())?;
        return if n <= max { Ok(n) } else { Err(bad()) };
    }
    let f = v.as_f64().ok_or_else(bad)?;
    if !(f.is_finite()
        && f >= 0.0
        && f.fract() == 0.0
        && f <= max as f64
        && f <= 9_007_199_254_740_991.0)
    {
        return Err(bad());
    }
    Ok(f as u64)
}

fn to_bool(v: &JsValue, key: &str) -> Result<bool, JsValue> {
    v.as_bool().ok_or_else(|| {
        invalid(
            ErrorKind::InvalidOptions,
            format!("option '{key}' must be a boolean"),
        )
    })
}

fn to_f32(v: &JsValue, key: &str) -> Result<f32, JsValue> {
    v.as_f64().map(|f| f as f32).ok_or_else(|| {
        invalid(
            ErrorKind::InvalidOptions,
            format!("option '{key}' must be a number"),
        )
    })
}

const RECONSTRUCT_KEYS: [&str; 12] = [
    "seed",
    "stages",
    "prune",
    "tau",
    "numSamples",
    "minSamplesPerFace",
    "frame",
    "fill",
    "crop",
    "mask",
    "box",
    "strokes",
];

/// JS reconstruct options -> [`ReconstructOptions`]. Range checks of the values are the core's.
fn reconstruct_options(o: &JsValue) -> Result<ReconstructOptions, JsValue> {
    check_keys(o, &RECONSTRUCT_KEYS, "reconstruct option")?;
    let mut r = ReconstructOptions::default();
    if let Some(v) = field(o, "seed") {
        r.seed = to_uint(&v, "seed", u64::MAX)?;
    }
    if let Some(v) = field(o, "stages") {
        r.stages = Some(to_uint(&v, "stages", u32::MAX as u64)? as usize);
    }
    if let Some(v) = field(o, "prune") {
        r.prune = to_bool(&v, "prune")?;
    }
    if let Some(v) = field(o, "tau") {
        let a: Option<Array> = if Array::is_array(&v) {
            Some(v.unchecked_into())
        } else {
            None
        };
        match a {
            Some(a) if a.length() == 2 => {
                r.tau = Some([to_f32(&a.get(0), "tau")?, to_f32(&a.get(1), "tau")?])
            }
            _ => {
                return Err(invalid(
                    ErrorKind::InvalidOptions,
                    "option 'tau' must be an array of two numbers [stage1, stage2]".into(),
                ))
            }
        }
    }
    if let Some(v) = field(o, "numSamples") {
        r.num_samples = Some(to_uint(&v, "numSamples", u32::MAX as u64)? as usize);
    }
    if let Some(v) = field(o, "minSamplesPerFace") {
        r.min_samples_per_face = to_uint(&v, "minSamplesPerFace", u32::MAX as u64)? as usize;
    }
    Ok(r)
}

/// A caller's mask, copied into wasm memory.
enum Mask {
    U8(Vec<u8>),
    F32(Vec<f32>),
}

/// How the image is framed: the core's options, the mask or the box prompt, or no framing at all.
struct FramingRequest {
    frame: bool,
    opts: FramingOptions,
    mask: Option<Mask>,
    /// `box: [x, y, width, height]` and `strokes`.
    prompt: Option<(Rect, Option<Vec<u8>>)>,
}

/// `[x, y, width, height]` (four numbers) -> a [`Rect`]; its range checks are the core's.
fn to_rect(v: &JsValue, key: &str) -> Result<Rect, JsValue> {
    let bad = || {
        invalid(
            ErrorKind::InvalidPrompt,
            format!("'{key}' must be an array of four numbers [x, y, width, height]"),
        )
    };
    if !Array::is_array(v) {
        return Err(bad());
    }
    let a: Array = v.clone().unchecked_into();
    if a.length() != 4 {
        return Err(bad());
    }
    let n = |i: u32| a.get(i).as_f64().map(|f| f as f32).ok_or_else(bad);
    Ok(Rect::new(n(0)?, n(1)?, n(2)?, n(3)?))
}

/// Stroke values (`Uint8Array` or `Uint8ClampedArray`), copied into wasm memory.
fn to_strokes(v: &JsValue, key: &str) -> Result<Vec<u8>, JsValue> {
    if let Some(a) = v.dyn_ref::<Uint8Array>() {
        Ok(a.to_vec())
    } else if let Some(a) = v.dyn_ref::<Uint8ClampedArray>() {
        Ok(a.to_vec())
    } else {
        Err(invalid(
            ErrorKind::InvalidPrompt,
            format!("'{key}' must be a Uint8Array or Uint8ClampedArray (one value per pixel: 0 none, 1 background, 2 object)"),
        ))
    }
}

/// JS framing options (`frame`, `fill`, `crop`, `mask` of the reconstruct options) ->
/// [`FramingOptions`] for this model (the CLI's defaults: fill 0.7, crop on). Range checks are the
/// core's.
fn framing_request(o: &JsValue, cfg: &ModelConfig) -> Result<FramingRequest, JsValue> {
    let mut r = FramingRequest {
        frame: true,
        opts: FramingOptions::for_model(cfg),
        mask: None,
        prompt: None,
    };
    if let Some(v) = field(o, "frame") {
        r.frame = to_bool(&v, "frame")?;
    }
    if let Some(v) = field(o, "fill") {
        r.opts.fill = to_f32(&v, "fill")?;
    }
    if let Some(v) = field(o, "crop") {
        r.opts.crop = to_bool(&v, "crop")?;
    }
    if let Some(v) = field(o, "mask") {
        r.mask = Some(if let Some(a) = v.dyn_ref::<Uint8Array>() {
            Mask::U8(a.to_vec())
        } else if let Some(a) = v.dyn_ref::<Uint8ClampedArray>() {
            Mask::U8(a.to_vec())
        } else if let Some(a) = v.dyn_ref::<Float32Array>() {
            Mask::F32(a.to_vec())
        } else {
            return Err(invalid(
                ErrorKind::InvalidOptions,
                "option 'mask' must be a Uint8Array, Uint8ClampedArray or Float32Array (one value per pixel)".into(),
            ));
        });
    }
    if let Some(v) = field(o, "box") {
        let strokes = field(o, "strokes")
            .map(|s| to_strokes(&s, "strokes"))
            .transpose()?;
        r.prompt = Some((to_rect(&v, "box")?, strokes));
    } else if field(o, "strokes").is_some() {
        return Err(invalid(
            ErrorKind::InvalidOptions,
            "option 'strokes' corrects a box prompt: give 'box' too".into(),
        ));
    }
    if r.mask.is_some() && r.prompt.is_some() {
        return Err(invalid(
            ErrorKind::InvalidOptions,
            "options 'mask' and 'box' are two silhouettes: give one".into(),
        ));
    }
    if !r.frame
        && (r.mask.is_some()
            || r.prompt.is_some()
            || field(o, "fill").is_some()
            || field(o, "crop").is_some())
    {
        return Err(invalid(
            ErrorKind::InvalidOptions,
            "options 'mask', 'box', 'fill' and 'crop' need framing: drop 'frame: false'".into(),
        ));
    }
    Ok(r)
}

/// JS engine options (`{ isa: "generic" | "simd128" }`) -> [`EngineOptions`].
fn engine_options(o: &JsValue) -> Result<EngineOptions, JsValue> {
    check_keys(o, &["isa"], "engine option")?;
    let mut e = EngineOptions {
        isa: None,
        threads: 1,
        clock: Some(clock),
        ..Default::default()
    };
    if let Some(v) = field(o, "isa") {
        let name = v.as_string().ok_or_else(|| {
            invalid(
                ErrorKind::InvalidOptions,
                "option 'isa' must be a string".into(),
            )
        })?;
        let isa = Isa::from_name(&name).ok_or_else(|| {
            invalid(
                ErrorKind::InvalidOptions,
                format!("unknown instruction set '{name}' (generic, avx2, avx512, neon, simd128)"),
            )
        })?;
        e.isa = Some(isa);
    }
    Ok(e)
}

fn set(obj: &Object, key: &str, v: impl Into<JsValue>) {
    // Setting a data property on a plain object cannot fail.
    let _ = Reflect::set(obj, &JsValue::from_str(key), &v.into());
}

// ---------------------------------------------------------------------------------------------
// Reconstructor
// ---------------------------------------------------------------------------------------------

/// A loaded model: parse the weights once, then reconstruct any number of images.
#[wasm_bindgen]
#[derive(Debug)]
pub struct Reconstructor {
    engine: Engine<'static>,
}

#[wasm_bindgen]
impl Reconstructor {
    /// Parse a `.tmw` weights file (the bytes are moved into wasm memory and borrowed from there).
    #[wasm_bindgen(constructor)]
    pub fn new(weights: Vec<u8>) -> Result<Reconstructor, JsValue> {
        Self::with_options(weights, JsValue::UNDEFINED)
    }

    /// As the constructor, with engine options `{ isa }` (force `"generic"` to compare kernels).
    #[wasm_bindgen(js_name = withOptions)]
    pub fn with_options(weights: Vec<u8>, options: JsValue) -> Result<Reconstructor, JsValue> {
        let opts = engine_options(&options)?;
        let w = Weights::from_vec(weights).map_err(js_error)?;
        let engine = Engine::new(w, opts).map_err(js_error)?;
        Ok(Reconstructor { engine })
    }

    /// The instruction set the kernels run on (`"simd128"` or `"generic"`).
    #[wasm_bindgen(getter)]
    pub fn isa(&self) -> String {
        self.engine.isa().name().to_string()
    }

    /// The architecture the weights declare, as a plain object.
    pub fn config(&self) -> Object {
        let c = self.engine.config();
        let o = Object::new();
        set(&o, "name", c.name.as_str());
        set(
            &o,
            "encoder",
            match c.encoder {
                EncoderKind::ResNet18 => "resnet18",
                EncoderKind::PointNet => "pointnet",
            },
        );
        set(&o, "inputSize", c.input_size as u32);
        set(&o, "latent", c.latent as u32);
        set(&o, "encoderWidth", c.encoder_width as u32);
        set(
            &o,
            "headWidths",
            c.head_widths
                .iter()
                .map(|&w| JsValue::from(w as u32))
                .collect::<Array>(),
        );
        set(&o, "stages", c.stages as u32);
        set(&o, "estimatorInput", c.estimator_input.name());
        set(
            &o,
            "tau",
            c.tau.iter().map(|&t| JsValue::from(t)).collect::<Array>(),
        );
        set(&o, "numSamples", c.num_samples as u32);
        set(
            &o,
            "template",
            match c.template {
                TemplateKind::Sphere2562 => "sphere2562",
                TemplateKind::Embedded => "embedded",
            },
        );
        let (v, f) = self.engine.template();
        set(&o, "templateVertices", v.len() as u32);
        set(&o, "templateFaces", f.len() as u32);
        let (major, minor) = self.engine.weights().version();
        set(&o, "formatVersion", format!("{major}.{minor}"));
        o
    }

    /// The template's triangles (three indices each), matching `MeshResult.templatePositions()`.
    #[wasm_bindgen(js_name = templateIndices)]
    pub fn template_indices(&self) -> Uint32Array {
        Uint32Array::from(self.engine.template().1.as_flattened())
    }

    /// Reconstruct a mesh from `width x height` straight-alpha RGBA8 pixels (`ImageData.data`).
    ///
    /// The image is framed first by the core (`tmnet_lite::framing`, as the CLI and the C API do):
    /// the silhouette from `mask`, else from the alpha channel when a pixel is not opaque, else
    /// estimated from the border colour (a warning in `MeshResult.framing()`); the object is
    /// cropped and centred to cover `fill` of the frame and composited onto the model's background.
    ///
    /// `options`: `{ seed, stages, prune, tau: [t1, t2], numSamples, minSamplesPerFace }` for the
    /// reconstruction and `{ fill (default 0.7), crop (default true), mask, box, strokes, frame
    /// (default true) }` for the framing, all optional. `mask`: one value per pixel, row-major
    /// (`Uint8Array` or `Uint8ClampedArray`, 255 = object; or `Float32Array`, 1 = object). `box:
    /// [x, y, width, height]` (pixels) instead of a mask: the object is cut out inside it (as
    /// `segmentBox`), with `strokes` (one value per pixel: 0 none, 1 background, 2 object). `frame: false` hands the
    /// image to the engine as it is (resized to the model's input).
    pub fn reconstruct(
        &self,
        rgba: &[u8],
        width: u32,
        height: u32,
        options: JsValue,
    ) -> Result<MeshResult, JsValue> {
        self.run(
            &ImageView::rgba(rgba, width as usize, height as usize),
            &options,
        )
    }

    /// As [`Reconstructor::reconstruct`] for packed RGB8 pixels (no alpha: the silhouette comes
    /// from `mask` or the border estimate).
    #[wasm_bindgen(js_name = reconstructRgb)]
    pub fn reconstruct_rgb(
        &self,
        rgb: &[u8],
        width: u32,
        height: u32,
        options: JsValue,
    ) -> Result<MeshResult, JsValue> {
        self.run(
            &ImageView::rgb(rgb, width as usize, height as usize),
            &options,
        )
    }
}

impl Reconstructor {
    fn run(&self, image: &ImageView<'_>, options: &JsValue) -> Result<MeshResult, JsValue> {
        let opts = reconstruct_options(options)?;
        let req = framing_request(options, self.engine.config())?;
        let (rec, framed) = if req.frame {
            let mask = match &req.mask {
                Some(Mask::U8(m)) => Some(MaskView::U8(m)),
                Some(Mask::F32(m)) => Some(MaskView::F32(m)),
                None => None,
            };
            let mut f = match &req.prompt {
                Some((rect, strokes)) => {
                    let mut p = Prompt::new(*rect);
                    if let Some(s) = strokes {
                        p = p.with_strokes(s);
                    }
                    framing::frame_prompt(image, &p, &SegmentOptions::default(), &req.opts)
                        .map_err(js_error)?
                        .0
                }
                None => framing::frame(image, mask, &req.opts).map_err(js_error)?,
            };
            let rec = self
                .engine
                .reconstruct(&f.view(), &opts)
                .map_err(js_error)?;
            // The pixels are not kept: only how they were framed.
            f.rgb = Vec::new();
            (rec, Some(f))
        } else {
            (
                self.engine.reconstruct(image, &opts).map_err(js_error)?,
                None,
            )
        };
        Ok(MeshResult {
            rec,
            framed,
            template_faces: self.engine.template().1.to_vec(),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// MeshResult
// ---------------------------------------------------------------------------------------------

/// One reconstruction. Array getters copy out of wasm memory, so the arrays stay valid (and can be
/// transferred to another thread) after `free()`.
#[wasm_bindgen]
#[derive(Debug)]
pub struct MeshResult {
    rec: Reconstruction,
    /// How the image was framed (without its pixels); `None` with `frame: false`.
    framed: Option<Framed>,
    template_faces: Vec<[u32; 3]>,
}

#[wasm_bindgen]
impl MeshResult {
    /// Vertices of the final mesh (unreferenced vertices dropped).
    #[wasm_bindgen(getter, js_name = vertexCount)]
    pub fn vertex_count(&self) -> u32 {
        self.rec.mesh.vertex_count() as u32
    }

    /// Triangles of the final mesh.
    #[wasm_bindgen(getter, js_name = faceCount)]
    pub fn face_count(&self) -> u32 {
        self.rec.mesh.face_count() as u32
    }

    /// Final mesh positions, `x y z` per vertex.
    pub fn positions(&self) -> Float32Array {
        Float32Array::from(self.rec.mesh.positions.as_flattened())
    }

    /// Final mesh triangles, three 0-based vertex indices each.
    pub fn indices(&self) -> Uint32Array {
        Uint32Array::from(self.rec.mesh.faces.as_flattened())
    }

    /// Final positions of every template vertex (before compaction), for viewers that draw the
    /// pruned faces too (with `Reconstructor.templateIndices()` and [`MeshResult::face_stage`]).
    #[wasm_bindgen(js_name = templatePositions)]
    pub fn template_positions(&self) -> Float32Array {
        Float32Array::from(self.rec.template_positions.as_flattened())
    }

    /// The template's triangles (same as `Reconstructor.templateIndices()`).
    #[wasm_bindgen(js_name = templateIndices)]
    pub fn template_indices(&self) -> Uint32Array {
        Uint32Array::from(self.template_faces.as_flattened())
    }

    /// Per template face: 0 kept, 1 pruned at stage 1, 2 pruned at stage 2.
    #[wasm_bindgen(js_name = faceStage)]
    pub fn face_stage(&self) -> Uint8Array {
        Uint8Array::from(self.rec.face_stage.as_slice())
    }

    /// Per template face predicted error (max e^2 over its samples) at stage 1 or 2 (empty when
    /// that stage did not run).
    #[wasm_bindgen(js_name = faceErrors)]
    pub fn face_errors(&self, stage: u32) -> Result<Float32Array, JsValue> {
        match stage {
            1 | 2 => Ok(Float32Array::from(
                self.rec.face_errors[stage as usize - 1].as_slice(),
            )),
            _ => Err(invalid(
                ErrorKind::InvalidOptions,
                format!("stage must be 1 or 2, got {stage}"),
            )),
        }
    }

    /// Template vertex ids on the open boundary of the kept faces (the core's
    /// `topology::boundary_vertices`), ascending.
    #[wasm_bindgen(js_name = boundaryVertices)]
    pub fn boundary_vertices(&self) -> Uint32Array {
        let alive: Vec<bool> = self.rec.face_stage.iter().map(|&s| s == 0).collect();
        Uint32Array::from(boundary::boundary_vertices(&self.template_faces, &alive).as_slice())
    }

    /// Milliseconds per step: `{ encoderMs, deform1Ms, sample1Ms, estimate1Ms, prune1Ms, deform2Ms,
    /// sample2Ms, estimate2Ms, prune2Ms, refineMs, totalMs }` (measured with `performance.now`).
    pub fn timings(&self) -> Object {
        let t = &self.rec.timings;
        let o = Object::new();
        for (k, v) in [
            ("encoderMs", t.encoder_ms),
            ("deform1Ms", t.deform1_ms),
            ("sample1Ms", t.sample1_ms),
            ("estimate1Ms", t.estimate1_ms),
            ("prune1Ms", t.prune1_ms),
            ("deform2Ms", t.deform2_ms),
            ("sample2Ms", t.sample2_ms),
            ("estimate2Ms", t.estimate2_ms),
            ("prune2Ms", t.prune2_ms),
            ("refineMs", t.refine_ms),
            ("totalMs", t.total_ms),
        ] {
            set(&o, k, v);
        }
        o
    }

    /// Counts: `{ stages, pruned1, pruned2, refinedVertices, vertices, faces }`.
    pub fn stats(&self) -> Object {
        let s = &self.rec.stats;
        let o = Object::new();
        set(&o, "stages", s.stages as u32);
        set(&o, "pruned1", s.pruned1 as u32);
        set(&o, "pruned2", s.pruned2 as u32);
        set(&o, "refinedVertices", s.refined_vertices as u32);
        set(&o, "vertices", self.rec.mesh.vertex_count() as u32);
        set(&o, "faces", self.rec.mesh.face_count() as u32);
        o
    }

    /// How the image was framed, or `null` (`frame: false`): `{ maskSource: "given" | "alpha" |
    /// "box" | "border-estimate" | "none", maskArea (object pixels of the source), crop: [x, y, side], bbox: [x0, y0, x1, y1] | null, sourceWidth,
    /// sourceHeight, size, warnings: [{ kind, message }] }` (source pixels; the core's names).
    pub fn framing(&self) -> JsValue {
        let Some(f) = &self.framed else {
            return JsValue::NULL;
        };
        let o = Object::new();
        set(&o, "maskSource", f.mask_source.as_str());
        set(&o, "maskArea", f.mask_area as f64);
        set(
            &o,
            "crop",
            f.crop.iter().map(|&v| JsValue::from(v)).collect::<Array>(),
        );
        match f.bbox {
            Some(b) => set(
                &o,
                "bbox",
                b.iter().map(|&v| JsValue::from(v)).collect::<Array>(),
            ),
            None => set(&o, "bbox", JsValue::NULL),
        }
        set(&o, "sourceWidth", f.source_size[0]);
        set(&o, "sourceHeight", f.source_size[1]);
        set(&o, "size", f.size);
        let warnings = Array::new();
        for w in &f.warnings {
            let wo = Object::new();
            set(&wo, "kind", w.as_str());
            set(&wo, "message", w.to_string());
            warnings.push(&wo);
        }
        set(&o, "warnings", warnings);
        o.into()
    }

    /// The instruction set that ran.
    #[wasm_bindgen(getter)]
    pub fn isa(&self) -> String {
        self.rec.isa.name().to_string()
    }

    /// The final mesh as Wavefront OBJ text (the core's writer). Throws a `TmnetError` with kind
    /// `out-of-memory` when the text's buffer cannot be allocated.
    #[wasm_bindgen(js_name = toObj)]
    pub fn to_obj(&self) -> Result<Vec<u8>, JsValue> {
        tmnet_lite::mesh::obj::try_write(&self.rec.mesh).map_err(js_error)
    }

    /// The final mesh as binary little-endian PLY (the core's writer); throws like `toObj`.
    #[wasm_bindgen(js_name = toPly)]
    pub fn to_ply(&self) -> Result<Vec<u8>, JsValue> {
        tmnet_lite::mesh::ply::try_write_binary(&self.rec.mesh).map_err(js_error)
    }

    /// The final mesh as ASCII PLY (the core's writer); throws like `toObj`.
    #[wasm_bindgen(js_name = toPlyAscii)]
    pub fn to_ply_ascii(&self) -> Result<Vec<u8>, JsValue> {
        tmnet_lite::mesh::ply::try_write_ascii(&self.rec.mesh).map_err(js_error)
    }
}

impl MeshResult {
    /// The core's result (for Rust callers and tests).
    pub fn reconstruction(&self) -> &Reconstruction {
        &self.rec
    }

    /// How the image was framed (its `rgb` is empty: the pixels are not kept); `None` with
    /// `frame: false`.
    pub fn framed(&self) -> Option<&Framed> {
        self.framed.as_ref()
    }
}
