//! `tmnet_engine`: load a model, then reconstruct meshes from images.

use std::ffi::CStr;
use std::os::raw::c_char;

use tmnet_lite::framing::{self, FramingOptions, MaskView};
use tmnet_lite::segment;
use tmnet_lite::{Engine, EngineOptions, ImageView, Isa, PixelFormat, ReconstructOptions, Weights};

use crate::ffi::{self, invalid, Failure, FfiResult};
use crate::handle::{self, Handle, Kind};
use crate::mesh::tmnet_mesh;
use crate::result::tmnet_result;

/// A loaded model, ready to reconstruct. Made by `tmnet_engine_new_from_memory` or
/// `tmnet_engine_new_from_path`, released by `tmnet_engine_free`.
///
/// An engine is immutable once made: any number of threads may call `tmnet_engine_reconstruct` on
/// one engine at the same time.
pub struct tmnet_engine {
    engine: Engine<'static>,
}

impl Handle for tmnet_engine {
    const KIND: Kind = Kind::Engine;
    const NAME: &'static str = "tmnet_engine";
}

/// Pixel layout of a `tmnet_image` (one of the `TMNET_PIXEL_FORMAT_*` values).
pub type tmnet_pixel_format = u32;
/// 4 bytes per pixel: red, green, blue, straight (not premultiplied) alpha.
pub const TMNET_PIXEL_FORMAT_RGBA8: tmnet_pixel_format = 0;
/// 3 bytes per pixel: red, green, blue (opaque).
pub const TMNET_PIXEL_FORMAT_RGB8: tmnet_pixel_format = 1;

/// `tau1` / `tau2` value meaning "the model's default threshold".
pub const TMNET_TAU_DEFAULT: f32 = -1.0;
/// The default seed of the surface-sampling stream (the engine's).
pub const TMNET_DEFAULT_SEED: u64 = 0x5EED7A4E70000001;

/// How an engine runs. Initialise with `tmnet_engine_options_default`, then change fields.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tmnet_engine_options {
    /// `sizeof(tmnet_engine_options)`, set by `tmnet_engine_options_default`; any other value is
    /// `TMNET_RESULT_INVALID_ARGUMENT` (catches an uninitialised struct and a header/library mismatch).
    pub struct_size: usize,
    /// Kernel worker threads; 0 (the default) uses every core, at most 16.
    pub threads: u32,
    /// Instruction set by name: "generic", "avx2", "avx512", "neon" (case-insensitive), or NULL /
    /// "" (the default) for the best this CPU has, which the environment variable `TMNET_ISA` can
    /// override. An unknown or unavailable name is `TMNET_RESULT_INVALID_OPTIONS`. Only read during
    /// the call that takes the options.
    pub isa: *const c_char,
}

/// Options of one reconstruction. Initialise with `tmnet_reconstruct_options_default`, then change
/// fields.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tmnet_reconstruct_options {
    /// `sizeof(tmnet_reconstruct_options)`, set by `tmnet_reconstruct_options_default`; any other
    /// value is `TMNET_RESULT_INVALID_ARGUMENT`.
    pub struct_size: usize,
    /// Stages to run, 1..=3; 0 (the default) runs every stage the model has.
    pub stages: u32,
    /// Non-zero (the default): prune faces at stages 1 and 2 and refine the boundary at stage 3.
    /// 0: deformation only (no pruning, no refinement).
    pub prune: u32,
    /// Stage-1 pruning threshold (a face goes if its largest predicted squared error is above
    /// `tau1 / 10`); `TMNET_TAU_DEFAULT` (the default) takes the model's (usually 0.1).
    pub tau1: f32,
    /// Stage-2 threshold; `TMNET_TAU_DEFAULT` takes the model's (usually 0.05).
    pub tau2: f32,
    /// Surface samples per error estimate, 1..=10000000; 0 (the default) takes the model's.
    pub num_samples: u32,
    /// Extra samples every live face gets before the area-weighted ones, 0..=1000 (default 0, the
    /// authors' scheme).
    pub min_samples_per_face: u32,
    /// Seed of the sampling stream (default `TMNET_DEFAULT_SEED`): one image, one model, one set of
    /// options and one seed give one mesh.
    pub seed: u64,
}

/// An input image: `height` rows of `width` pixels, row `y` starting at `data + y * stride`.
/// Only read during the call.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tmnet_image {
    /// Pixel bytes.
    pub data: *const u8,
    /// Length of `data` in bytes; must be at least `stride * (height - 1) + width * channels`.
    pub data_len: usize,
    /// Width in pixels (> 0).
    pub width: u32,
    /// Height in pixels (> 0).
    pub height: u32,
    /// Bytes from the start of one row to the next; 0 means tightly packed (`width * channels`).
    pub stride: usize,
    /// `TMNET_PIXEL_FORMAT_RGBA8` or `TMNET_PIXEL_FORMAT_RGB8`.
    pub format: tmnet_pixel_format,
}

/// How an image is framed before it is reconstructed (the same framing as the CLI and the wasm
/// bindings: one photo gives one mesh in every front end). Initialise with
/// `tmnet_framing_options_default`, then change fields.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tmnet_framing_options {
    /// `sizeof(tmnet_framing_options)`, set by `tmnet_framing_options_default`; any other value is
    /// `TMNET_RESULT_INVALID_ARGUMENT`.
    pub struct_size: usize,
    /// Non-zero (the default): frame the image. The silhouette comes from the mask given, else from
    /// the alpha channel when a pixel is not opaque, else from an estimate of the border colour; the
    /// object is cropped and centred so that its larger side covers `fill` of the frame and
    /// composited onto the model's background. 0: the image goes to the engine as it is (resized
    /// to the model's input); no mask may be given.
    pub frame: u32,
    /// Non-zero (the default): crop and centre on the object. 0: the whole image, padded to a square.
    pub crop: u32,
    /// The object's larger side as a fraction of the frame, above 0.05 and at most 1; 0 (the
    /// default) takes 0.7.
    pub fill: f32,
}

impl Default for tmnet_engine_options {
    fn default() -> Self {
        tmnet_engine_options {
            struct_size: std::mem::size_of::<Self>(),
            threads: 0,
            isa: std::ptr::null(),
        }
    }
}

impl Default for tmnet_reconstruct_options {
    fn default() -> Self {
        tmnet_reconstruct_options {
            struct_size: std::mem::size_of::<Self>(),
            stages: 0,
            prune: 1,
            tau1: TMNET_TAU_DEFAULT,
            tau2: TMNET_TAU_DEFAULT,
            num_samples: 0,
            min_samples_per_face: 0,
            seed: TMNET_DEFAULT_SEED,
        }
    }
}

/// Write `T::default()` to `*out_options`: the body of every `*_options_default` function.
///
/// # Safety
///
/// `out_options` must be NULL or valid for one write.
unsafe fn write_default<T: Default>(function: &str, out_options: *mut T) -> tmnet_result {
    ffi::guard(function, || {
        let out = ffi::out_ptr(out_options, "out_options")?;
        // Safety: checked non-NULL and aligned; the caller guarantees it is writable.
        unsafe { out.write(T::default()) };
        Ok(())
    })
}

/// Fill `*out_options` with the defaults (and its `struct_size`).
///
/// Thread safety: may be called from any thread.
///
/// # Safety
///
/// `out_options` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_options_default(out_options: *mut tmnet_engine_options) -> tmnet_result {
    // Safety: forwarded contract.
    unsafe { write_default("tmnet_engine_options_default", out_options) }
}

impl Default for tmnet_framing_options {
    fn default() -> Self {
        tmnet_framing_options {
            struct_size: std::mem::size_of::<Self>(),
            frame: 1,
            crop: 1,
            fill: 0.0,
        }
    }
}

/// Fill `*out_options` with the defaults (and its `struct_size`).
///
/// Thread safety: may be called from any thread.
///
/// # Safety
///
/// `out_options` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_reconstruct_options_default(out_options: *mut tmnet_reconstruct_options) -> tmnet_result {
    // Safety: forwarded contract.
    unsafe { write_default("tmnet_reconstruct_options_default", out_options) }
}

/// Fill `*out_options` with the defaults (and its `struct_size`): frame on, crop on, fill 0 (0.7).
///
/// Thread safety: may be called from any thread.
///
/// # Safety
///
/// `out_options` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_framing_options_default(out_options: *mut tmnet_framing_options) -> tmnet_result {
    // Safety: forwarded contract.
    unsafe { write_default("tmnet_framing_options_default", out_options) }
}

/// Read optional engine options (NULL = defaults).
///
/// # Safety
///
/// `p` must be NULL or point to a readable `tmnet_engine_options` whose `isa` is NULL or a
/// NUL-terminated string.
unsafe fn engine_options(p: *const tmnet_engine_options) -> FfiResult<EngineOptions> {
    if p.is_null() {
        return Ok(EngineOptions::default());
    }
    // Safety: forwarded contract.
    let o = unsafe { ffi::in_ref(p, "options")? };
    ffi::check_struct_size(o.struct_size, std::mem::size_of::<tmnet_engine_options>(), "tmnet_engine_options")?;
    let isa = if o.isa.is_null() {
        None
    } else {
        // Safety: not NULL; NUL-terminated by the caller's contract.
        let name = unsafe { CStr::from_ptr(o.isa) };
        let name = name.to_str().map_err(|_| invalid("options->isa is not valid UTF-8"))?;
        if name.trim().is_empty() {
            None
        } else {
            Some(Isa::from_name(name).ok_or_else(|| {
                Failure::new(
                    tmnet_result::InvalidOptions,
                    format!("unknown instruction set '{name}' (known: generic, avx2, avx512, neon, simd128)"),
                )
            })?)
        }
    };
    Ok(EngineOptions {
        isa,
        threads: o.threads as usize,
        clock: None,
        ..Default::default()
    })
}

fn publish_engine(engine: Engine<'static>, out: *mut *mut tmnet_engine) -> FfiResult {
    let h = handle::publish(tmnet_engine { engine });
    // Safety: `out` was checked non-NULL and aligned before any work; the caller guarantees it is
    // writable.
    unsafe { out.write(h) };
    Ok(())
}

/// Load a model from the `len` bytes of a weights file (`.tmw`) at `data` and write a new engine
/// to `*out_engine`. The bytes are copied: the caller may free them as soon as this returns.
/// Checks the file's format, checksum, architecture and every tensor's shape.
/// `options` may be NULL (defaults).
///
/// Errors: `NULL_ARGUMENT` (`data`, `out_engine`), `INVALID_ARGUMENT` (options not initialised),
/// `FORMAT`, `UNSUPPORTED_VERSION`, `CHECKSUM`, `MISSING_TENSOR`, `SHAPE_MISMATCH`, `CONFIG`,
/// `LIMIT_EXCEEDED` (the weights), `INVALID_OPTIONS` (threads, isa), `OUT_OF_MEMORY` (the copy
/// of the weights or a converted or packed tensor could not be allocated).
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `data` must be NULL or valid for reads of `len` bytes; `options` NULL or a valid options
/// struct; `out_engine` NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_new_from_memory(
    data: *const u8,
    len: usize,
    options: *const tmnet_engine_options,
    out_engine: *mut *mut tmnet_engine,
) -> tmnet_result {
    ffi::guard("tmnet_engine_new_from_memory", || {
        // Safety: `data` is NULL or valid for `len` bytes (the caller's contract).
        let bytes = unsafe { ffi::in_slice(data, len, "data")? };
        let out = ffi::out_ptr(out_engine, "out_engine")?;
        // Safety: `options` is NULL or a valid options struct (the caller's contract).
        let opts = unsafe { engine_options(options)? };
        // The copy the engine owns; an allocator that refuses it is OUT_OF_MEMORY, as in the engine.
        let mut copy = Vec::new();
        if copy.try_reserve_exact(bytes.len()).is_err() {
            let what = format!("out of memory: {} bytes for the copy of the weights", bytes.len());
            return Err(tmnet_lite::Error::new(tmnet_lite::ErrorKind::OutOfMemory, what).into());
        }
        copy.extend_from_slice(bytes);
        publish_engine(Engine::new(Weights::from_vec(copy)?, opts)?, out)
    })
}

/// Load a model from the weights file at `path` (NUL-terminated; any bytes on Unix, UTF-8 on
/// other systems) and write a new engine to `*out_engine`. `options` may be NULL (defaults).
///
/// Errors: as `tmnet_engine_new_from_memory`, plus `IO` when the file cannot be read.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `path` must be NULL or a NUL-terminated string; `options` NULL or a valid options struct;
/// `out_engine` NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_new_from_path(
    path: *const c_char,
    options: *const tmnet_engine_options,
    out_engine: *mut *mut tmnet_engine,
) -> tmnet_result {
    ffi::guard("tmnet_engine_new_from_path", || {
        // Safety: `path` is NULL or NUL-terminated (the caller's contract).
        let path = unsafe { ffi::in_path(path, "path")? };
        let out = ffi::out_ptr(out_engine, "out_engine")?;
        // Safety: `options` is NULL or a valid options struct (the caller's contract).
        let opts = unsafe { engine_options(options)? };
        let bytes = std::fs::read(path).map_err(|e| Failure::new(tmnet_result::Io, format!("cannot read '{}': {e}", path.display())))?;
        // Errors name the file: "model.tmw: missing-tensor error: tensor '...' is missing".
        let engine = Weights::from_vec(bytes)
            .and_then(|w| Engine::new(w, opts))
            .map_err(|e| e.context(path.display()))?;
        publish_engine(engine, out)
    })
}

/// Release an engine. NULL is a no-op (`TMNET_RESULT_OK`). A pointer that is not a live engine
/// (freed already, never returned by this library, a mesh) is `TMNET_RESULT_INVALID_HANDLE` and
/// is not touched. Meshes made by the engine stay valid.
///
/// Thread safety: may be called from any thread. A reconstruction running on another thread with
/// this engine finishes normally (the engine is released when it returns); calls made after this
/// one get `TMNET_RESULT_INVALID_HANDLE`.
///
/// # Safety
///
/// `engine` must be NULL or a pointer value (live or not) that this library returned.
/// Any other pointer value is also refused without being dereferenced.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_free(engine: *mut tmnet_engine) -> tmnet_result {
    ffi::guard("tmnet_engine_free", || handle::release(engine, "engine"))
}

/// The static NUL-terminated name of an instruction set.
pub(crate) fn isa_cname(isa: Isa) -> &'static CStr {
    match isa {
        Isa::Generic => c"generic",
        Isa::Avx2 => c"avx2",
        Isa::Avx512 => c"avx512",
        Isa::Neon => c"neon",
        Isa::Simd128 => c"simd128",
    }
}

/// Write the name of the instruction set the engine's kernels use ("generic", "avx2", "avx512",
/// "neon") to `*out_name`: a static string, never freed.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_name` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_isa_name(engine: *const tmnet_engine, out_name: *mut *const c_char) -> tmnet_result {
    ffi::guard("tmnet_engine_isa_name", || {
        let e = handle::acquire(engine, "engine")?;
        let out = ffi::out_ptr(out_name, "out_name")?;
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(isa_cname(e.engine.isa()).as_ptr()) };
        Ok(())
    })
}

/// Write the number of kernel worker threads the engine uses to `*out_threads`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_threads` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_threads(engine: *const tmnet_engine, out_threads: *mut usize) -> tmnet_result {
    ffi::guard("tmnet_engine_threads", || {
        let e = handle::acquire(engine, "engine")?;
        let out = ffi::out_ptr(out_threads, "out_threads")?;
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(e.engine.threads()) };
        Ok(())
    })
}

/// Write the number of stages the model was trained for (1..=3) to `*out_stages`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_stages` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_stages(engine: *const tmnet_engine, out_stages: *mut u32) -> tmnet_result {
    ffi::guard("tmnet_engine_stages", || {
        let e = handle::acquire(engine, "engine")?;
        let out = ffi::out_ptr(out_stages, "out_stages")?;
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(e.engine.config().stages as u32) };
        Ok(())
    })
}

/// Convert optional reconstruct options (NULL = defaults).
///
/// # Safety
///
/// `p` must be NULL or point to a readable `tmnet_reconstruct_options`.
unsafe fn reconstruct_options(p: *const tmnet_reconstruct_options, engine: &Engine<'_>) -> FfiResult<ReconstructOptions> {
    let o = if p.is_null() {
        tmnet_reconstruct_options::default()
    } else {
        // Safety: forwarded contract.
        *unsafe { ffi::in_ref(p, "options")? }
    };
    ffi::check_struct_size(
        o.struct_size,
        std::mem::size_of::<tmnet_reconstruct_options>(),
        "tmnet_reconstruct_options",
    )?;
    let model_tau = engine.config().tau;
    let pick = |v: f32, d: f32| if v == TMNET_TAU_DEFAULT { d } else { v };
    let tau = if o.tau1 == TMNET_TAU_DEFAULT && o.tau2 == TMNET_TAU_DEFAULT {
        None
    } else {
        Some([pick(o.tau1, model_tau[0]), pick(o.tau2, model_tau[1])])
    };
    Ok(ReconstructOptions {
        stages: if o.stages == 0 { None } else { Some(o.stages as usize) },
        prune: o.prune != 0,
        tau,
        num_samples: if o.num_samples == 0 { None } else { Some(o.num_samples as usize) },
        min_samples_per_face: o.min_samples_per_face as usize,
        seed: o.seed,
        keep_stages: false,
    })
}

/// Read optional framing options (NULL = defaults) for `engine`'s model; `None`: do not frame.
///
/// # Safety
///
/// `p` must be NULL or point to a readable `tmnet_framing_options`.
unsafe fn framing_options(p: *const tmnet_framing_options, engine: &Engine<'_>) -> FfiResult<Option<FramingOptions>> {
    let o = if p.is_null() {
        tmnet_framing_options::default()
    } else {
        // Safety: forwarded contract.
        *unsafe { ffi::in_ref(p, "framing")? }
    };
    ffi::check_struct_size(o.struct_size, std::mem::size_of::<tmnet_framing_options>(), "tmnet_framing_options")?;
    if o.frame == 0 {
        return Ok(None);
    }
    let mut f = FramingOptions::for_model(engine.config());
    f.crop = o.crop != 0;
    if o.fill != 0.0 {
        f.fill = o.fill;
    }
    Ok(Some(f))
}

/// Reconstruct a mesh from `image`, framed with the default framing (see
/// `tmnet_engine_reconstruct_framed`: the silhouette from the alpha channel when a pixel is not
/// opaque, else from the border colour; crop, centre, composite onto the model's background), and
/// write a new mesh handle to `*out_mesh` (release it with `tmnet_mesh_free`). `options` may be
/// NULL (defaults). The same as `tmnet_engine_reconstruct_framed(engine, image, NULL, 0, NULL,
/// options, out_mesh)`.
///
/// Errors: `NULL_ARGUMENT` (`image`, `image->data`, `out_mesh`), `INVALID_HANDLE`,
/// `INVALID_ARGUMENT` (options not initialised, unknown `image->format`), `INVALID_IMAGE`
/// (zero size, short buffer, stride smaller than a row), `INVALID_MASK` (a fully transparent
/// image), `LIMIT_EXCEEDED` (more than 2^26 pixels), `INVALID_OPTIONS` (stages, tau, num_samples,
/// min_samples_per_face out of range), `OUT_OF_MEMORY` (a buffer of the framing, the encoder or a
/// stage could not be allocated; the engine stays usable).
///
/// Thread safety: may be called from any number of threads at once on the same engine.
///
/// # Safety
///
/// `image` must be NULL or point to a readable `tmnet_image` whose `data` is NULL or valid for
/// reads of `data_len` bytes; `options` NULL or a valid options struct; `out_mesh` NULL or valid
/// for one write. None of them may be written by another thread during the call.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_reconstruct(
    engine: *const tmnet_engine,
    image: *const tmnet_image,
    options: *const tmnet_reconstruct_options,
    out_mesh: *mut *mut tmnet_mesh,
) -> tmnet_result {
    ffi::guard("tmnet_engine_reconstruct", || {
        // Safety: forwarded contract; no mask, default framing.
        unsafe { reconstruct(engine, image, std::ptr::null(), 0, std::ptr::null(), options, out_mesh) }
    })
}

/// Frame `image` and reconstruct a mesh from it; write a new mesh handle to `*out_mesh` (release
/// it with `tmnet_mesh_free`).
///
/// Framing (the core's, shared with the CLI and the wasm bindings): the object's silhouette is
/// `mask` when it is not NULL (`mask_len` = `width * height` bytes, one per pixel, row-major and
/// packed whatever the image's stride; 255 = object, 0 = background, values between blend; a pixel
/// belongs to the object's bounding box from 128), else the alpha channel when some pixel is not
/// opaque, else an estimate from the colour of the image border (`tmnet_mesh_mask_source` then
/// says `TMNET_MASK_SOURCE_BORDER_ESTIMATE`: unreliable on cluttered photos). The object is cropped
/// and centred so that its larger side covers `framing->fill` of the frame, composited onto the
/// model's background and resized to the model's input. `framing` may be NULL (defaults);
/// `framing->frame = 0` hands the image to the engine as it is (`mask` must then be NULL).
/// `options` may be NULL (defaults).
///
/// Errors: as `tmnet_engine_reconstruct`, plus `INVALID_MASK` (`mask_len` is not `width * height`,
/// no pixel of the mask is object) and `INVALID_OPTIONS` (`fill` out of range, a mask with
/// `frame = 0`).
///
/// Thread safety: may be called from any number of threads at once on the same engine.
///
/// # Safety
///
/// As `tmnet_engine_reconstruct`; `mask` must be NULL or valid for reads of `mask_len` bytes,
/// `framing` NULL or a valid framing options struct.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_reconstruct_framed(
    engine: *const tmnet_engine,
    image: *const tmnet_image,
    mask: *const u8,
    mask_len: usize,
    framing: *const tmnet_framing_options,
    options: *const tmnet_reconstruct_options,
    out_mesh: *mut *mut tmnet_mesh,
) -> tmnet_result {
    ffi::guard("tmnet_engine_reconstruct_framed", || {
        // Safety: forwarded contract.
        unsafe { reconstruct(engine, image, mask, mask_len, framing, options, out_mesh) }
    })
}

/// A box around the object, in pixels of the image: `x, y` is the top-left corner, `width` and
/// `height` its size; pixel `(i, j)` is inside when its centre `(i + 0.5, j + 0.5)` is. A box
/// reaching past the image is clipped to it.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct tmnet_box {
    /// Left edge.
    pub x: f32,
    /// Top edge.
    pub y: f32,
    /// Width (> 0).
    pub width: f32,
    /// Height (> 0).
    pub height: f32,
}

/// Stroke value of `tmnet_segment_box` and `tmnet_engine_reconstruct_box`: no stroke here.
pub const TMNET_STROKE_NONE: u8 = 0;
/// Stroke value: the user marked this pixel background.
pub const TMNET_STROKE_BACKGROUND: u8 = 1;
/// Stroke value: the user marked this pixel object.
pub const TMNET_STROKE_OBJECT: u8 = 2;

/// The core's prompt from C arguments.
///
/// # Safety
///
/// `strokes` is NULL or valid for reads of `strokes_len` bytes; `bx` NULL or a readable box.
unsafe fn prompt<'a>(bx: *const tmnet_box, strokes: *const u8, strokes_len: usize) -> FfiResult<segment::Prompt<'a>> {
    // Safety: the caller's contract.
    let b = unsafe { ffi::in_ref(bx, "rect")? };
    let mut p = segment::Prompt::new(segment::Rect::new(b.x, b.y, b.width, b.height));
    if !strokes.is_null() {
        // Safety: not NULL; valid for `strokes_len` bytes (the caller's contract).
        p = p.with_strokes(unsafe { ffi::in_slice(strokes, strokes_len, "strokes")? });
    }
    Ok(p)
}

/// Cut the object inside the box `rect` out of `image` (GrabCut, the same segmentation as the CLI's `--box`
/// and the browser demo) and write its mask to `out_mask`: `width * height` bytes, row-major and
/// packed whatever the image's stride, 255 object, 0 background, soft only along edges (object
/// from 128). `strokes` may be NULL; otherwise `strokes_len` = `width * height` bytes, one
/// `TMNET_STROKE_*` value per pixel, fixing the pixels the user marked. Nothing is written on
/// error.
///
/// Errors: `NULL_ARGUMENT` (`image`, `image->data`, `rect`, `out_mask`), `INVALID_ARGUMENT`
/// (unknown `image->format`), `INVALID_IMAGE`, `LIMIT_EXCEEDED` (more than 2^26 pixels),
/// `INVALID_PROMPT` (a box outside the image, of zero or negative size or with a non-finite
/// coordinate; strokes of the wrong length or with a value other than 0, 1, 2),
/// `BUFFER_TOO_SMALL` (`out_mask_len` < `width * height`), `OUT_OF_MEMORY` (a buffer of the cut
/// could not be allocated).
///
/// Thread safety: may be called from any number of threads at once.
///
/// # Safety
///
/// `image` NULL or a readable `tmnet_image` whose `data` is valid for `data_len` bytes; `rect` NULL
/// or readable; `strokes` NULL or valid for reads of `strokes_len` bytes; `out_mask` NULL or valid
/// for writes of `out_mask_len` bytes. None of them may be written by another thread during the
/// call.
#[no_mangle]
pub unsafe extern "C" fn tmnet_segment_box(
    image: *const tmnet_image,
    rect: *const tmnet_box,
    strokes: *const u8,
    strokes_len: usize,
    out_mask: *mut u8,
    out_mask_len: usize,
) -> tmnet_result {
    ffi::guard("tmnet_segment_box", || {
        // Safety: `image` is NULL or readable (the caller's contract).
        let img = unsafe { ffi::in_ref(image, "image")? };
        if out_mask.is_null() {
            return Err(ffi::null("out_mask"));
        }
        // Safety: `image->data` is NULL or valid for `data_len` bytes (the caller's contract).
        let view = unsafe { image_view(img)? };
        // Safety: forwarded contract.
        let p = unsafe { prompt(rect, strokes, strokes_len)? };
        let seg = segment::grabcut(&view, &p, &segment::SegmentOptions::default())?;
        if out_mask_len < seg.alpha.len() {
            return Err(Failure::new(
                tmnet_result::BufferTooSmall,
                format!("out_mask holds {out_mask_len} bytes, the {}x{} mask needs {}", seg.width, seg.height, seg.alpha.len()),
            ));
        }
        // Safety: `out_mask` is not NULL and valid for `out_mask_len` >= alpha.len() bytes (the
        // caller's contract); the source is our own vector, so the two cannot overlap.
        unsafe { std::ptr::copy_nonoverlapping(seg.alpha.as_ptr(), out_mask, seg.alpha.len()) };
        Ok(())
    })
}

/// Cut the object inside the box `rect` out of `image` (as `tmnet_segment_box`, with the optional
/// `strokes`), frame it (as `tmnet_engine_reconstruct_framed` with that mask) and reconstruct a
/// mesh from it; write a new mesh handle to `*out_mesh` (release it with `tmnet_mesh_free`).
/// `tmnet_mesh_mask_source` then says `TMNET_MASK_SOURCE_BOX`. `framing` may be NULL (defaults;
/// `framing->frame = 0` is `INVALID_OPTIONS`: a box needs framing), `options` NULL (defaults).
///
/// Errors: as `tmnet_engine_reconstruct_framed` and `tmnet_segment_box`; `INVALID_MASK` when the
/// cut keeps no pixel.
///
/// Thread safety: may be called from any number of threads at once on the same engine.
///
/// # Safety
///
/// As `tmnet_engine_reconstruct_framed` and `tmnet_segment_box`.
#[no_mangle]
pub unsafe extern "C" fn tmnet_engine_reconstruct_box(
    engine: *const tmnet_engine,
    image: *const tmnet_image,
    rect: *const tmnet_box,
    strokes: *const u8,
    strokes_len: usize,
    framing: *const tmnet_framing_options,
    options: *const tmnet_reconstruct_options,
    out_mesh: *mut *mut tmnet_mesh,
) -> tmnet_result {
    ffi::guard("tmnet_engine_reconstruct_box", || {
        let e = handle::acquire(engine, "engine")?;
        // Safety: `image` is NULL or readable (the caller's contract).
        let img = unsafe { ffi::in_ref(image, "image")? };
        let out = ffi::out_ptr(out_mesh, "out_mesh")?;
        // Safety: `options` is NULL or a valid options struct (the caller's contract).
        let opts = unsafe { reconstruct_options(options, &e.engine)? };
        // Safety: `framing` is NULL or a valid framing options struct (the caller's contract).
        let Some(fo) = (unsafe { framing_options(framing, &e.engine)? }) else {
            return Err(Failure::new(tmnet_result::InvalidOptions, "a box was given with framing->frame = 0: the box needs framing"));
        };
        // Safety: `image->data` is NULL or valid for `data_len` bytes (the caller's contract).
        let view = unsafe { image_view(img)? };
        // Safety: forwarded contract.
        let p = unsafe { prompt(rect, strokes, strokes_len)? };
        let (f, _) = framing::frame_prompt(&view, &p, &segment::SegmentOptions::default(), &fo)?;
        let rec = e.engine.reconstruct(&f.view(), &opts)?;
        let h = handle::publish(tmnet_mesh::new(rec, Some(f.mask_source)));
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(h) };
        Ok(())
    })
}

/// The engine's view of a C image.
///
/// # Safety
///
/// `img.data` is NULL or valid for reads of `img.data_len` bytes.
unsafe fn image_view(img: &tmnet_image) -> FfiResult<ImageView<'_>> {
    // Safety: the caller's contract.
    let data = unsafe { ffi::in_slice(img.data, img.data_len, "image->data")? };
    let format = match img.format {
        TMNET_PIXEL_FORMAT_RGBA8 => PixelFormat::Rgba8,
        TMNET_PIXEL_FORMAT_RGB8 => PixelFormat::Rgb8,
        other => {
            return Err(invalid(format!(
                "image->format {other} is not a tmnet_pixel_format (RGBA8 = 0, RGB8 = 1)"
            )))
        }
    };
    let (width, height) = (img.width as usize, img.height as usize);
    let stride = if img.stride == 0 {
        width
            .checked_mul(format.channels())
            .ok_or_else(|| invalid("image width overflows the row size"))?
    } else {
        img.stride
    };
    let view = ImageView {
        data,
        width,
        height,
        stride,
        format,
    };
    Ok(view)
}

/// The body of both reconstruct functions.
///
/// # Safety
///
/// The contract of `tmnet_engine_reconstruct_framed`.
unsafe fn reconstruct(
    engine: *const tmnet_engine,
    image: *const tmnet_image,
    mask: *const u8,
    mask_len: usize,
    framing: *const tmnet_framing_options,
    options: *const tmnet_reconstruct_options,
    out_mesh: *mut *mut tmnet_mesh,
) -> FfiResult {
    let e = handle::acquire(engine, "engine")?;
    // Safety: `image` is NULL or a readable tmnet_image (the caller's contract).
    let img = unsafe { ffi::in_ref(image, "image")? };
    let out = ffi::out_ptr(out_mesh, "out_mesh")?;
    // Safety: `options` is NULL or a valid options struct (the caller's contract).
    let opts = unsafe { reconstruct_options(options, &e.engine)? };
    // Safety: `framing` is NULL or a valid framing options struct (the caller's contract).
    let fo = unsafe { framing_options(framing, &e.engine)? };
    let mask = if mask.is_null() {
        None
    } else {
        // Safety: not NULL; valid for `mask_len` bytes (the caller's contract).
        Some(unsafe { ffi::in_slice(mask, mask_len, "mask")? })
    };
    // Safety: `image->data` is NULL or valid for `data_len` bytes (the caller's contract).
    let view = unsafe { image_view(img)? };
    let (rec, source) = match fo {
        Some(fo) => {
            let f = framing::frame(&view, mask.map(MaskView::U8), &fo)?;
            (e.engine.reconstruct(&f.view(), &opts)?, Some(f.mask_source))
        }
        None if mask.is_some() => {
            return Err(Failure::new(
                tmnet_result::InvalidOptions,
                "a mask was given with framing->frame = 0: the mask needs framing",
            ))
        }
        None => (e.engine.reconstruct(&view, &opts)?, None),
    };
    let h = handle::publish(tmnet_mesh::new(rec, source));
    // Safety: checked non-NULL and aligned; writable by the caller's contract.
    unsafe { out.write(h) };
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_seed_is_the_engines() {
        assert_eq!(TMNET_DEFAULT_SEED, tmnet_lite::DEFAULT_SEED);
        let d = ReconstructOptions::default();
        assert!(d.prune && d.stages.is_none() && d.tau.is_none() && d.num_samples.is_none() && d.min_samples_per_face == 0);
    }

    #[test]
    fn stroke_values_are_the_cores() {
        use tmnet_lite::segment::{STROKE_BACKGROUND, STROKE_NONE, STROKE_OBJECT};
        assert_eq!([TMNET_STROKE_NONE, TMNET_STROKE_BACKGROUND, TMNET_STROKE_OBJECT], [STROKE_NONE, STROKE_BACKGROUND, STROKE_OBJECT]);
    }

    #[test]
    fn isa_names_match_the_engine() {
        for isa in [Isa::Generic, Isa::Avx2, Isa::Avx512, Isa::Neon, Isa::Simd128] {
            assert_eq!(isa_cname(isa).to_str().unwrap(), isa.name());
        }
    }
}
