//! An allocator that refuses gives a typed error, never an abort (issue #27).
//!
//! This binary's global allocator wraps `System` and can be armed to refuse the k-th allocation of
//! at least [`LARGE`] bytes (64 KiB: the size from which the core reserves every buffer
//! fallibly). Each entry point is run on a synthetic model and input for k = 1, 2, 3, ... until a
//! run no longer reaches a k-th large allocation: every run in which an allocation was refused must
//! return an `ErrorKind::OutOfMemory` error (a `handle_alloc_error` abort kills the binary, a panic
//! fails the test), and the run that completes must give the result of an unarmed run. What each
//! sweep reached is printed: the large allocations, and the distinct buffers they were for (the
//! `what` of the error messages without digits, a stand-in for the code sites).
//!
//! Set `TMNET_ALLOC_TRACE=1` to print a backtrace of every refused allocation (to find the site of
//! an abort: it is the last backtrace printed).
//!
//! The counters are global (worker threads count too), so the binary has one test, which runs the
//! sweeps one after the other; nothing else allocates while the allocator is armed.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::SeqCst};

use common::{synthetic_model, Lcg, Tiny};
use tmnet_lite::config::{EncoderKind, EstimatorInput, TemplateKind};
use tmnet_lite::framing::{self, FramingOptions, MaskView};
use tmnet_lite::segment::{self, Prompt, Rect, SegmentOptions};
use tmnet_lite::{DType, Engine, EngineOptions, ErrorKind, ImageView, ModelConfig, Packing, ReconstructOptions, Weights};

/// Allocations of at least this many bytes are counted and may be refused.
const LARGE: usize = 64 * 1024;

static ARMED: AtomicBool = AtomicBool::new(false);
/// Large allocations seen since arming.
static SEEN: AtomicUsize = AtomicUsize::new(0);
/// Refuse the large allocation with this (1-based) number; 0: none.
static FAIL_AT: AtomicUsize = AtomicUsize::new(0);
/// Whether an allocation was refused since arming.
static REFUSED: AtomicBool = AtomicBool::new(false);
static TRACE: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// Set while this thread prints a backtrace (whose own allocations pass through).
    static TRACING: Cell<bool> = const { Cell::new(false) };
}

struct Failing;

impl Failing {
    /// Counts a large allocation while armed; true when it is the one to refuse.
    fn refuse(size: usize) -> bool {
        if size < LARGE || !ARMED.load(SeqCst) || TRACING.with(Cell::get) {
            return false;
        }
        let n = SEEN.fetch_add(1, SeqCst) + 1;
        if n != FAIL_AT.load(SeqCst) {
            return false;
        }
        REFUSED.store(true, SeqCst);
        if TRACE.load(SeqCst) {
            TRACING.with(|t| t.set(true));
            eprintln!("refusing large allocation {n} ({size} bytes) at\n{}", std::backtrace::Backtrace::force_capture());
            TRACING.with(|t| t.set(false));
        }
        true
    }
}

// Safety: every call is forwarded to `System` with the same arguments, or refused with a null
// pointer, which the `GlobalAlloc` contract allows for any allocation.
unsafe impl GlobalAlloc for Failing {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if Self::refuse(layout.size()) {
            return std::ptr::null_mut();
        }
        // Safety: forwarded with the caller's (valid, non-zero-size) layout.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if Self::refuse(layout.size()) {
            return std::ptr::null_mut();
        }
        // Safety: as in `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() && Self::refuse(new_size) {
            // A refused growth leaves the block as it was, as `realloc` must.
            return std::ptr::null_mut();
        }
        // Safety: `ptr` was allocated by this allocator (i.e. by `System`) with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // Safety: `ptr` was allocated by `System` with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Failing = Failing;


/// Runs `f` with the allocator armed to refuse large allocation `fail_at` (0: none); returns its
/// value, the large allocations it reached and whether one was refused.
fn armed<T>(fail_at: usize, f: impl FnOnce() -> T) -> (T, usize, bool) {
    SEEN.store(0, SeqCst);
    REFUSED.store(false, SeqCst);
    FAIL_AT.store(fail_at, SeqCst);
    ARMED.store(true, SeqCst);
    let out = f();
    ARMED.store(false, SeqCst);
    (out, SEEN.load(SeqCst), REFUSED.load(SeqCst))
}

/// What one sweep reached.
#[derive(Default)]
struct Reached {
    /// Large allocations of a complete run (each refused once).
    allocations: usize,
    /// Distinct buffers named by the errors.
    sites: BTreeSet<String>,
}

/// The buffer an out-of-memory message names, without digits (`out of memory: N bytes for X`).
fn site_of(message: &str) -> String {
    let what = message.rsplit_once(" bytes for ").map_or(message, |(_, w)| w);
    what.chars().filter(|c| !c.is_ascii_digit()).collect()
}

/// Sweeps `call` (run on a fresh `setup()` each time, the setup unarmed): a baseline run, then
/// every large allocation refused in turn. A refused run must fail with `OutOfMemory`; the first
/// run that no longer reaches the refused allocation must succeed with the baseline's result.
fn sweep<S, T: PartialEq>(
    name: &str,
    mut setup: impl FnMut() -> S,
    mut call: impl FnMut(&mut S) -> tmnet_lite::Result<T>,
    all: &mut Reached,
) -> Reached {
    let mut s = setup();
    let (base, seen, refused) = armed(0, || call(&mut s));
    drop(s);
    assert!(!refused);
    let base = base.unwrap_or_else(|e| panic!("{name}: the unarmed run failed: {e}"));
    assert!(seen > 0, "{name}: no allocation of {LARGE} bytes or more: the sweep would test nothing");
    let mut reached = Reached::default();
    for k in 1.. {
        let mut s = setup();
        let (r, seen, refused) = armed(k, || call(&mut s));
        drop(s);
        if !refused {
            assert!(seen < k);
            let r = r.unwrap_or_else(|e| panic!("{name}: a run without a refused allocation failed: {e}"));
            assert!(r == base, "{name}: the run after {k} refusals differs from the unarmed run");
            reached.allocations = k - 1;
            break;
        }
        match r {
            Ok(_) => panic!("{name}: large allocation {k} was refused, yet the call succeeded"),
            Err(e) => {
                assert_eq!(e.kind(), ErrorKind::OutOfMemory, "{name}: allocation {k}: {e}");
                assert!(e.message().contains("out of memory: ") && e.message().contains(" bytes for "), "{name}: {e}");
                reached.sites.insert(site_of(e.message()));
            }
        }
    }
    println!("{name}: {} large allocations, {} distinct buffers: {:?}", reached.allocations, reached.sites.len(), reached.sites);
    all.allocations += reached.allocations;
    all.sites.extend(reached.sites.iter().cloned());
    reached
}

/// The image model of the sweeps: ResNet-18 of base width 16 at 224 px (the stem, the max-pool
/// and layers 1-2 have outputs of 64 KiB and more, as have the phase copies, Winograd buffers and
/// transposed-GEMM staging of most convolutions), latent 64, heads 64-32, three stages, the
/// level-5 icosphere embedded (10242 vertices, 20480 faces), 20000 samples per estimate and
/// estimators on `xyz+stretch+fourier1` rows.
fn image_config() -> ModelConfig {
    let mut cfg = ModelConfig::authors_svr();
    cfg.input_size = 224;
    cfg.encoder_width = 16;
    cfg.latent = 64;
    cfg.head_widths = vec![64, 32];
    cfg.num_samples = 20_000;
    cfg.tau = [4.0, 4.0];
    cfg.template = TemplateKind::Embedded;
    cfg.estimator_input = EstimatorInput::parse("xyz+stretch+fourier1").unwrap();
    cfg
}

fn tiny_for(cfg: &ModelConfig, head_dtype: DType) -> Tiny {
    Tiny { head_dtype, embedded_template: (cfg.template == TemplateKind::Embedded).then_some(5), estimator_input: cfg.estimator_input, ..Tiny::default() }
}

fn image_model(encoder_dtype: DType, head_dtype: DType) -> Vec<u8> {
    let cfg = image_config();
    synthetic_model(&cfg, &tiny_for(&cfg, head_dtype), encoder_dtype)
}

/// A point-cloud (TMNet-AE) model: PointNet 3-64-128-1024 stored as `encoder_dtype`, latent 64,
/// stage 1 on the built-in sphere.
fn points_model(encoder_dtype: DType) -> Vec<u8> {
    let mut cfg = ModelConfig::authors_svr();
    cfg.encoder = EncoderKind::PointNet;
    cfg.latent = 64;
    cfg.head_widths = vec![64, 32];
    cfg.stages = 1;
    synthetic_model(&cfg, &tiny_for(&cfg, DType::F32), encoder_dtype)
}

fn engine(bytes: &[u8], threads: usize, packing: Packing) -> Engine<'_> {
    Engine::with_packing(Weights::from_bytes(bytes).unwrap(), EngineOptions { threads, ..Default::default() }, packing).unwrap()
}

/// A `w x h` RGBA photo: a dark ellipse with a hole on a light, textured background; transparent
/// outside the ellipse when `alpha`.
fn photo(w: usize, h: usize, alpha: bool) -> Vec<u8> {
    let mut rng = Lcg(5);
    let mut px = Vec::with_capacity(w * h * 4);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = ((x as f32 - w as f32 * 0.45) / (w as f32 * 0.3), (y as f32 - h as f32 * 0.5) / (h as f32 * 0.35));
            let r = dx * dx + dy * dy;
            let noise = (rng.next() * 12.0) as i32;
            let inside = r < 1.0 && r > 0.06;
            let c = if inside { [70 + noise, 40 + noise, 30] } else { [215 + noise / 2, 220, 225 - noise / 2] };
            px.extend(c.map(|v| v.clamp(0, 255) as u8));
            px.push(if alpha && !inside { 0 } else { 255 });
        }
    }
    px
}

/// What a reconstruction is compared by.
#[derive(PartialEq)]
struct Mesh {
    positions: Vec<[f32; 3]>,
    faces: Vec<[u32; 3]>,
    stages: usize,
    stats: tmnet_lite::Stats,
}

impl From<tmnet_lite::Reconstruction> for Mesh {
    fn from(r: tmnet_lite::Reconstruction) -> Self {
        Mesh { positions: r.mesh.positions, faces: r.mesh.faces, stages: r.stages.len(), stats: r.stats }
    }
}

fn recon_opts() -> ReconstructOptions {
    ReconstructOptions { keep_stages: true, seed: 11, ..Default::default() }
}

/// Every entry point, one after the other (the counters are global): the totals are printed at
/// the end.
#[test]
fn no_large_allocation_aborts() {
    TRACE.store(std::env::var_os("TMNET_ALLOC_TRACE").is_some_and(|v| v == "1"), SeqCst);
    let mut all = Reached::default();
    loading(&mut all);
    image_reconstruction(&mut all);
    point_cloud_reconstruction(&mut all);
    segmentation_and_framing(&mut all);
    println!("in all: {} large allocations refused one at a time, {} distinct buffers:", all.allocations, all.sites.len());
    for s in &all.sites {
        println!("  {s}");
    }
}

fn loading(all: &mut Reached) {
    let cases = [
        ("f32, packing auto", image_model(DType::F32, DType::F32), Packing::Auto),
        ("f32, packing all", image_model(DType::F32, DType::F32), Packing::All),
        ("int8 encoder, f16 heads, packing auto", image_model(DType::I8, DType::F16), Packing::Auto),
        ("f16 encoder, int8 heads, packing all", image_model(DType::F16, DType::I8), Packing::All),
        ("f16 point-cloud model", points_model(DType::F16), Packing::Auto),
    ];
    for (name, bytes, packing) in &cases {
        let load = |_: &mut ()| -> tmnet_lite::Result<(usize, usize)> {
            let e = Engine::with_packing(Weights::from_bytes(bytes)?, EngineOptions { threads: 1, ..Default::default() }, *packing)?;
            Ok((e.prepared_bytes(), e.template().1.len()))
        };
        sweep(&format!("Engine::new ({name})"), || (), load, all);
    }
}

fn image_reconstruction(all: &mut Reached) {
    let (w, h) = (320, 256);
    let px = photo(w, h, true);
    for (name, bytes, threads) in [("f32 model, 1 thread", image_model(DType::F32, DType::F32), 1), ("f16 encoder, int8 heads, 2 threads", image_model(DType::F16, DType::I8), 2)] {
        let call = |e: &mut Engine<'_>| -> tmnet_lite::Result<Mesh> {
            let framed = framing::frame(&ImageView::rgba(&px, w, h), None, &FramingOptions::for_model(e.config()))?;
            assert_eq!(framed.mask_source, framing::MaskSource::Alpha);
            Ok(e.reconstruct(&framed.view(), &recon_opts())?.into())
        };
        sweep(&format!("frame + reconstruct ({name})"), || engine(&bytes, threads, Packing::Auto), call, all);
    }
    // The baseline really prunes and refines (so every stage's buffers were reached).
    let bytes = image_model(DType::F32, DType::F32);
    let e = engine(&bytes, 1, Packing::Auto);
    let framed = framing::frame(&ImageView::rgba(&px, w, h), None, &FramingOptions::for_model(e.config())).unwrap();
    let r = e.reconstruct(&framed.view(), &recon_opts()).unwrap();
    println!("baseline: {:?}, {} vertices, {} faces", r.stats, r.mesh.vertex_count(), r.mesh.face_count());
    assert!(r.stats.pruned1 > 0 && r.stats.refined_vertices > 0, "{:?}", r.stats);
    // The mesh writers.
    let mesh = r.mesh;
    let errors = vec![0.25f32; mesh.face_count()];
    let write = |_: &mut ()| -> tmnet_lite::Result<[usize; 5]> {
        use tmnet_lite::mesh::{obj, ply};
        Ok([
            obj::try_write(&mesh)?.len(),
            ply::try_write_binary(&mesh)?.len(),
            ply::try_write_ascii(&mesh)?.len(),
            ply::write_binary_with_face_scalar(&mesh, "quality", &errors)?.len(),
            ply::write_ascii_with_face_scalar(&mesh, "quality", &errors)?.len(),
        ])
    };
    sweep("mesh writers", || (), write, all);
}

fn point_cloud_reconstruction(all: &mut Reached) {
    let bytes = points_model(DType::F32);
    let mut rng = Lcg(3);
    let points: Vec<[f32; 3]> = (0..5000).map(|_| [rng.next() * 0.5, rng.next() * 0.3, rng.next() * 0.4]).collect();
    let call = |e: &mut Engine<'_>| -> tmnet_lite::Result<Mesh> { Ok(e.reconstruct_points(&points, &recon_opts())?.into()) };
    sweep("reconstruct_points", || engine(&bytes, 1, Packing::Auto), call, all);
}

fn segmentation_and_framing(all: &mut Reached) {
    let (w, h) = (256, 192);
    let rgba = photo(w, h, false);
    let rgb: Vec<u8> = rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let image = ImageView::rgb(&rgb, w, h);
    let rect = Rect::new(30.0, 20.0, 170.0, 150.0);
    let mut strokes = vec![segment::STROKE_NONE; w * h];
    for x in 100..140 {
        strokes[96 * w + x] = segment::STROKE_OBJECT;
        strokes[4 * w + x] = segment::STROKE_BACKGROUND;
    }
    let cases = [
        ("box", Prompt::new(rect), SegmentOptions::default()),
        ("box and strokes, a region, a local background", Prompt::new(rect).with_strokes(&strokes), SegmentOptions { region_margin: 0.1, local_background: 0.5, ..SegmentOptions::default() }),
    ];
    for (name, prompt, opts) in &cases {
        let cut = |_: &mut ()| -> tmnet_lite::Result<Vec<u8>> { Ok(segment::grabcut(&image, prompt, opts)?.alpha) };
        sweep(&format!("grabcut ({name})"), || (), cut, all);
    }
    let fopts = FramingOptions { fill: 0.7, crop: true, background: [255; 3], size: 224 };
    let prompt = Prompt::new(rect);
    let box_frame = |_: &mut ()| -> tmnet_lite::Result<Vec<u8>> { Ok(framing::frame_prompt(&image, &prompt, &SegmentOptions::default(), &fopts)?.0.rgb) };
    sweep("frame_prompt", || (), box_frame, all);
    // Framing by the border estimate, and by given masks (u8 and f32), and a mask resize.
    let big = photo(640, 480, false);
    let opaque = ImageView::rgba(&big, 640, 480);
    let mask8: Vec<u8> = big.chunks(4).map(|p| if p[0] < 128 { 255 } else { 0 }).collect();
    let mask32: Vec<f32> = mask8.iter().map(|&v| v as f32 / 255.0).collect();
    let masks: [(&str, Option<MaskView<'_>>); 3] = [("border estimate", None), ("u8 mask", Some(MaskView::U8(&mask8))), ("f32 mask", Some(MaskView::F32(&mask32)))];
    for (name, mask) in masks {
        let frame = |_: &mut ()| -> tmnet_lite::Result<Vec<u8>> { Ok(framing::frame(&opaque, mask, &fopts)?.rgb) };
        sweep(&format!("frame ({name})"), || (), frame, all);
    }
    let resize = |_: &mut ()| framing::resize_mask(&mask8, 640, 480, 1000, 700);
    sweep("resize_mask", || (), resize, all);
}
