//! `Engine` is `Send + Sync`: one engine shared by 2 to 8 threads (each also running the kernels on
//! one or two worker threads) gives bit-identical results to the same jobs run one after another.

mod common;

use std::sync::Barrier;

use common::{tiny_model, Tiny};
use tmnet_lite::{Engine, EngineOptions, ImageView, ReconstructOptions, Reconstruction, Weights};

fn assert_send_sync<T: Send + Sync>() {}

const SIZE: usize = 48;

fn image(k: u64) -> Vec<u8> {
    let mut px = vec![0u8; SIZE * SIZE * 4];
    let (x0, y0) = (4 + (k as usize * 3) % 12, 6 + (k as usize * 5) % 10);
    for y in y0..y0 + 24 {
        for x in x0..x0 + 20 {
            let i = (y * SIZE + x) * 4;
            px[i..i + 4].copy_from_slice(&[(100 + 20 * k) as u8, (x * 5) as u8, (y * 5) as u8, 255]);
        }
    }
    px
}

/// Position bits, faces, template-position bits, face stages, face-error bits.
type Fingerprint = (Vec<u32>, Vec<[u32; 3]>, Vec<u32>, Vec<u8>, Vec<u32>);

/// The bits of everything a reconstruction returns (except the timings).
fn fingerprint(r: &Reconstruction) -> Fingerprint {
    (
        r.mesh.positions.iter().flatten().map(|v| v.to_bits()).collect(),
        r.mesh.faces.clone(),
        r.template_positions.iter().flatten().map(|v| v.to_bits()).collect(),
        r.face_stage.clone(),
        r.face_errors.iter().flatten().map(|v| v.to_bits()).collect(),
    )
}

fn job(e: &Engine<'_>, k: u64) -> Reconstruction {
    let px = image(k % 4);
    let opts = ReconstructOptions { seed: k, keep_stages: k.is_multiple_of(2), ..Default::default() };
    e.reconstruct(&ImageView::rgba(&px, SIZE, SIZE), &opts).unwrap()
}

#[test]
fn parallel_reconstructions_from_2_to_8_threads_equal_the_serial_ones() {
    assert_send_sync::<Engine<'static>>();
    assert_send_sync::<Weights<'static>>();
    let bytes = tiny_model(&Tiny { embedded_template: None, ..Tiny::default() });
    const JOBS: u64 = 16;
    for kernel_threads in [1, 2] {
        let e = Engine::new(Weights::from_bytes(&bytes).unwrap(), EngineOptions { threads: kernel_threads, ..Default::default() }).unwrap();
        let serial: Vec<_> = (0..JOBS).map(|k| fingerprint(&job(&e, k))).collect();
        assert!(serial.iter().any(|s| s.3.iter().any(|&st| st != 0)), "the test model should prune something");
        for threads in 2..=8usize {
            let barrier = Barrier::new(threads);
            let mut got: Vec<(u64, _)> = std::thread::scope(|sc| {
                let hs: Vec<_> = (0..threads)
                    .map(|t| {
                        let (e, barrier) = (&e, &barrier);
                        sc.spawn(move || {
                            barrier.wait();
                            (t as u64..JOBS).step_by(threads).map(|k| (k, fingerprint(&job(e, k)))).collect::<Vec<_>>()
                        })
                    })
                    .collect();
                hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
            });
            got.sort_by_key(|(k, _)| *k);
            assert_eq!(got.len(), JOBS as usize);
            for (k, fp) in got {
                assert!(fp == serial[k as usize], "job {k} differs with {threads} threads ({kernel_threads} kernel threads each)");
            }
        }
    }
}

#[test]
fn an_engine_over_owned_bytes_moves_to_another_thread() {
    // The sphere template: on the 80-face embedded one this random model's flat estimates remove
    // every face (a DegenerateMesh error).
    let bytes = tiny_model(&Tiny { embedded_template: None, ..Tiny::default() });
    let e = Engine::new(Weights::from_vec(bytes).unwrap(), common::engine_opts()).unwrap();
    let here = fingerprint(&job(&e, 3));
    let there = std::thread::spawn(move || fingerprint(&job(&e, 3))).join().unwrap();
    assert!(here == there);
}

