//! `tmnet_mesh`: the result of one reconstruction (the mesh, its timings, counts and ISA).

use std::io::Write as _;
use std::os::raw::c_char;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use tmnet_lite::framing::MaskSource;
use tmnet_lite::mesh::{obj, ply};
use tmnet_lite::{Mesh, Reconstruction};

use crate::engine::isa_cname;
use crate::ffi::{self, invalid, Failure, FfiResult};
use crate::handle::{self, Handle, Kind};
use crate::result::tmnet_result;

/// The result of one reconstruction: a triangle mesh (vertex positions and 0-based triangles; faces
/// removed by pruning and vertices no face uses are already dropped), per-stage timings, counts and
/// the instruction set used. Made by `tmnet_engine_reconstruct`, released by `tmnet_mesh_free`.
///
/// A mesh is immutable: any number of threads may read one mesh at the same time.
pub struct tmnet_mesh {
    rec: Reconstruction,
    /// Where the framing's silhouette came from; `None` when the image was not framed.
    mask_source: Option<MaskSource>,
}

impl tmnet_mesh {
    pub(crate) fn new(rec: Reconstruction, mask_source: Option<MaskSource>) -> Self {
        tmnet_mesh { rec, mask_source }
    }
}

impl Handle for tmnet_mesh {
    const KIND: Kind = Kind::Mesh;
    const NAME: &'static str = "tmnet_mesh";
}

/// A mesh file format (one of the `TMNET_MESH_FORMAT_*` values).
pub type tmnet_mesh_format = u32;
/// Wavefront OBJ text: `v x y z` lines then `f i j k` lines (1-based).
pub const TMNET_MESH_FORMAT_OBJ: tmnet_mesh_format = 0;
/// Stanford PLY, binary little-endian: `float x, y, z` vertices, `list uchar int` faces.
pub const TMNET_MESH_FORMAT_PLY: tmnet_mesh_format = 1;
/// Stanford PLY, ASCII, with the same elements as `TMNET_MESH_FORMAT_PLY`.
pub const TMNET_MESH_FORMAT_PLY_ASCII: tmnet_mesh_format = 2;

/// Where the silhouette of a framed image came from (one of the `TMNET_MASK_SOURCE_*` values).
pub type tmnet_mask_source = u32;
/// The image was not framed (`tmnet_framing_options.frame = 0`).
pub const TMNET_MASK_SOURCE_UNFRAMED: tmnet_mask_source = 0;
/// The mask given to `tmnet_engine_reconstruct_framed`.
pub const TMNET_MASK_SOURCE_GIVEN: tmnet_mask_source = 1;
/// The image's alpha channel (some pixel is not opaque).
pub const TMNET_MASK_SOURCE_ALPHA: tmnet_mask_source = 2;
/// Estimated from the colour of the image border (no mask, an opaque image): unreliable on
/// cluttered photos; give a mask or an image with transparency for a reliable result.
pub const TMNET_MASK_SOURCE_BORDER_ESTIMATE: tmnet_mask_source = 3;
/// The border estimate found no object, or almost only object: the whole image was used.
pub const TMNET_MASK_SOURCE_WHOLE_IMAGE: tmnet_mask_source = 4;
/// Cut out of the image inside the box given to `tmnet_engine_reconstruct_box` (GrabCut).
pub const TMNET_MASK_SOURCE_BOX: tmnet_mask_source = 5;

/// Milliseconds spent in each step of a reconstruction (zeros for steps that did not run).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct tmnet_timings {
    /// Preprocessing and the image encoder.
    pub encoder_ms: f64,
    /// Stage-1 deformation.
    pub deform1_ms: f64,
    /// Stage-1 surface sampling.
    pub sample1_ms: f64,
    /// Stage-1 error estimation.
    pub estimate1_ms: f64,
    /// Stage-1 pruning and cleanup.
    pub prune1_ms: f64,
    /// Stage-2 deformation.
    pub deform2_ms: f64,
    /// Stage-2 surface sampling.
    pub sample2_ms: f64,
    /// Stage-2 error estimation.
    pub estimate2_ms: f64,
    /// Stage-2 pruning and cleanup.
    pub prune2_ms: f64,
    /// Stage-3 boundary refinement.
    pub refine_ms: f64,
    /// The whole reconstruction.
    pub total_ms: f64,
}

/// Counts describing a reconstruction.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct tmnet_stats {
    /// Stages that ran (1..=3).
    pub stages: usize,
    /// Faces removed at stage 1 (threshold and cleanup).
    pub pruned1: usize,
    /// Faces removed at stage 2.
    pub pruned2: usize,
    /// Open-boundary vertices moved by the stage-3 refinement.
    pub refined_vertices: usize,
}

fn mesh_of(m: &tmnet_mesh) -> &Mesh {
    &m.rec.mesh
}

/// Release a mesh. NULL is a no-op (`TMNET_RESULT_OK`). A pointer that is not a live mesh (freed
/// already, never returned by this library, an engine) is `TMNET_RESULT_INVALID_HANDLE` and is not
/// touched. Pointers from `tmnet_mesh_positions` / `tmnet_mesh_indices` dangle afterwards.
///
/// Thread safety: may be called from any thread; a call running on another thread with this mesh
/// finishes normally.
///
/// # Safety
///
/// `mesh` must be NULL or a pointer value (live or not) that this library returned. Any other
/// pointer value is also refused without being dereferenced.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_free(mesh: *mut tmnet_mesh) -> tmnet_result {
    ffi::guard("tmnet_mesh_free", || handle::release(mesh, "mesh"))
}

/// Write the number of vertices to `*out_count`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_count` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_vertex_count(mesh: *const tmnet_mesh, out_count: *mut usize) -> tmnet_result {
    ffi::guard("tmnet_mesh_vertex_count", || {
        let m = handle::acquire(mesh, "mesh")?;
        let out = ffi::out_ptr(out_count, "out_count")?;
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(mesh_of(&m).vertex_count()) };
        Ok(())
    })
}

/// Write the number of triangles to `*out_count`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_count` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_face_count(mesh: *const tmnet_mesh, out_count: *mut usize) -> tmnet_result {
    ffi::guard("tmnet_mesh_face_count", || {
        let m = handle::acquire(mesh, "mesh")?;
        let out = ffi::out_ptr(out_count, "out_count")?;
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(mesh_of(&m).face_count()) };
        Ok(())
    })
}

/// Borrow the vertex positions: `*out_data` gets a pointer to `x0 y0 z0 x1 y1 z1 ...` and `*out_len`
/// the number of floats (3 x vertex count). The data belongs to the mesh and stays valid, unchanged,
/// until `tmnet_mesh_free`; do not write or free it. For an empty mesh `*out_data` is NULL and
/// `*out_len` 0.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_data` and `out_len` must each be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_positions(mesh: *const tmnet_mesh, out_data: *mut *const f32, out_len: *mut usize) -> tmnet_result {
    ffi::guard("tmnet_mesh_positions", || {
        let m = handle::acquire(mesh, "mesh")?;
        let data = ffi::out_ptr(out_data, "out_data")?;
        let len = ffi::out_ptr(out_len, "out_len")?;
        let p = &mesh_of(&m).positions;
        let ptr = if p.is_empty() { std::ptr::null() } else { p.as_ptr().cast::<f32>() };
        // Safety: both checked non-NULL and aligned; writable by the caller's contract. The
        // pointer stays valid while the registry holds the mesh (until tmnet_mesh_free).
        unsafe {
            data.write(ptr);
            len.write(p.len() * 3);
        }
        Ok(())
    })
}

/// Borrow the triangles: `*out_data` gets a pointer to `a0 b0 c0 a1 b1 c1 ...` (0-based vertex
/// indices into the positions) and `*out_len` the number of indices (3 x face
/// count). Valid, unchanged, until `tmnet_mesh_free`; do not write or free it. For a mesh with no
/// faces `*out_data` is NULL and `*out_len` 0.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_data` and `out_len` must each be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_indices(mesh: *const tmnet_mesh, out_data: *mut *const u32, out_len: *mut usize) -> tmnet_result {
    ffi::guard("tmnet_mesh_indices", || {
        let m = handle::acquire(mesh, "mesh")?;
        let data = ffi::out_ptr(out_data, "out_data")?;
        let len = ffi::out_ptr(out_len, "out_len")?;
        let f = &mesh_of(&m).faces;
        let ptr = if f.is_empty() { std::ptr::null() } else { f.as_ptr().cast::<u32>() };
        // Safety: as in tmnet_mesh_positions.
        unsafe {
            data.write(ptr);
            len.write(f.len() * 3);
        }
        Ok(())
    })
}

/// Copy `n` elements into a caller buffer of `cap`, or fail without writing.
///
/// # Safety
///
/// `dst` must be valid for writes of `cap` elements.
unsafe fn copy_out<T: Copy>(src: &[T], dst: *mut T, cap: usize, written: *mut usize, what: &str) -> FfiResult {
    if cap < src.len() {
        return Err(Failure::new(
            tmnet_result::BufferTooSmall,
            format!("the buffer holds {cap} {what}, the mesh has {}", src.len()),
        ));
    }
    // Safety: `dst` holds at least `src.len()` elements (checked above, caller's contract) and is
    // caller memory, which cannot overlap the mesh's own storage; `written` was checked.
    unsafe {
        std::ptr::copy_nonoverlapping(src.as_ptr(), dst, src.len());
        written.write(src.len());
    }
    Ok(())
}

/// Copy the vertex positions (`x y z` per vertex, 3 x vertex count floats) into `dst`, which holds
/// `dst_len` floats, and write the number of floats copied to `*out_written`. If `dst_len` is less
/// than 3 x `tmnet_mesh_vertex_count`, the result is `TMNET_RESULT_BUFFER_TOO_SMALL` and nothing
/// is written.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `dst` must be NULL or valid for writes of `dst_len` floats; `out_written` NULL or valid for one
/// write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_copy_positions(
    mesh: *const tmnet_mesh,
    dst: *mut f32,
    dst_len: usize,
    out_written: *mut usize,
) -> tmnet_result {
    ffi::guard("tmnet_mesh_copy_positions", || {
        let m = handle::acquire(mesh, "mesh")?;
        let dst = ffi::out_ptr(dst, "dst")?;
        let written = ffi::out_ptr(out_written, "out_written")?;
        let p = &mesh_of(&m).positions;
        // Safety: [f32; 3] is three contiguous f32, so the positions are 3 x len floats.
        let flat = unsafe { std::slice::from_raw_parts(p.as_ptr().cast::<f32>(), p.len() * 3) };
        // Safety: forwarded contract.
        unsafe { copy_out(flat, dst, dst_len, written, "floats") }
    })
}

/// Copy the triangles (3 x face count 0-based `uint32_t` indices) into `dst`, which holds `dst_len`
/// indices, and write the number copied to `*out_written`. If `dst_len` is less than 3 x
/// `tmnet_mesh_face_count`, the result is `TMNET_RESULT_BUFFER_TOO_SMALL` and nothing is written.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `dst` must be NULL or valid for writes of `dst_len` indices; `out_written` NULL or valid for one
/// write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_copy_indices(
    mesh: *const tmnet_mesh,
    dst: *mut u32,
    dst_len: usize,
    out_written: *mut usize,
) -> tmnet_result {
    ffi::guard("tmnet_mesh_copy_indices", || {
        let m = handle::acquire(mesh, "mesh")?;
        let dst = ffi::out_ptr(dst, "dst")?;
        let written = ffi::out_ptr(out_written, "out_written")?;
        let f = &mesh_of(&m).faces;
        // Safety: [u32; 3] is three contiguous u32.
        let flat = unsafe { std::slice::from_raw_parts(f.as_ptr().cast::<u32>(), f.len() * 3) };
        // Safety: forwarded contract.
        unsafe { copy_out(flat, dst, dst_len, written, "indices") }
    })
}

/// Write the per-step timings of the reconstruction to `*out_timings`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_timings` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_timings(mesh: *const tmnet_mesh, out_timings: *mut tmnet_timings) -> tmnet_result {
    ffi::guard("tmnet_mesh_timings", || {
        let m = handle::acquire(mesh, "mesh")?;
        let out = ffi::out_ptr(out_timings, "out_timings")?;
        let t = &m.rec.timings;
        let c = tmnet_timings {
            encoder_ms: t.encoder_ms,
            deform1_ms: t.deform1_ms,
            sample1_ms: t.sample1_ms,
            estimate1_ms: t.estimate1_ms,
            prune1_ms: t.prune1_ms,
            deform2_ms: t.deform2_ms,
            sample2_ms: t.sample2_ms,
            estimate2_ms: t.estimate2_ms,
            prune2_ms: t.prune2_ms,
            refine_ms: t.refine_ms,
            total_ms: t.total_ms,
        };
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(c) };
        Ok(())
    })
}

/// Write the counts of the reconstruction (stages run, faces pruned, vertices refined) to
/// `*out_stats`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_stats` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_stats(mesh: *const tmnet_mesh, out_stats: *mut tmnet_stats) -> tmnet_result {
    ffi::guard("tmnet_mesh_stats", || {
        let m = handle::acquire(mesh, "mesh")?;
        let out = ffi::out_ptr(out_stats, "out_stats")?;
        let s = &m.rec.stats;
        let c = tmnet_stats {
            stages: s.stages,
            pruned1: s.pruned1,
            pruned2: s.pruned2,
            refined_vertices: s.refined_vertices,
        };
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(c) };
        Ok(())
    })
}

/// Write the name of the instruction set the reconstruction ran with ("generic", "avx2", "avx512",
/// "neon") to `*out_name`: a static string, never freed.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_name` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_isa_name(mesh: *const tmnet_mesh, out_name: *mut *const c_char) -> tmnet_result {
    ffi::guard("tmnet_mesh_isa_name", || {
        let m = handle::acquire(mesh, "mesh")?;
        let out = ffi::out_ptr(out_name, "out_name")?;
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(isa_cname(m.rec.isa).as_ptr()) };
        Ok(())
    })
}

/// Write where the framing's silhouette came from (a `TMNET_MASK_SOURCE_*` value) to
/// `*out_source`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_source` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_mask_source(mesh: *const tmnet_mesh, out_source: *mut tmnet_mask_source) -> tmnet_result {
    ffi::guard("tmnet_mesh_mask_source", || {
        let m = handle::acquire(mesh, "mesh")?;
        let out = ffi::out_ptr(out_source, "out_source")?;
        let v = match m.mask_source {
            None => TMNET_MASK_SOURCE_UNFRAMED,
            Some(MaskSource::Given) => TMNET_MASK_SOURCE_GIVEN,
            Some(MaskSource::Alpha) => TMNET_MASK_SOURCE_ALPHA,
            Some(MaskSource::BorderEstimate) => TMNET_MASK_SOURCE_BORDER_ESTIMATE,
            Some(MaskSource::None) => TMNET_MASK_SOURCE_WHOLE_IMAGE,
            Some(MaskSource::Box) => TMNET_MASK_SOURCE_BOX,
        };
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(v) };
        Ok(())
    })
}

fn encode(mesh: &Mesh, format: tmnet_mesh_format) -> FfiResult<Vec<u8>> {
    let write: fn(&Mesh) -> tmnet_lite::Result<Vec<u8>> = match format {
        TMNET_MESH_FORMAT_OBJ => obj::try_write,
        TMNET_MESH_FORMAT_PLY => ply::try_write_binary,
        TMNET_MESH_FORMAT_PLY_ASCII => ply::try_write_ascii,
        other => {
            return Err(invalid(format!(
                "format {other} is not a tmnet_mesh_format (OBJ = 0, PLY = 1, PLY_ASCII = 2)"
            )))
        }
    };
    mesh.validate()?;
    Ok(write(mesh)?)
}

/// Write the size in bytes of the mesh encoded as `format` to `*out_size` (the `dst_len`
/// `tmnet_mesh_write_buffer` needs). The mesh is encoded to measure it.
///
/// Errors: `INVALID_ARGUMENT` (unknown format), `DEGENERATE_MESH`, `OUT_OF_MEMORY` (the encoding
/// could not be allocated).
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `out_size` must be NULL or valid for one write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_write_size(mesh: *const tmnet_mesh, format: tmnet_mesh_format, out_size: *mut usize) -> tmnet_result {
    ffi::guard("tmnet_mesh_write_size", || {
        let m = handle::acquire(mesh, "mesh")?;
        let out = ffi::out_ptr(out_size, "out_size")?;
        let bytes = encode(mesh_of(&m), format)?;
        // Safety: checked non-NULL and aligned; writable by the caller's contract.
        unsafe { out.write(bytes.len()) };
        Ok(())
    })
}

/// Encode the mesh as `format` into `dst` (`dst_len` bytes; no NUL is appended to OBJ text) and
/// write the number of bytes to `*out_written`. If `dst_len` is less than
/// `tmnet_mesh_write_size`, the result is `TMNET_RESULT_BUFFER_TOO_SMALL` and nothing is written.
///
/// Errors: `INVALID_ARGUMENT` (unknown format), `DEGENERATE_MESH`, `BUFFER_TOO_SMALL`,
/// `OUT_OF_MEMORY`.
///
/// Thread safety: may be called from any thread, concurrently with any other call.
///
/// # Safety
///
/// `dst` must be NULL or valid for writes of `dst_len` bytes; `out_written` NULL or valid for one
/// write.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_write_buffer(
    mesh: *const tmnet_mesh,
    format: tmnet_mesh_format,
    dst: *mut u8,
    dst_len: usize,
    out_written: *mut usize,
) -> tmnet_result {
    ffi::guard("tmnet_mesh_write_buffer", || {
        let m = handle::acquire(mesh, "mesh")?;
        let dst = ffi::out_ptr(dst, "dst")?;
        let written = ffi::out_ptr(out_written, "out_written")?;
        let bytes = encode(mesh_of(&m), format)?;
        // Safety: forwarded contract.
        unsafe { copy_out(&bytes, dst, dst_len, written, "bytes") }
    })
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Write `bytes` to `path` atomically: a new temporary file in the same directory, written and
/// synced, then renamed over `path`. On error the temporary file is removed and `path` untouched.
fn write_atomic(path: &Path, bytes: &[u8]) -> FfiResult {
    let io = |what: &str, e: std::io::Error| Failure::new(tmnet_result::Io, format!("'{}': {what}: {e}", path.display()));
    let name = path
        .file_name()
        .ok_or_else(|| invalid(format!("'{}' does not name a file", path.display())))?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(
        ".tmp-{}-{}",
        std::process::id(),
        TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let tmp = dir.join(tmp_name);
    let result = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| io("cannot create a temporary file in its directory", e))?;
        f.write_all(bytes).map_err(|e| io("write failed", e))?;
        f.sync_all().map_err(|e| io("sync failed", e))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(|e| io("cannot move the finished file into place", e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Encode the mesh as `format` and write it to the file at `path` (NUL-terminated; any bytes on
/// Unix, UTF-8 elsewhere) atomically: the bytes go to a temporary file in the same directory, which
/// is synced and then renamed over `path`, so readers see the old file or the complete new one,
/// never a partial one. On failure `path` is untouched and the temporary file removed.
///
/// Errors: `NULL_ARGUMENT`, `INVALID_HANDLE`, `INVALID_ARGUMENT` (unknown format, empty path or a
/// path that names no file), `DEGENERATE_MESH`, `IO` (the message has the path and the OS error),
/// `OUT_OF_MEMORY` (the encoding could not be allocated).
///
/// Thread safety: may be called from any thread, concurrently with any other call (two calls
/// writing the same path leave one of the two complete files).
///
/// # Safety
///
/// `path` must be NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn tmnet_mesh_write_file(mesh: *const tmnet_mesh, format: tmnet_mesh_format, path: *const c_char) -> tmnet_result {
    ffi::guard("tmnet_mesh_write_file", || {
        let m = handle::acquire(mesh, "mesh")?;
        // Safety: forwarded contract.
        let path = unsafe { ffi::in_path(path, "path")? };
        let bytes = encode(mesh_of(&m), format)?;
        write_atomic(path, &bytes)
    })
}
