//! Link check of the engine without `std`: a bare-metal binary for `thumbv7em-none-eabihf` with a
//! panic handler and a bump allocator over a static buffer, whose entry point parses a model from a
//! byte slice, builds an [`Engine`], frames an image and reconstructs a mesh. It is never run (the
//! buffers are empty, so `Weights::from_bytes` fails at run time); what matters is that it links:
//! every path it reaches (the weights reader, the kernels, the pipeline, topology, framing, the OBJ
//! writer) is compiled for a target that has no `std` at all. The slices go through
//! `core::hint::black_box`, so the optimiser cannot prove the calls away.
#![no_std]
#![no_main]

extern crate alloc;

use core::alloc::{GlobalAlloc, Layout};
use core::cell::UnsafeCell;
use core::hint::black_box;
use core::panic::PanicInfo;
use core::sync::atomic::{AtomicUsize, Ordering};

use tmnet_lite::framing::{self, FramingOptions};
use tmnet_lite::{Engine, EngineOptions, ImageView, ReconstructOptions, Weights};

/// Heap size: what a small model and one reconstruction would need on a device with external RAM.
const HEAP_SIZE: usize = 8 << 20;

#[repr(C, align(16))]
struct Heap(UnsafeCell<[u8; HEAP_SIZE]>);

// Safety: the heap's bytes are only handed out by `Bump::alloc`, each range to one caller.
unsafe impl Sync for Heap {}

static HEAP: Heap = Heap(UnsafeCell::new([0; HEAP_SIZE]));

/// A bump allocator: allocations move a cursor through `HEAP`; nothing is ever freed.
struct Bump {
    next: AtomicUsize,
}

// Safety: every returned block lies inside `HEAP`, is aligned as `layout` asks, and no two
// blocks overlap (the cursor only moves forward, by compare-and-swap).
unsafe impl GlobalAlloc for Bump {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let base = HEAP.0.get() as usize;
        let mut cur = self.next.load(Ordering::Relaxed);
        loop {
            let start = (base + cur).next_multiple_of(layout.align()) - base;
            let Some(end) = start.checked_add(layout.size()).filter(|&e| e <= HEAP_SIZE) else {
                return core::ptr::null_mut();
            };
            match self.next.compare_exchange_weak(cur, end, Ordering::Relaxed, Ordering::Relaxed) {
                // Safety: `start..end` is inside the heap buffer.
                Ok(_) => return unsafe { HEAP.0.get().cast::<u8>().add(start) },
                Err(seen) => cur = seen,
            }
        }
    }

    unsafe fn dealloc(&self, _ptr: *mut u8, _layout: Layout) {}
}

#[global_allocator]
static ALLOCATOR: Bump = Bump { next: AtomicUsize::new(0) };

#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    loop {
        core::hint::spin_loop();
    }
}

/// Where a device would put the model (e.g. copied from flash) and the camera frame.
static MODEL: [u8; 0] = [];
static PIXELS: [u8; 0] = [];

/// The entry point (`_start` is the linker's default entry symbol, so nothing is garbage-collected).
#[no_mangle]
pub extern "C" fn _start() -> ! {
    let bytes: &[u8] = black_box(&MODEL[..]);
    let (w, h) = black_box((0usize, 0usize));
    let pixels: &[u8] = black_box(&PIXELS[..]);
    let faces = Weights::from_bytes(bytes)
        .and_then(|weights| Engine::new(weights, EngineOptions::default()))
        .and_then(|engine| {
            let framed = framing::frame(&ImageView::rgba(pixels, w, h), None, &FramingOptions::for_model(engine.config()))?;
            let rec = engine.reconstruct(&framed.view(), &ReconstructOptions::default())?;
            Ok((rec.mesh.face_count(), tmnet_lite::mesh::obj::write(&rec.mesh).len()))
        });
    black_box(&faces);
    loop {
        core::hint::spin_loop();
    }
}
