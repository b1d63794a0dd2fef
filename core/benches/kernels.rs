//! Kernel throughput: GFLOP/s per ISA for the ResNet-18 convolutions at 224x224 and the MLP head
//! GEMMs, on 1 and 2 threads, next to a measured FMA peak.
//!
//! `cargo bench -p tmnet-lite --bench kernels [-- FILTER...]` (a FILTER keeps the rows whose name
//! contains it; `TMNET_BENCH_SECS` sets the time per row, default 0.4 s; `TMNET_BENCH_THREADS`
//! sets the thread counts, default `1,2`; `TMNET_BENCH_PLAIN=0` skips the rows for the
//! unprepared `conv2d` / `gemm` entry points, and the `[f16 plain]` rows of `conv2d_narrow` on the
//! weights stored as f16; `TMNET_ISA` restricts to one ISA).
//!
//! Convolution GFLOP/s count the direct-convolution FLOPs (2 * MACs), also for Winograd.
//!
//! On x86-64 hosts with AVX512-BF16 the rows named `bf16 ...` put the opt-in bf16 head path next
//! to the f32 one (avx512) in the same run: the per-chunk GEMMs of the default model's heads
//! (latent 512, 256-128-64) and of the authors' (latent 1024, 1027-513-256) at n = 480 points,
//! then a whole head forward over 10 000 points, with the f32 / bf16 time ratios (> 1: bf16 is
//! faster) for the AVX512-BF16 kernel and, where the process may use AMX tiles, the AMX-BF16
//! one. Times are on-CPU per run for 1 thread (the machine is often shared), best wall
//! otherwise.

use std::hint::black_box;
use std::time::{Duration, Instant};

use tmnet_lite::kernels::{self, Act, ConvShape, Ctx, Epilogue, Scratch};
use tmnet_lite::simd::{self, Isa, Simd, SimdOp};
#[cfg(target_arch = "x86_64")]
use tmnet_lite::{config::names, nn, DType, Packing, Precision, Weights, WeightsWriter};

/// On-CPU time of the calling thread in seconds (Linux `schedstat`), if the kernel exposes it.
/// The machine this runs on is often shared, so wall-clock times include waiting for a CPU;
/// on-CPU time does not.
fn thread_cpu_secs() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Timing of one benchmark row.
struct Timing {
    /// Fastest wall-clock run.
    best: f64,
    /// Median wall-clock run.
    median: f64,
    /// Mean on-CPU time of the calling thread per run (meaningful for 1 thread only).
    cpu: Option<f64>,
}

/// Runs `f` until `budget` has passed (at least 3 times after one warm-up).
fn time_it(budget: Duration, mut f: impl FnMut()) -> Timing {
    f();
    let start = Instant::now();
    let cpu0 = thread_cpu_secs();
    let mut times = Vec::new();
    while times.len() < 3 || (start.elapsed() < budget && times.len() < 10_000) {
        let t = Instant::now();
        f();
        times.push(t.elapsed().as_secs_f64());
    }
    let cpu = match (cpu0, thread_cpu_secs()) {
        (Some(a), Some(b)) if b > a => Some((b - a) / times.len() as f64),
        _ => None,
    };
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    Timing { best: times[0], median: times[times.len() / 2], cpu }
}

/// Independent FMA chains (2 per FMA port and latency cycle is plenty), no memory traffic.
struct Peak {
    iters: usize,
}

impl SimdOp for Peak {
    type Output = f32;

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) -> f32 {
        const CHAINS: usize = 16;
        let mut acc = [s.splat(0.0); CHAINS];
        let a = s.splat(0.999_999);
        let b = s.splat(1e-7);
        for _ in 0..self.iters {
            for v in acc.iter_mut() {
                *v = s.fma(*v, a, b);
            }
        }
        let mut t = s.zero();
        for v in acc {
            t = s.add(t, v);
        }
        s.reduce_add(t)
    }
}

fn lanes(isa: Isa) -> usize {
    match isa {
        Isa::Avx512 => 16,
        Isa::Avx2 => 8,
        _ => 4,
    }
}

/// (from the fastest wall-clock run, from on-CPU time)
fn peak_gflops(isa: Isa, budget: Duration) -> (f64, f64) {
    let iters = 2_000_000;
    let t = time_it(budget, || {
        black_box(simd::dispatch(isa, Peak { iters: black_box(iters) }));
    });
    let flops = (iters * 16 * lanes(isa) * 2) as f64;
    (flops / t.best / 1e9, t.cpu.map_or(0.0, |c| flops / c / 1e9))
}

fn rand_vec(n: usize, seed: &mut u64) -> Vec<f32> {
    (0..n)
        .map(|_| {
            *seed ^= *seed << 13;
            *seed ^= *seed >> 7;
            *seed ^= *seed << 17;
            ((*seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        })
        .collect()
}

struct ConvRow {
    name: &'static str,
    shape: ConvShape,
    /// How many times the encoder runs this shape.
    count: usize,
    residual: bool,
}

fn conv_rows() -> Vec<ConvRow> {
    let cs = |c_in, h, c_out, k, stride, pad| ConvShape { c_in, h, w: h, c_out, kh: k, kw: k, stride, pad };
    vec![
        ConvRow { name: "conv1 7x7/2 3->64 @224", shape: cs(3, 224, 64, 7, 2, 3), count: 1, residual: false },
        ConvRow { name: "l1 3x3/1 64->64 @56", shape: cs(64, 56, 64, 3, 1, 1), count: 4, residual: true },
        ConvRow { name: "l2 3x3/2 64->128 @56", shape: cs(64, 56, 128, 3, 2, 1), count: 1, residual: false },
        ConvRow { name: "l2 3x3/1 128->128 @28", shape: cs(128, 28, 128, 3, 1, 1), count: 3, residual: true },
        ConvRow { name: "l2 1x1/2 64->128 @56", shape: cs(64, 56, 128, 1, 2, 0), count: 1, residual: false },
        ConvRow { name: "l3 3x3/2 128->256 @28", shape: cs(128, 28, 256, 3, 2, 1), count: 1, residual: false },
        ConvRow { name: "l3 3x3/1 256->256 @14", shape: cs(256, 14, 256, 3, 1, 1), count: 3, residual: true },
        ConvRow { name: "l3 1x1/2 128->256 @28", shape: cs(128, 28, 256, 1, 2, 0), count: 1, residual: false },
        ConvRow { name: "l4 3x3/2 256->512 @14", shape: cs(256, 14, 512, 3, 2, 1), count: 1, residual: false },
        ConvRow { name: "l4 3x3/1 512->512 @7", shape: cs(512, 7, 512, 3, 1, 1), count: 3, residual: true },
        ConvRow { name: "l4 1x1/2 256->512 @14", shape: cs(256, 14, 512, 1, 2, 0), count: 1, residual: false },
    ]
}

/// (name, m, n, k, act)
fn mlp_rows() -> Vec<(String, usize, usize, usize, Act)> {
    // An in-cache GEMM first: shows the micro-kernel's own efficiency.
    let mut v = vec![("in-cache 64x480x256".to_string(), 64, 480, 256, Act::None)];
    for n in [2562, 10000] {
        v.push((format!("mlp 1027x{n}x3 (xyz)"), 1027, n, 3, Act::Relu));
        v.push((format!("mlp 1027x{n}x1027"), 1027, n, 1027, Act::Relu));
        v.push((format!("mlp 513x{n}x1027"), 513, n, 1027, Act::Relu));
        v.push((format!("mlp 256x{n}x513"), 256, n, 513, Act::Relu));
        v.push((format!("mlp 3x{n}x256"), 3, n, 256, Act::Tanh));
    }
    v
}

fn print_row(isa: Isa, threads: usize, name: &str, flops: f64, t: &Timing) {
    let gf = |secs: f64| if flops > 0.0 { format!("{:.1}", flops / secs / 1e9) } else { "-".into() };
    let cpu = match t.cpu {
        Some(c) if threads == 1 => gf(c),
        _ => "-".into(),
    };
    println!(
        "{:<8} {:>3} {:<28} {:>9} {:>9} {:>9.3} {:>9.3}",
        isa.name(),
        threads,
        name,
        gf(t.best),
        cpu,
        t.best * 1e3,
        t.median * 1e3
    );
}

/// The time a ratio is taken from: on-CPU for 1 thread when available, else best wall.
#[cfg(target_arch = "x86_64")]
fn ratio_secs(t: &Timing, threads: usize) -> f64 {
    match t.cpu {
        Some(c) if threads == 1 => c,
        _ => t.best,
    }
}

/// The heads of the default model and of the authors': (name, latent, hidden widths).
#[cfg(target_arch = "x86_64")]
const HEAD_CONFIGS: [(&str, usize, [usize; 3]); 2] = [("default", 512, [256, 128, 64]), ("authors", 1024, [1027, 513, 256])];

/// Head weights only (the tensors [`nn::Head::load_with`] reads) for `latent` and `widths`,
/// scaled like a trained layer (ReLU-preserving variance).
#[cfg(target_arch = "x86_64")]
fn head_weights(latent: usize, widths: &[usize], seed: &mut u64) -> Vec<u8> {
    let mut w = WeightsWriter::new();
    for (h, head) in names::HEADS.iter().enumerate() {
        let mut dims = vec![3 + latent];
        dims.extend_from_slice(widths);
        dims.push(names::HEAD_OUT[h]);
        for l in 0..dims.len() - 1 {
            let scale = (6.0 / dims[l] as f32).sqrt();
            let v: Vec<f32> = rand_vec(dims[l + 1] * dims[l], seed).iter().map(|x| x * scale).collect();
            w.f32(&names::head_weight(head, l + 1), &[dims[l + 1], dims[l]], &v, DType::F32).unwrap();
            w.f32(&names::head_bias(head, l + 1), &[dims[l + 1]], &rand_vec(dims[l + 1], seed), DType::F32).unwrap();
        }
    }
    w.to_bytes()
}

/// f32 (avx512, packed) vs bf16 on AVX512-BF16 and (where the process may use the tiles) on
/// AMX-BF16: the heads' per-chunk GEMMs and whole head forwards.
#[cfg(target_arch = "x86_64")]
fn bf16_rows(budget: Duration, thread_counts: &[usize], keep: &dyn Fn(&str) -> bool, seed: &mut u64) {
    use kernels::Bf16Kernel;
    if !simd::bf16_available() || !Isa::Avx512.is_available() {
        println!("# bf16: skipped, this host has no AVX512-BF16");
        return;
    }
    let mut shapes = Vec::new();
    for (cfg, _, w) in HEAD_CONFIGS {
        // Layers 2.. of a head at one chunk (layer 1's xyz part stays f32); out 3 = deform.
        shapes.push((format!("{cfg} {}x480x{}", w[1], w[0]), w[1], 480, w[0]));
        shapes.push((format!("{cfg} {}x480x{}", w[2], w[1]), w[2], 480, w[1]));
        shapes.push((format!("{cfg} 3x480x{}", w[2]), 3, 480, w[2]));
    }
    let heads = [("estimate1", 1, Act::Sigmoid), ("deform1", 3, Act::Tanh)];
    let forward_name = |cfg: &str, head: &str| format!("{cfg} {head} forward 10000 pts");
    let wanted = |name: &str| keep(&format!("bf16 {name}"));
    let any = shapes.iter().any(|s| wanted(&s.0)) || HEAD_CONFIGS.iter().any(|c| heads.iter().any(|h| wanted(&forward_name(c.0, h.0))));
    if !any {
        return;
    }
    let amx = Bf16Kernel::AmxBf16.is_available();
    let kinds: Vec<Bf16Kernel> = [Bf16Kernel::Avx512Bf16, Bf16Kernel::AmxBf16].into_iter().filter(|k| k.is_available()).collect();
    println!("#");
    println!(
        "# bf16 vs f32 (f32: {}, bf16: {}); times: on-CPU per run for 1 thread, best wall otherwise",
        kernels::kernel_name(Isa::Avx512),
        kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
    );
    if !amx {
        println!("# amx: not usable here (CPU, OS state or tile permission); its columns are '-'");
    }
    println!(
        "{:<4} {:<34} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "thr", "bf16 shape (C = A[m x k] B[k x n])", "f32 ms", "avx16 ms", "amx ms", "f32 GF/s", "avx16 GF/s", "amx GF/s", "f32/avx16", "f32/amx"
    );
    let row = |threads: usize, name: &str, flops: f64, s32: f64, s16: &[f64], extra: &str| {
        let (avx, amx) = (s16[0], s16.get(1).copied());
        let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("-".to_string(), f);
        println!(
            "{:<4} {:<34} {:>9.3} {:>9.3} {:>9} {:>9.1} {:>9.1} {:>9} {:>9.2} {:>9}{extra}",
            threads,
            name,
            s32 * 1e3,
            avx * 1e3,
            opt(amx, &|v| format!("{:.3}", v * 1e3)),
            flops / s32 / 1e9,
            flops / avx / 1e9,
            opt(amx, &|v| format!("{:.1}", flops / v / 1e9)),
            s32 / avx,
            opt(amx, &|v| format!("{:.2}", s32 / v)),
        );
    };
    for &threads in thread_counts {
        let ctx = Ctx { isa: Isa::Avx512, threads };
        let mut scratch = Scratch::new();
        for (name, m, n, k) in &shapes {
            let (m, n, k) = (*m, *n, *k);
            if !wanted(name) {
                continue;
            }
            let a = rand_vec(m * k, seed);
            let b = rand_vec(k * n, seed);
            let bias = rand_vec(m, seed);
            let mut c = vec![0.0; m * n];
            let epi = Epilogue { bias: Some(&bias), residual: None, act: Act::Relu };
            let p32 = kernels::PackedMatrix::new(Isa::Avx512, m, k, &a, k);
            let t32 = time_it(budget, || {
                kernels::gemm_packed(&ctx, &mut scratch, &p32, n, &b, n, &mut c, n, epi);
                black_box(&c);
            });
            let mut s16 = Vec::new();
            for &kind in &kinds {
                let p16 = kernels::Bf16Matrix::with_kernel(kind, m, k, &a, k).expect("bf16 kernel available");
                let t16 = time_it(budget, || {
                    kernels::gemm_bf16(&ctx, &mut scratch, &p16, n, &b, n, &mut c, n, epi);
                    black_box(&c);
                });
                s16.push(ratio_secs(&t16, threads));
            }
            let flops = 2.0 * (m * n * k) as f64;
            row(threads, name, flops, ratio_secs(&t32, threads), &s16, "");
        }
        // Whole head forwards over 10 000 points (the two estimators of the pipeline each run
        // one): every layer, the f32 xyz part, epilogues, chunking.
        for (cfg, latent, widths) in HEAD_CONFIGS {
            if !heads.iter().any(|h| wanted(&forward_name(cfg, h.0))) {
                continue;
            }
            let bytes = head_weights(latent, &widths, seed);
            let w = Weights::from_bytes(&bytes).unwrap();
            let st = nn::Store::new(&w);
            let z = rand_vec(latent, seed);
            let pts: Vec<[f32; 3]> = rand_vec(3 * 10_000, seed).chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
            for (head, out, act) in heads {
                let name = forward_name(cfg, head);
                if !wanted(&name) {
                    continue;
                }
                let load = |p| nn::Head::load_with(&w, Isa::Avx512, Packing::Auto, p, head, 3, latent, &widths, out, act).unwrap();
                let h32 = load(Precision::F32);
                let bias = h32.latent_bias(&st, &ctx, &z).unwrap();
                let t32 = time_it(budget, || {
                    black_box(h32.forward(&st, &ctx, &mut scratch, &bias, &pts));
                });
                let r32 = h32.forward(&st, &ctx, &mut scratch, &bias, &pts);
                let (mut s16, mut dmax) = (Vec::new(), 0f32);
                for &kind in &kinds {
                    // The bf16 kernel a head packs for follows TMNET_BF16_KERNEL (single-threaded
                    // here: no other thread reads the environment).
                    let before = std::env::var("TMNET_BF16_KERNEL").ok();
                    std::env::set_var("TMNET_BF16_KERNEL", kind.name());
                    let h16 = load(Precision::Bf16);
                    match before {
                        Some(v) => std::env::set_var("TMNET_BF16_KERNEL", v),
                        None => std::env::remove_var("TMNET_BF16_KERNEL"),
                    }
                    assert_eq!(h16.bf16_kernel_name(), Some(kind.name()));
                    let t16 = time_it(budget, || {
                        black_box(h16.forward(&st, &ctx, &mut scratch, &bias, &pts));
                    });
                    let r16 = h16.forward(&st, &ctx, &mut scratch, &bias, &pts);
                    dmax = r32.iter().zip(&r16).fold(dmax, |m, (a, b)| m.max((a - b).abs()));
                    s16.push(ratio_secs(&t16, threads));
                }
                let flops = 2.0 * (h32.macs_per_point() * 10_000) as f64;
                row(threads, &name, flops, ratio_secs(&t32, threads), &s16, &format!("   max |bf16 - f32| {dmax:.1e}"));
            }
        }
    }
}

fn main() {
    let filters: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let keep = |name: &str| filters.is_empty() || filters.iter().any(|f| name.contains(f.as_str()));
    let secs: f64 = std::env::var("TMNET_BENCH_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(0.4);
    let budget = Duration::from_secs_f64(secs);
    let thread_counts: Vec<usize> = std::env::var("TMNET_BENCH_THREADS")
        .ok()
        .map(|s| s.split(',').filter_map(|t| t.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1, 2]);
    let isas: Vec<Isa> = match std::env::var("TMNET_ISA").ok().and_then(|s| Isa::from_name(&s)) {
        Some(isa) if isa.is_available() => vec![isa],
        _ => simd::available(),
    };
    let mut seed = 0x1234_5678_9abc_def0u64;
    // Rows for the unprepared entry points (conv2d / gemm on raw weights) too.
    let plain = std::env::var("TMNET_BENCH_PLAIN").map_or(true, |v| v != "0");

    println!(
        "# tmnet-lite kernel bench ({} logical CPUs)",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    for &isa in &isas {
        let (wall, cpu) = peak_gflops(isa, budget);
        println!(
            "# {isa}: kernel {}, FMA peak per thread: {wall:.1} GFLOP/s (best wall), {cpu:.1} GFLOP/s (on-CPU)",
            kernels::kernel_name(isa)
        );
    }
    println!("# GFLOP/s from the fastest wall-clock run; cpu-GF/s from on-CPU time (1 thread only)");
    println!(
        "{:<8} {:>3} {:<28} {:>9} {:>9} {:>9} {:>9}",
        "isa", "thr", "shape", "GFLOP/s", "cpu-GF/s", "best ms", "med ms"
    );

    let mut summary = Vec::new();
    for &isa in &isas {
        for &threads in &thread_counts {
            let ctx = Ctx { isa, threads };
            let mut scratch = Scratch::new();
            let mut encoder_ms = 0.0;
            let mut encoder_cpu_ms = 0.0;
            let mut encoder_flops = 0.0;
            let mut all_convs = true;
            for row in conv_rows() {
                let s = row.shape;
                let input = rand_vec(s.c_in * s.h * s.w, &mut seed);
                let weight = rand_vec(s.c_out * s.c_in * s.kh * s.kw, &mut seed);
                let bias = rand_vec(s.c_out, &mut seed);
                let n_out = s.c_out * s.out_h() * s.out_w();
                let residual = row.residual.then(|| rand_vec(n_out, &mut seed));
                let mut out = vec![0.0; n_out];
                let flops = 2.0 * s.macs() as f64;
                let prepared = kernels::ConvWeights::new(isa, s, &weight);
                let name = format!("{} [{}]", row.name, prepared.algorithm());
                if keep(&name) {
                    let t = time_it(budget, || {
                        kernels::conv2d_prepared(
                            &ctx,
                            &mut scratch,
                            &input,
                            s,
                            &prepared,
                            &bias,
                            residual.as_deref(),
                            true,
                            &mut out,
                        );
                        black_box(&out);
                    });
                    encoder_ms += t.best * 1e3 * row.count as f64;
                    encoder_cpu_ms += t.cpu.unwrap_or(f64::NAN) * 1e3 * row.count as f64;
                    encoder_flops += flops * row.count as f64;
                    print_row(isa, threads, &name, flops, &t);
                } else {
                    all_convs = false;
                }
                let name = format!("{} [plain]", row.name);
                if plain && keep(&name) {
                    let t = time_it(budget, || {
                        kernels::conv2d(
                            &ctx,
                            &mut scratch,
                            &input,
                            s,
                            &weight,
                            &bias,
                            residual.as_deref(),
                            true,
                            &mut out,
                        );
                        black_box(&out);
                    });
                    print_row(isa, threads, &name, flops, &t);
                }
                let name = format!("{} [f16 plain]", row.name);
                if plain && keep(&name) {
                    let w16: Vec<u16> = weight.iter().map(|&v| half::f16::from_f32(v).to_bits()).collect();
                    let t = time_it(budget, || {
                        kernels::conv2d_narrow(
                            &ctx,
                            &mut scratch,
                            &input,
                            s,
                            kernels::Narrow::F16(&w16),
                            &bias,
                            residual.as_deref(),
                            true,
                            &mut out,
                        );
                        black_box(&out);
                    });
                    print_row(isa, threads, &name, flops, &t);
                }
            }
            if keep("maxpool") {
                let input = rand_vec(64 * 112 * 112, &mut seed);
                let mut out = vec![0.0; 64 * 56 * 56];
                let t = time_it(budget, || {
                    kernels::max_pool2d(&input, 64, 112, 112, 3, 2, 1, &mut out);
                    black_box(&out);
                });
                encoder_ms += t.best * 1e3;
                encoder_cpu_ms += t.cpu.unwrap_or(f64::NAN) * 1e3;
                print_row(isa, threads, "maxpool 3x3/2 64@112", 0.0, &t);
            }
            if all_convs {
                summary.push((isa, threads, encoder_ms));
                let cpu = if threads == 1 && encoder_cpu_ms.is_finite() {
                    format!("{:.1}", encoder_flops / (encoder_cpu_ms * 1e-3) / 1e9)
                } else {
                    "-".into()
                };
                println!(
                    "{:<8} {:>3} {:<28} {:>9.1} {:>9} {:>9.3} {:>9}",
                    isa.name(),
                    threads,
                    "= resnet18 convs+pool",
                    encoder_flops / (encoder_ms * 1e-3) / 1e9,
                    cpu,
                    encoder_ms,
                    if threads == 1 { format!("cpu {encoder_cpu_ms:.2}") } else { "-".into() }
                );
            }
            for (name, m, n, k, act) in mlp_rows() {
                let wanted = keep(&format!("{name} [packed]")) || (plain && keep(&format!("{name} [plain]")));
                if !wanted {
                    continue;
                }
                let a = rand_vec(m * k, &mut seed);
                let b = rand_vec(k * n, &mut seed);
                let bias = rand_vec(m, &mut seed);
                let mut c = vec![0.0; m * n];
                let flops = 2.0 * (m * n * k) as f64;
                let packed = kernels::PackedMatrix::new(isa, m, k, &a, k);
                let pname = format!("{name} [packed]");
                if keep(&pname) {
                    let t = time_it(budget, || {
                        let epi = Epilogue { bias: Some(&bias), residual: None, act };
                        kernels::gemm_packed(&ctx, &mut scratch, &packed, n, &b, n, &mut c, n, epi);
                        black_box(&c);
                    });
                    print_row(isa, threads, &pname, flops, &t);
                }
                let name = format!("{name} [plain]");
                if plain && keep(&name) {
                    let t = time_it(budget, || {
                        let epi = Epilogue { bias: Some(&bias), residual: None, act };
                        kernels::gemm(&ctx, &mut scratch, m, n, k, &a, k, &b, n, &mut c, n, epi);
                        black_box(&c);
                    });
                    print_row(isa, threads, &name, flops, &t);
                }
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    bf16_rows(budget, &thread_counts, &keep, &mut seed);
    for &(isa, threads, ms) in &summary {
        if let Some(&(_, _, one)) = summary.iter().find(|&&(i, t, _)| i == isa && t == 1) {
            println!(
                "# {isa}: resnet18 convs+pool on {threads} thread(s): {ms:.2} ms (best runs), {:.2}x vs 1 thread",
                one / ms
            );
        }
    }
}
