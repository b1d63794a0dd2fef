//! The C functions driven from Rust: results equal the engine's own, every documented code, outputs
//! untouched on failure, concurrency. (The C compiler, ASAN and valgrind side is scripts/test-c.sh.)

mod support;

use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::ptr;

use tmnet_lite::format::MetaValue;
use tmnet_lite::framing::{self, Framed, FramingOptions, MaskView};
use tmnet_lite::{Engine, EngineOptions, ImageView, Isa, ReconstructOptions, Weights, WeightsWriter};
use tmnet_lite_capi::*;

fn model() -> &'static [u8] {
    static M: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    M.get_or_init(support::model::bytes)
}

/// A w x h RGBA image: a coloured disc on a transparent background.
fn image(w: usize, h: usize) -> Vec<u8> {
    let mut px = Vec::with_capacity(w * h * 4);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 - w as f32 / 2.0, y as f32 - h as f32 / 2.0);
            let inside = dx * dx + dy * dy < (w * w) as f32 / 9.0;
            px.extend_from_slice(&[(x * 255 / w) as u8, (y * 255 / h) as u8, 128, if inside { 255 } else { 0 }]);
        }
    }
    px
}

/// The image as `tmnet_engine_reconstruct` hands it to the engine: framed with the defaults.
fn framed(engine: &Engine<'_>, px: &[u8], w: usize, h: usize) -> Framed {
    framing::frame(&ImageView::rgba(px, w, h), None, &FramingOptions::for_model(engine.config())).unwrap()
}

fn last_error() -> String {
    let mut buf = vec![0 as c_char; tmnet_last_error_length() + 1];
    let mut n = 0usize;
    // Safety: the buffer has the required length; `n` is a valid output.
    let r = unsafe { tmnet_last_error_message(buf.as_mut_ptr(), buf.len(), &mut n) };
    assert_eq!(r, tmnet_result::Ok);
    // Safety: the function wrote a NUL-terminated string into `buf`.
    unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap().to_string()
}

fn engine_options(threads: u32, isa: Option<&CStr>) -> tmnet_engine_options {
    let mut o = std::mem::MaybeUninit::<tmnet_engine_options>::uninit();
    // Safety: a valid output; the call fills it completely.
    assert_eq!(unsafe { tmnet_engine_options_default(o.as_mut_ptr()) }, tmnet_result::Ok);
    // Safety: initialised by the call above.
    let mut o = unsafe { o.assume_init() };
    o.threads = threads;
    o.isa = isa.map_or(ptr::null(), |s| s.as_ptr());
    o
}

fn reconstruct_options() -> tmnet_reconstruct_options {
    let mut o = std::mem::MaybeUninit::<tmnet_reconstruct_options>::uninit();
    // Safety: as above.
    assert_eq!(unsafe { tmnet_reconstruct_options_default(o.as_mut_ptr()) }, tmnet_result::Ok);
    // Safety: initialised by the call above.
    unsafe { o.assume_init() }
}

fn new_engine(bytes: &[u8], opts: Option<&tmnet_engine_options>) -> Result<*mut tmnet_engine, tmnet_result> {
    let mut e = ptr::null_mut();
    // Safety: valid buffer, options and output.
    let r = unsafe { tmnet_engine_new_from_memory(bytes.as_ptr(), bytes.len(), opts.map_or(ptr::null(), |o| o as *const _), &mut e) };
    if r == tmnet_result::Ok {
        Ok(e)
    } else {
        assert!(e.is_null(), "output written on failure");
        Err(r)
    }
}

fn c_image(px: &[u8], w: usize, h: usize) -> tmnet_image {
    tmnet_image {
        data: px.as_ptr(),
        data_len: px.len(),
        width: w as u32,
        height: h as u32,
        stride: 0,
        format: TMNET_PIXEL_FORMAT_RGBA8,
    }
}

fn reconstruct(e: *const tmnet_engine, img: &tmnet_image, o: Option<&tmnet_reconstruct_options>) -> Result<*mut tmnet_mesh, tmnet_result> {
    let mut m = ptr::null_mut();
    // Safety: valid image, options and output.
    let r = unsafe { tmnet_engine_reconstruct(e, img, o.map_or(ptr::null(), |o| o as *const _), &mut m) };
    if r == tmnet_result::Ok {
        Ok(m)
    } else {
        assert!(m.is_null(), "output written on failure");
        Err(r)
    }
}

/// A copy of the test model rewritten by `edit` (tensors) and `meta` (metadata).
fn rewritten(skip: &str, reshape: Option<(&str, Vec<usize>)>, meta: Option<(&str, MetaValue)>) -> Vec<u8> {
    let w = Weights::from_bytes(model()).unwrap();
    let mut out = WeightsWriter::new();
    out.meta_all(w.metadata());
    if let Some((k, v)) = meta {
        out.meta(k, v);
    }
    for t in w.tensors() {
        if t.name == skip {
            continue;
        }
        let mut shape = t.shape.clone();
        let mut data = w.get(&t.name).unwrap().bytes.to_vec();
        if let Some((name, s)) = &reshape {
            if *name == t.name {
                shape = s.clone();
                data.resize(s.iter().product::<usize>() * t.dtype.size(), 0);
            }
        }
        out.raw(&t.name, t.dtype, &shape, data).unwrap();
    }
    out.to_bytes()
}

#[test]
fn the_mesh_is_the_engines() {
    let (w, h) = (56, 48);
    let px = image(w, h);
    let isa = CString::new(Isa::Generic.name()).unwrap();
    let eo = engine_options(1, Some(isa.as_c_str()));
    let e = new_engine(model(), Some(&eo)).unwrap();
    let mut ro = reconstruct_options();
    ro.seed = 99;
    ro.num_samples = 700;
    ro.tau2 = 0.04; // tau1 stays the model's
    let m = reconstruct(e, &c_image(&px, w, h), Some(&ro)).unwrap();

    let engine = Engine::new(
        Weights::from_bytes(model()).unwrap(),
        EngineOptions {
            isa: Some(Isa::Generic),
            threads: 1,
            clock: None,
            ..Default::default()
        },
    )
    .unwrap();
    let opts = ReconstructOptions {
        seed: 99,
        num_samples: Some(700),
        tau: Some([0.1, 0.04]),
        ..Default::default()
    };
    let rec = engine.reconstruct(&framed(&engine, &px, w, h).view(), &opts).unwrap();
    assert!(
        rec.stats.pruned1 > 0 && rec.stats.pruned2 > 0 && rec.stats.refined_vertices > 0,
        "the test model prunes and refines: {:?}",
        rec.stats
    );

    // Safety: `m` is a live mesh; all outputs are valid locals or buffers of the given length.
    unsafe {
        let (mut nv, mut nf) = (0, 0);
        assert_eq!(tmnet_mesh_vertex_count(m, &mut nv), tmnet_result::Ok);
        assert_eq!(tmnet_mesh_face_count(m, &mut nf), tmnet_result::Ok);
        assert_eq!((nv, nf), (rec.mesh.vertex_count(), rec.mesh.face_count()));

        let (mut p, mut n) = (ptr::null(), 0);
        assert_eq!(tmnet_mesh_positions(m, &mut p, &mut n), tmnet_result::Ok);
        let flat: Vec<f32> = rec.mesh.positions.iter().flatten().copied().collect();
        assert_eq!(std::slice::from_raw_parts(p, n), &flat[..]);
        let (mut ip, mut ni) = (ptr::null(), 0);
        assert_eq!(tmnet_mesh_indices(m, &mut ip, &mut ni), tmnet_result::Ok);
        let faces: Vec<u32> = rec.mesh.faces.iter().flatten().copied().collect();
        assert_eq!(std::slice::from_raw_parts(ip, ni), &faces[..]);

        let mut copy = vec![0f32; n];
        let mut written = 0;
        assert_eq!(
            tmnet_mesh_copy_positions(m, copy.as_mut_ptr(), copy.len(), &mut written),
            tmnet_result::Ok
        );
        assert_eq!((written, &copy), (n, &flat));
        let mut icopy = vec![0u32; ni + 5];
        assert_eq!(
            tmnet_mesh_copy_indices(m, icopy.as_mut_ptr(), icopy.len(), &mut written),
            tmnet_result::Ok
        );
        assert_eq!((written, &icopy[..ni]), (ni, &faces[..]));

        for (format, bytes) in [
            (TMNET_MESH_FORMAT_OBJ, tmnet_lite::mesh::obj::write(&rec.mesh)),
            (TMNET_MESH_FORMAT_PLY, tmnet_lite::mesh::ply::write_binary(&rec.mesh)),
            (TMNET_MESH_FORMAT_PLY_ASCII, tmnet_lite::mesh::ply::write_ascii(&rec.mesh)),
        ] {
            let mut size = 0;
            assert_eq!(tmnet_mesh_write_size(m, format, &mut size), tmnet_result::Ok);
            assert_eq!(size, bytes.len());
            let mut buf = vec![0u8; size];
            assert_eq!(
                tmnet_mesh_write_buffer(m, format, buf.as_mut_ptr(), size, &mut written),
                tmnet_result::Ok
            );
            assert_eq!((written, &buf), (size, &bytes));
        }

        let mut s = tmnet_stats::default();
        assert_eq!(tmnet_mesh_stats(m, &mut s), tmnet_result::Ok);
        assert_eq!(
            (s.stages, s.pruned1, s.pruned2, s.refined_vertices),
            (3, rec.stats.pruned1, rec.stats.pruned2, rec.stats.refined_vertices)
        );
        let mut t = tmnet_timings::default();
        assert_eq!(tmnet_mesh_timings(m, &mut t), tmnet_result::Ok);
        assert!(t.total_ms > 0.0 && t.total_ms >= t.encoder_ms && t.estimate1_ms >= 0.0);
        let mut name = ptr::null();
        assert_eq!(tmnet_mesh_isa_name(m, &mut name), tmnet_result::Ok);
        assert_eq!(CStr::from_ptr(name).to_str().unwrap(), "generic");
        assert_eq!(tmnet_engine_isa_name(e, &mut name), tmnet_result::Ok);
        assert_eq!(CStr::from_ptr(name).to_str().unwrap(), "generic");
        let (mut threads, mut stages) = (0usize, 0u32);
        assert_eq!(tmnet_engine_threads(e, &mut threads), tmnet_result::Ok);
        assert_eq!(tmnet_engine_stages(e, &mut stages), tmnet_result::Ok);
        assert_eq!((threads, stages), (1, 3));

        assert_eq!(tmnet_mesh_free(m), tmnet_result::Ok);
        assert_eq!(tmnet_engine_free(e), tmnet_result::Ok);
    }
}

fn framing_options() -> tmnet_framing_options {
    let mut o = std::mem::MaybeUninit::<tmnet_framing_options>::uninit();
    // Safety: a valid output; the call fills it completely.
    assert_eq!(unsafe { tmnet_framing_options_default(o.as_mut_ptr()) }, tmnet_result::Ok);
    // Safety: initialised by the call above.
    unsafe { o.assume_init() }
}

/// The OBJ bytes and the mask source of a live mesh, which is then freed.
fn obj_and_source(m: *mut tmnet_mesh) -> (Vec<u8>, tmnet_mask_source) {
    // Safety: `m` is a live mesh; the outputs are valid locals or buffers of the given length.
    unsafe {
        let (mut size, mut written, mut source) = (0, 0, 99);
        assert_eq!(tmnet_mesh_write_size(m, TMNET_MESH_FORMAT_OBJ, &mut size), tmnet_result::Ok);
        let mut buf = vec![0u8; size];
        assert_eq!(tmnet_mesh_write_buffer(m, TMNET_MESH_FORMAT_OBJ, buf.as_mut_ptr(), size, &mut written), tmnet_result::Ok);
        assert_eq!(tmnet_mesh_mask_source(m, &mut source), tmnet_result::Ok);
        assert_eq!(tmnet_mesh_free(m), tmnet_result::Ok);
        (buf, source)
    }
}

/// `tmnet_engine_reconstruct_framed`: OBJ bytes and the mask source, or the code.
fn reconstruct_framed(
    e: *const tmnet_engine,
    img: &tmnet_image,
    mask: Option<&[u8]>,
    fo: Option<&tmnet_framing_options>,
) -> Result<(Vec<u8>, tmnet_mask_source), tmnet_result> {
    let mut ro = reconstruct_options();
    ro.num_samples = 500;
    let mut m = ptr::null_mut();
    // Safety: valid image, mask, options and output.
    let r = unsafe {
        tmnet_engine_reconstruct_framed(
            e,
            img,
            mask.map_or(ptr::null(), |m| m.as_ptr()),
            mask.map_or(0, |m| m.len()),
            fo.map_or(ptr::null(), |o| o as *const _),
            &ro,
            &mut m,
        )
    };
    if r != tmnet_result::Ok {
        assert!(m.is_null(), "output written on failure");
        return Err(r);
    }
    Ok(obj_and_source(m))
}

#[test]
fn framing_is_the_cores() {
    let (w, h) = (60, 44);
    let px = image(w, h);
    let img = c_image(&px, w, h);
    let e = new_engine(model(), Some(&engine_options(1, None))).unwrap();
    let engine = Engine::new(Weights::from_bytes(model()).unwrap(), EngineOptions { threads: 1, clock: None, ..Default::default() }).unwrap();
    let opts = ReconstructOptions { num_samples: Some(500), ..Default::default() };
    let obj = |view: &ImageView<'_>| tmnet_lite::mesh::obj::write(&engine.reconstruct(view, &opts).unwrap().mesh);
    let defaults = FramingOptions::for_model(engine.config());

    // NULL framing options = the defaults = the alpha channel's silhouette.
    let (a, source) = reconstruct_framed(e, &img, None, None).unwrap();
    assert_eq!((a.clone(), source), (obj(&framed(&engine, &px, w, h).view()), TMNET_MASK_SOURCE_ALPHA));
    assert_eq!(reconstruct_framed(e, &img, None, Some(&framing_options())).unwrap().0, a);
    // A mask (the left half of the image), crop off, another fill.
    let mask: Vec<u8> = (0..w * h).map(|i| if i % w < w / 2 { 255 } else { 0 }).collect();
    let mut fo = framing_options();
    fo.fill = 0.5;
    fo.crop = 0;
    let (b, source) = reconstruct_framed(e, &img, Some(&mask), Some(&fo)).unwrap();
    let f = framing::frame(&ImageView::rgba(&px, w, h), Some(MaskView::U8(&mask)), &FramingOptions { fill: 0.5, crop: false, ..defaults }).unwrap();
    assert_eq!((b, source), (obj(&f.view()), TMNET_MASK_SOURCE_GIVEN));
    // frame = 0: the image as it is.
    let mut raw = framing_options();
    raw.frame = 0;
    let (c, source) = reconstruct_framed(e, &img, None, Some(&raw)).unwrap();
    assert_eq!((c, source), (obj(&ImageView::rgba(&px, w, h)), TMNET_MASK_SOURCE_UNFRAMED));
    // An opaque image: the border estimate.
    let opaque: Vec<u8> = px.chunks(4).flat_map(|p| if p[3] == 255 { [p[0], p[1], p[2], 255] } else { [250, 250, 250, 255] }).collect();
    assert_eq!(reconstruct_framed(e, &c_image(&opaque, w, h), None, None).unwrap().1, TMNET_MASK_SOURCE_BORDER_ESTIMATE);

    // Errors, each with its code and a message naming the function.
    let empty = vec![0u8; w * h];
    let transparent = vec![0u8; w * h * 4];
    let mut bad_fill = framing_options();
    bad_fill.fill = 1.5;
    let mut bad_size = framing_options();
    bad_size.struct_size = 3;
    for (what, im, mask, fo, code) in [
        ("short mask", &img, Some(&mask[1..]), None, tmnet_result::InvalidMask),
        ("empty mask", &img, Some(&empty[..]), None, tmnet_result::InvalidMask),
        ("mask without framing", &img, Some(&mask[..]), Some(&raw), tmnet_result::InvalidOptions),
        ("fill 1.5", &img, None, Some(&bad_fill), tmnet_result::InvalidOptions),
        ("uninitialised framing options", &img, None, Some(&bad_size), tmnet_result::InvalidArgument),
        ("transparent image", &c_image(&transparent, w, h), None, None, tmnet_result::InvalidMask),
    ] {
        assert_eq!(reconstruct_framed(e, im, mask, fo).unwrap_err(), code, "{what}");
        assert!(last_error().starts_with("tmnet_engine_reconstruct_framed: "), "{what}: {}", last_error());
    }
    assert_eq!(reconstruct(e, &c_image(&transparent, w, h), None).unwrap_err(), tmnet_result::InvalidMask);
    assert!(last_error().starts_with("tmnet_engine_reconstruct: "), "{}", last_error());
    let mut source = 0;
    // Safety: NULL outputs and a freed-or-foreign handle are refused without being dereferenced.
    unsafe {
        assert_eq!(tmnet_mesh_mask_source(ptr::null(), &mut source), tmnet_result::NullArgument);
        assert_eq!(tmnet_framing_options_default(ptr::null_mut()), tmnet_result::NullArgument);
        assert_eq!(tmnet_engine_free(e), tmnet_result::Ok);
    }
}

/// `tmnet_segment_box` into a buffer of `len` bytes: the mask, or the code.
fn segment_box(img: &tmnet_image, rect: Option<&tmnet_box>, strokes: Option<&[u8]>, len: usize) -> Result<Vec<u8>, tmnet_result> {
    let mut out = vec![7u8; len];
    // Safety: valid image, box, strokes and a buffer of `len` bytes.
    let r = unsafe {
        tmnet_segment_box(img, rect.map_or(ptr::null(), |b| b as *const _), strokes.map_or(ptr::null(), |s| s.as_ptr()), strokes.map_or(0, |s| s.len()), out.as_mut_ptr(), len)
    };
    if r == tmnet_result::Ok {
        Ok(out)
    } else {
        assert!(out.iter().all(|&v| v == 7), "output written on failure");
        Err(r)
    }
}

/// `tmnet_engine_reconstruct_box`: OBJ bytes and the mask source, or the code.
fn reconstruct_box(e: *const tmnet_engine, img: &tmnet_image, rect: &tmnet_box, strokes: Option<&[u8]>, fo: Option<&tmnet_framing_options>) -> Result<(Vec<u8>, tmnet_mask_source), tmnet_result> {
    let mut ro = reconstruct_options();
    ro.num_samples = 500;
    let mut m = ptr::null_mut();
    // Safety: valid image, box, strokes, options and output.
    let r = unsafe {
        tmnet_engine_reconstruct_box(e, img, rect, strokes.map_or(ptr::null(), |s| s.as_ptr()), strokes.map_or(0, |s| s.len()), fo.map_or(ptr::null(), |o| o as *const _), &ro, &mut m)
    };
    if r != tmnet_result::Ok {
        assert!(m.is_null(), "output written on failure");
        return Err(r);
    }
    Ok(obj_and_source(m))
}

#[test]
fn a_box_prompt_is_the_cores() {
    use tmnet_lite::segment::{self, Prompt, Rect, SegmentOptions};
    // An opaque photo-like image: the disc of `image` on a textured background, a second object
    // (a dark square) outside the box.
    let (w, h) = (72, 48);
    let px: Vec<u8> = image(w, h)
        .chunks(4)
        .enumerate()
        .flat_map(|(i, p)| {
            let (x, y) = (i % w, i / w);
            if p[3] == 255 {
                [p[0], p[1], p[2], 255]
            } else if x >= 62 && y < 10 {
                [20, 20, 30, 255]
            } else {
                [200 + (x % 3) as u8 * 9, 205, 190 + (y % 2) as u8 * 10, 255]
            }
        })
        .collect();
    let img = c_image(&px, w, h);
    let view = ImageView::rgba(&px, w, h);
    let e = new_engine(model(), Some(&engine_options(1, None))).unwrap();
    let engine = Engine::new(Weights::from_bytes(model()).unwrap(), EngineOptions { threads: 1, clock: None, ..Default::default() }).unwrap();
    let opts = ReconstructOptions { num_samples: Some(500), ..Default::default() };
    let rect = tmnet_box { x: 18.0, y: 6.0, width: 36.0, height: 36.0 };
    let prompt = Prompt::new(Rect::new(18.0, 6.0, 36.0, 36.0));

    // The mask is the core's GrabCut, byte for byte; a larger buffer is fine.
    let core = segment::grabcut(&view, &prompt, &SegmentOptions::default()).unwrap();
    assert!(core.area() > 300 && core.area() < 36 * 36, "{}", core.area());
    assert_eq!(segment_box(&img, Some(&rect), None, w * h).unwrap(), core.alpha);
    assert_eq!(&segment_box(&img, Some(&rect), None, w * h + 9).unwrap()[..w * h], &core.alpha[..]);
    // Strokes change the cut the same way in both.
    let mut strokes = vec![TMNET_STROKE_NONE; w * h];
    for y in 6..42 {
        for x in 18..28 {
            strokes[y * w + x] = TMNET_STROKE_BACKGROUND;
        }
    }
    let stroked = segment::grabcut(&view, &prompt.with_strokes(&strokes), &SegmentOptions::default()).unwrap();
    assert!(stroked.area() < core.area());
    assert_eq!(segment_box(&img, Some(&rect), Some(&strokes), w * h).unwrap(), stroked.alpha);

    // The mesh is the engine's on the core's box framing.
    let (f, _) = framing::frame_prompt(&view, &prompt, &SegmentOptions::default(), &FramingOptions::for_model(engine.config())).unwrap();
    let (obj, source) = reconstruct_box(e, &img, &rect, None, None).unwrap();
    assert_eq!((obj, source), (tmnet_lite::mesh::obj::write(&engine.reconstruct(&f.view(), &opts).unwrap().mesh), TMNET_MASK_SOURCE_BOX));

    // Malformed prompts: a typed error naming the function, nothing written.
    let bad = |x: f32, y: f32, bw: f32, bh: f32| tmnet_box { x, y, width: bw, height: bh };
    let mut raw = framing_options();
    raw.frame = 0;
    let mut wrong = strokes.clone();
    wrong[5] = 3;
    for (what, b, st, code) in [
        ("NaN x", bad(f32::NAN, 0.0, 10.0, 10.0), None, tmnet_result::InvalidPrompt),
        ("infinite width", bad(0.0, 0.0, f32::INFINITY, 10.0), None, tmnet_result::InvalidPrompt),
        ("zero area", bad(5.0, 5.0, 0.0, 10.0), None, tmnet_result::InvalidPrompt),
        ("negative size", bad(5.0, 5.0, -4.0, 10.0), None, tmnet_result::InvalidPrompt),
        ("outside the image", bad(500.0, 5.0, 10.0, 10.0), None, tmnet_result::InvalidPrompt),
        ("left of the image", bad(-50.0, 5.0, 10.0, 10.0), None, tmnet_result::InvalidPrompt),
        ("short strokes", rect, Some(&strokes[1..]), tmnet_result::InvalidPrompt),
        ("stroke value 3", rect, Some(&wrong[..]), tmnet_result::InvalidPrompt),
    ] {
        assert_eq!(segment_box(&img, Some(&b), st, w * h).unwrap_err(), code, "{what}");
        assert!(last_error().starts_with("tmnet_segment_box: "), "{what}: {}", last_error());
        assert_eq!(reconstruct_box(e, &img, &b, st, None).unwrap_err(), code, "{what}");
        assert!(last_error().starts_with("tmnet_engine_reconstruct_box: "), "{what}: {}", last_error());
    }
    assert_eq!(segment_box(&img, Some(&rect), None, w * h - 1).unwrap_err(), tmnet_result::BufferTooSmall);
    assert_eq!(segment_box(&img, None, None, w * h).unwrap_err(), tmnet_result::NullArgument);
    assert_eq!(reconstruct_box(e, &img, &rect, None, Some(&raw)).unwrap_err(), tmnet_result::InvalidOptions);
    // Safety: NULL pointers are refused without being dereferenced.
    unsafe {
        assert_eq!(tmnet_segment_box(&img, &rect, ptr::null(), 0, ptr::null_mut(), w * h), tmnet_result::NullArgument);
        assert_eq!(tmnet_engine_reconstruct_box(e, &img, ptr::null(), ptr::null(), 0, ptr::null(), ptr::null(), &mut ptr::null_mut()), tmnet_result::NullArgument);
        assert_eq!(tmnet_engine_free(e), tmnet_result::Ok);
    }
}

#[test]
fn options_map_to_the_engine() {
    let (w, h) = (40, 40);
    let px = image(w, h);
    let e = new_engine(model(), Some(&engine_options(1, None))).unwrap();
    let engine = Engine::new(
        Weights::from_bytes(model()).unwrap(),
        EngineOptions {
            isa: None,
            threads: 1,
            clock: None,
            ..Default::default()
        },
    )
    .unwrap();
    type Set = Box<dyn Fn(&mut tmnet_reconstruct_options)>;
    let cases: Vec<(Set, ReconstructOptions)> = vec![
        (
            Box::new(|o| o.stages = 1),
            ReconstructOptions {
                stages: Some(1),
                ..Default::default()
            },
        ),
        (
            Box::new(|o| o.stages = 2),
            ReconstructOptions {
                stages: Some(2),
                ..Default::default()
            },
        ),
        (
            Box::new(|o| o.prune = 0),
            ReconstructOptions {
                prune: false,
                ..Default::default()
            },
        ),
        (
            Box::new(|o| o.tau1 = 0.3),
            ReconstructOptions {
                tau: Some([0.3, 0.05]),
                ..Default::default()
            },
        ),
        (
            Box::new(|o| o.min_samples_per_face = 2),
            ReconstructOptions {
                min_samples_per_face: 2,
                ..Default::default()
            },
        ),
    ];
    for (i, (set, opts)) in cases.iter().enumerate() {
        let mut ro = reconstruct_options();
        ro.num_samples = 400;
        set(&mut ro);
        let opts = ReconstructOptions {
            num_samples: Some(400),
            ..opts.clone()
        };
        let m = reconstruct(e, &c_image(&px, w, h), Some(&ro)).unwrap();
        let rec = engine.reconstruct(&framed(&engine, &px, w, h).view(), &opts).unwrap();
        let (mut nf, mut nv) = (0, 0);
        // Safety: live mesh, valid outputs.
        unsafe {
            tmnet_mesh_face_count(m, &mut nf);
            tmnet_mesh_vertex_count(m, &mut nv);
            assert_eq!(tmnet_mesh_free(m), tmnet_result::Ok);
        }
        assert_eq!((nv, nf), (rec.mesh.vertex_count(), rec.mesh.face_count()), "case {i}");
    }
    // NULL options = the defaults.
    let m = reconstruct(e, &c_image(&px, w, h), None).unwrap();
    let rec = engine
        .reconstruct(&framed(&engine, &px, w, h).view(), &ReconstructOptions::default())
        .unwrap();
    let mut nf = 0;
    // Safety: live handles, valid output.
    unsafe {
        tmnet_mesh_face_count(m, &mut nf);
        tmnet_mesh_free(m);
        tmnet_engine_free(e);
    }
    assert_eq!(nf, rec.mesh.face_count());
}

#[test]
fn every_weights_error_has_its_code() {
    let cases: Vec<(&str, Vec<u8>, tmnet_result)> = vec![
        (
            "missing tensor",
            rewritten("refine.l4.bias", None, None),
            tmnet_result::MissingTensor,
        ),
        (
            "wrong shape",
            rewritten("", Some(("deform1.l1.weight", vec![32, 34])), None),
            tmnet_result::ShapeMismatch,
        ),
        (
            "bad arch",
            rewritten("", None, Some(("arch", MetaValue::Str("tmnet-xyz".into())))),
            tmnet_result::Config,
        ),
        ("truncated header", model()[..10].to_vec(), tmnet_result::Format),
        ("truncated file", model()[..model().len() - 8].to_vec(), tmnet_result::Checksum),
    ];
    for (what, bytes, code) in cases {
        assert_eq!(new_engine(&bytes, None).unwrap_err(), code, "{what}");
        let msg = last_error();
        assert!(msg.starts_with("tmnet_engine_new_from_memory: "), "{what}: {msg}");
        if code == tmnet_result::MissingTensor {
            assert!(msg.contains("refine.l4.bias"), "the message names the tensor: {msg}");
        }
    }
    let dir = std::env::temp_dir().join(format!("tmnet-capi-ffi-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bad.tmw");
    std::fs::write(&p, rewritten("deform2.l2.weight", None, None)).unwrap();
    let cp = CString::new(p.to_str().unwrap()).unwrap();
    let mut e = ptr::null_mut();
    // Safety: valid string and output.
    let r = unsafe { tmnet_engine_new_from_path(cp.as_ptr(), ptr::null(), &mut e) };
    assert_eq!(r, tmnet_result::MissingTensor);
    assert!(e.is_null());
    assert!(last_error().contains("bad.tmw"), "the message names the file: {}", last_error());
    std::fs::write(&p, model()).unwrap();
    // Safety: as above.
    let r = unsafe { tmnet_engine_new_from_path(cp.as_ptr(), ptr::null(), &mut e) };
    assert_eq!(r, tmnet_result::Ok);
    assert_eq!(last_error(), "");
    // Safety: live engine.
    assert_eq!(unsafe { tmnet_engine_free(e) }, tmnet_result::Ok);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unavailable_isa_is_an_option_error() {
    let missing = [Isa::Avx512, Isa::Avx2, Isa::Neon, Isa::Simd128]
        .into_iter()
        .find(|i| !i.is_available());
    if let Some(isa) = missing {
        let name = CString::new(isa.name()).unwrap();
        assert_eq!(
            new_engine(model(), Some(&engine_options(0, Some(name.as_c_str())))).unwrap_err(),
            tmnet_result::InvalidOptions
        );
    }
    let upper = CString::new(" GENERIC ").unwrap();
    let e = new_engine(model(), Some(&engine_options(0, Some(upper.as_c_str())))).unwrap();
    // Safety: live engine.
    assert_eq!(unsafe { tmnet_engine_free(e) }, tmnet_result::Ok);
}

#[test]
fn result_codes_are_stable() {
    let expected = [
        (tmnet_result::Ok, 0),
        (tmnet_result::NullArgument, 1),
        (tmnet_result::InvalidArgument, 2),
        (tmnet_result::InvalidHandle, 3),
        (tmnet_result::BufferTooSmall, 4),
        (tmnet_result::Io, 5),
        (tmnet_result::Panic, 6),
        (tmnet_result::Format, 100),
        (tmnet_result::UnsupportedVersion, 101),
        (tmnet_result::Checksum, 102),
        (tmnet_result::MissingTensor, 103),
        (tmnet_result::ShapeMismatch, 104),
        (tmnet_result::Config, 105),
        (tmnet_result::InvalidImage, 106),
        (tmnet_result::InvalidOptions, 107),
        (tmnet_result::InvalidPoints, 108),
        (tmnet_result::DegenerateMesh, 109),
        (tmnet_result::LimitExceeded, 110),
        (tmnet_result::InvalidMask, 111),
        (tmnet_result::InvalidPrompt, 112),
        (tmnet_result::OutOfMemory, 113),
        (tmnet_result::Other, 199),
    ];
    assert_eq!(expected.len(), tmnet_result::all().len());
    for (r, v) in expected {
        assert_eq!(r as i32, v);
        // Safety: the function returns a static NUL-terminated string.
        let msg = unsafe { CStr::from_ptr(tmnet_result_message(v)) }.to_str().unwrap();
        assert!(!msg.is_empty() && msg != "unknown result code", "{r:?}");
    }
    // Safety: as above.
    let unknown = unsafe { CStr::from_ptr(tmnet_result_message(57)) };
    assert_eq!(unknown.to_str().unwrap(), "unknown result code");
    // Safety: static string.
    let version = unsafe { CStr::from_ptr(tmnet_version()) };
    assert_eq!(version.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
}

#[test]
fn free_during_a_call_on_another_thread_is_safe() {
    let (w, h) = (64, 64);
    let px = image(w, h);
    for _ in 0..3 {
        let e = new_engine(model(), Some(&engine_options(1, None))).unwrap() as usize;
        let px2 = px.clone();
        let t = std::thread::spawn(move || {
            let mut ro = reconstruct_options();
            ro.num_samples = 3000;
            match reconstruct(e as *const tmnet_engine, &c_image(&px2, w, h), Some(&ro)) {
                Ok(m) => {
                    let mut nf = 0;
                    // Safety: live mesh.
                    unsafe {
                        assert_eq!(tmnet_mesh_face_count(m, &mut nf), tmnet_result::Ok);
                        tmnet_mesh_free(m);
                    }
                    assert!(nf > 0);
                }
                Err(r) => assert_eq!(r, tmnet_result::InvalidHandle),
            }
        });
        // Safety: `e` is a live engine (freed exactly once here).
        assert_eq!(unsafe { tmnet_engine_free(e as *mut tmnet_engine) }, tmnet_result::Ok);
        t.join().unwrap();
        // Safety: a freed handle is refused without being dereferenced.
        assert_eq!(unsafe { tmnet_engine_free(e as *mut tmnet_engine) }, tmnet_result::InvalidHandle);
    }
}

#[test]
fn failures_leave_outputs_untouched() {
    let (w, h) = (32, 32);
    let px = image(w, h);
    let e = new_engine(model(), Some(&engine_options(1, None))).unwrap();
    let mut ro = reconstruct_options();
    ro.num_samples = 300;
    let m = reconstruct(e, &c_image(&px, w, h), Some(&ro)).unwrap();
    // Safety: live handles; every buffer is as long as the length passed.
    unsafe {
        let mut nv = 0;
        tmnet_mesh_vertex_count(m, &mut nv);
        let mut buf = vec![-7.0f32; 3 * nv];
        let mut written = 12345usize;
        assert_eq!(
            tmnet_mesh_copy_positions(m, buf.as_mut_ptr(), 3 * nv - 1, &mut written),
            tmnet_result::BufferTooSmall
        );
        assert!(buf.iter().all(|&v| v == -7.0) && written == 12345);
        assert!(last_error().contains(&format!("the mesh has {}", 3 * nv)), "{}", last_error());
        let mut size = 0;
        tmnet_mesh_write_size(m, TMNET_MESH_FORMAT_PLY, &mut size);
        let mut bytes = vec![9u8; size];
        assert_eq!(
            tmnet_mesh_write_buffer(m, TMNET_MESH_FORMAT_PLY, bytes.as_mut_ptr(), size - 1, &mut written),
            tmnet_result::BufferTooSmall
        );
        assert!(bytes.iter().all(|&b| b == 9) && written == 12345);
        // Misaligned output pointer.
        let mut raw = [0u8; 16];
        let mis = raw.as_mut_ptr().add(1).cast::<usize>();
        assert_eq!(tmnet_mesh_vertex_count(m, mis), tmnet_result::InvalidArgument);
        assert_eq!(raw, [0u8; 16]);
        // Uninitialised options are refused.
        let mut bad = ro;
        bad.struct_size = 0;
        assert_eq!(
            reconstruct(e, &c_image(&px, w, h), Some(&bad)).unwrap_err(),
            tmnet_result::InvalidArgument
        );
        assert!(last_error().contains("tmnet_reconstruct_options_default"), "{}", last_error());
        // Wrong kinds.
        assert_eq!(
            tmnet_mesh_vertex_count(e.cast::<tmnet_mesh>(), &mut nv),
            tmnet_result::InvalidHandle
        );
        assert_eq!(tmnet_engine_free(m.cast::<tmnet_engine>()), tmnet_result::InvalidHandle);
        assert_eq!(tmnet_mesh_free(m), tmnet_result::Ok);
        assert_eq!(tmnet_engine_free(e), tmnet_result::Ok);
    }
}

#[test]
fn last_errors_are_per_thread() {
    // Safety: NULL is refused.
    let r = unsafe { tmnet_mesh_vertex_count(ptr::null(), ptr::null_mut()) };
    assert_eq!(r, tmnet_result::NullArgument);
    let here = last_error();
    assert!(here.starts_with("tmnet_mesh_vertex_count: argument 'mesh' is NULL"), "{here}");
    std::thread::spawn(|| {
        assert_eq!(tmnet_last_error_length(), 0);
        // Safety: NULL is refused.
        assert_eq!(unsafe { tmnet_engine_options_default(ptr::null_mut()) }, tmnet_result::NullArgument);
        assert!(last_error().starts_with("tmnet_engine_options_default"));
    })
    .join()
    .unwrap();
    assert_eq!(last_error(), here);
}
