//! The Rust side of the performance harness (`bash bench/run.sh`, see docs/performance.md).
//!
//! ```text
//! bench_engine prepare DIR
//!     writes DIR/authors_f32.tmw and DIR/authors_f16.tmw (the authors' configuration with the
//!     deterministic test weights, the same values tests/gen/detweights.py gives PyTorch) and
//!     DIR/input.f32 (the 3x224x224 input of the encoder_full golden bundle)
//! bench_engine time MODEL INPUT [--reps N] [--packing auto|all|none] [--isa NAME] [--precision f32|bf16]
//!     one JSON line: best-of-N wall and on-CPU milliseconds of the encoder on 1 and 2 threads,
//!     the stage-1 deformation head on the 2562 template vertices, the full pipeline on 1 thread
//!     (with its stages), the latent, the final face count and the measured FMA peak
//! bench_engine layers MODEL INPUT [--reps N] [--packing P] [--threads 1,2] [--warmup-ms 500] [--passes]
//!     per-layer encoder table: best wall ms of each step for each thread count (after
//!     --warmup-ms of passes per thread count), and speed-ups; then the best whole pass (wall)
//!     and the best on-CPU ms of the process over a pass; --passes prints every pass to stderr
//! bench_engine encode MODEL INPUT [--reps N] [--packing P] [--threads T]
//!     the encoder alone, best of N (a loop to profile)
//! bench_engine rss MODEL INPUT [--packing P] [--threads T] [--precision f32|bf16]
//!     one JSON line: peak RSS (VmHWM) of a process that reads MODEL into memory, builds the
//!     engine and reconstructs once, with the file size and the engine's prepared bytes
//! ```

use std::hint::black_box;
use std::time::Instant;

use tmnet_lite::engine::Packing;
use tmnet_lite::simd::{self, Isa, Simd, SimdOp};
use tmnet_lite::{DType, Engine, EngineOptions, Head, Precision, ReconstructOptions, Weights};
use tmnet_lite_tests::detweights::{svr_tmnet_state_dict, ArchCfg, TensorData, DEFAULT_SEED};
use tmnet_lite_tests::golden::Bundle;
use tmnet_lite_weights::{convert, ConvertOptions, SourceFormat, StateDict, Tensor};

fn arg(args: &[String], key: &str) -> Option<String> {
    args.iter().position(|a| a == key).and_then(|i| args.get(i + 1)).cloned()
}

#[repr(C)]
struct Timespec {
    tv_sec: i64,
    tv_nsec: i64,
}

extern "C" {
    fn clock_gettime(clock: i32, tp: *mut Timespec) -> i32;
}

/// `CLOCK_PROCESS_CPUTIME_ID` / `CLOCK_THREAD_CPUTIME_ID` of Linux.
const PROCESS: i32 = 2;
const THREAD: i32 = 3;

/// On-CPU seconds of the process (all threads) or of the calling thread (nanosecond clocks; the
/// machine is shared, so wall-clock times include waiting for a CPU and on-CPU times do not).
fn cpu_secs(clock: i32) -> f64 {
    let mut t = Timespec { tv_sec: 0, tv_nsec: 0 };
    // Safety: `t` is a valid timespec (two i64 on the 64-bit Linux targets this runs on) that the
    // call only writes.
    let rc = unsafe { clock_gettime(clock, &mut t) };
    if rc != 0 {
        return 0.0;
    }
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

fn thread_cpu_secs() -> f64 {
    cpu_secs(THREAD)
}

fn process_cpu_secs() -> f64 {
    cpu_secs(PROCESS)
}

/// Best wall ms and the on-CPU ms of that same run (thread time for 1 thread, process time else).
#[derive(Clone, Copy)]
struct Best {
    wall_ms: f64,
    cpu_ms: f64,
}

/// Warm-up before timing: at least one call and at least this long (`BENCH_WARMUP_MS`, default
/// 300; `bench/run.py` warms the ONNX Runtime side up the same way). On the 2-vCPU VM the first
/// few hundred milliseconds of 2-thread work after an idle or 1-thread spell run at about 1-thread
/// speed while the second vCPU wakes up.
fn warm_up(mut f: impl FnMut()) {
    let ms: f64 = std::env::var("BENCH_WARMUP_MS").ok().and_then(|v| v.parse().ok()).unwrap_or(300.0);
    let t0 = Instant::now();
    f();
    while t0.elapsed().as_secs_f64() * 1e3 < ms {
        f();
    }
}

fn best_of(reps: usize, threads: usize, mut f: impl FnMut()) -> Best {
    warm_up(&mut f);
    let mut best = Best { wall_ms: f64::INFINITY, cpu_ms: f64::INFINITY };
    for _ in 0..reps {
        let (c0, t0) = (if threads == 1 { thread_cpu_secs() } else { process_cpu_secs() }, Instant::now());
        f();
        let wall = t0.elapsed().as_secs_f64() * 1e3;
        let cpu = (if threads == 1 { thread_cpu_secs() } else { process_cpu_secs() } - c0) * 1e3;
        if wall < best.wall_ms {
            best.wall_ms = wall;
        }
        if cpu > 0.0 && cpu < best.cpu_ms {
            best.cpu_ms = cpu;
        }
    }
    best
}

/// `N` independent FMA chains of one vector register each: with enough chains to cover the FMA
/// latency times the number of FMA pipes, and few enough to stay in registers (AVX2 has 16 vector
/// registers: 16 chains plus the two constants spill, which halved the figure on Zen), this is the
/// FMA throughput of one core.
struct Peak<const N: usize> {
    iters: usize,
}

impl<const N: usize> SimdOp for Peak<N> {
    type Output = f32;

    #[inline(always)]
    fn eval<S: Simd>(self, s: S) -> f32 {
        let mut acc = [s.splat(0.0); N];
        let (a, b) = (s.splat(0.999_999), s.splat(1e-7));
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

/// GFLOP/s of one thread with `N` chains: best of 20 short runs.
fn fma_rate<const N: usize>(isa: Isa) -> f64 {
    let iters = 1_000_000;
    let b = best_of(20, 1, || {
        black_box(simd::dispatch(isa, Peak::<N> { iters: black_box(iters) }));
    });
    (iters * N * lanes(isa) * 2) as f64 / (b.wall_ms * 1e-3) / 1e9
}

/// The FMA peak of one core: the best over 8 to 16 chains (the right count depends on the FMA
/// latency, the number of pipes and the register file), with each count's figure.
fn fma_peak_table(isa: Isa) -> Vec<(usize, f64)> {
    vec![(8, fma_rate::<8>(isa)), (10, fma_rate::<10>(isa)), (12, fma_rate::<12>(isa)), (14, fma_rate::<14>(isa)), (16, fma_rate::<16>(isa))]
}

fn fma_peak(isa: Isa) -> f64 {
    fma_peak_table(isa).into_iter().map(|(_, g)| g).fold(0.0, f64::max)
}

/// `bench_engine peak [--isa I]`: the probe's figure for each chain count.
fn peak(args: &[String]) {
    let isa = arg(args, "--isa").map(|n| Isa::from_name(&n).unwrap_or_else(|| panic!("unknown --isa {n}"))).unwrap_or_else(simd::detect);
    let t = fma_peak_table(isa);
    for (n, g) in &t {
        println!("{} {n:>2} chains: {g:.1} GFLOP/s", isa.name());
    }
    println!("{} peak: {:.1} GFLOP/s (the best of these)", isa.name(), t.iter().map(|p| p.1).fold(0.0, f64::max));
}

fn packing(args: &[String]) -> Packing {
    match arg(args, "--packing").as_deref() {
        None | Some("auto") => Packing::Auto,
        Some("all") => Packing::All,
        Some("none") => Packing::None,
        Some(o) => panic!("--packing auto|all|none, not {o}"),
    }
}

fn read_f32(path: &str) -> Vec<f32> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn prepare(dir: &str) {
    std::fs::create_dir_all(dir).unwrap();
    let mut sd = StateDict::new(SourceFormat::Safetensors);
    for t in svr_tmnet_state_dict(DEFAULT_SEED, &ArchCfg::FULL) {
        let tensor = match &t.data {
            TensorData::F32(v) => Tensor::from_f32(&t.shape, v),
            TensorData::I64(v) => Tensor::from_i64(&t.shape, v),
        };
        sd.push(t.name.clone(), tensor).unwrap();
    }
    for (tag, dtype) in [("f32", DType::F32), ("f16", DType::F16)] {
        let (bytes, _) = convert(&sd, &ConvertOptions { dtype: Some(dtype), ..ConvertOptions::default() }).unwrap();
        std::fs::write(format!("{dir}/authors_{tag}.tmw"), &bytes).unwrap();
    }
    let input = Bundle::load("encoder_full").f32("input");
    let raw: Vec<u8> = input.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(format!("{dir}/input.f32"), raw).unwrap();
    println!("wrote {dir}/authors_f32.tmw, {dir}/authors_f16.tmw, {dir}/input.f32");
}

fn engine<'w>(bytes: &'w [u8], isa: Option<Isa>, threads: usize, packing: Packing, precision: Precision) -> Engine<'w> {
    Engine::with_packing(Weights::from_bytes(bytes).unwrap(), EngineOptions { isa, threads, clock: None, precision }, packing).unwrap_or_else(|e| {
        eprintln!("bench_engine: {e}");
        std::process::exit(3)
    })
}

fn precision(args: &[String]) -> Precision {
    match arg(args, "--precision").as_deref() {
        None | Some("f32") => Precision::F32,
        Some("bf16") => Precision::Bf16,
        Some(o) => panic!("--precision f32|bf16, not {o}"),
    }
}

fn json_f(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "null".into()
    }
}

fn time(args: &[String]) {
    let (model, input) = (&args[2], &args[3]);
    let reps: usize = arg(args, "--reps").map_or(5, |v| v.parse().expect("--reps N"));
    let isa = arg(args, "--isa").map(|n| Isa::from_name(&n).expect("unknown --isa"));
    let pk = packing(args);
    let prec = precision(args);
    let bytes = std::fs::read(model).unwrap();
    let x = read_f32(input);
    let e1 = engine(&bytes, isa, 1, pk, prec);
    let e2 = engine(&bytes, isa, 2, pk, prec);
    let z = e1.encode_tensor(&x).unwrap();
    assert_eq!(z, e2.encode_tensor(&x).unwrap(), "2 threads must give the latent of 1 thread bit for bit");

    let enc1 = best_of(reps, 1, || {
        black_box(e1.encode_tensor(&x).unwrap());
    });
    let enc2 = best_of(reps, 2, || {
        black_box(e2.encode_tensor(&x).unwrap());
    });
    let (v0, _) = e1.template();
    let v0 = v0.to_vec();
    let head1 = best_of(reps, 1, || {
        black_box(e1.head(Head::Deform1, &z, &v0).unwrap());
    });
    let head2 = best_of(reps, 2, || {
        black_box(e2.head(Head::Deform1, &z, &v0).unwrap());
    });
    let opts = ReconstructOptions::default();
    let mut best_total = f64::INFINITY;
    let mut best_cpu = f64::INFINITY;
    let mut best_t = None;
    let mut faces = 0;
    let mut pipe_reps = 0;
    for _ in 0..reps.div_ceil(2).max(2) {
        let (c0, t0) = (thread_cpu_secs(), Instant::now());
        let z = e1.encode_tensor(&x).unwrap();
        let enc = t0.elapsed().as_secs_f64() * 1e3;
        let r = e1.reconstruct_latent(&z, &opts).unwrap();
        let total = t0.elapsed().as_secs_f64() * 1e3;
        let cpu = (thread_cpu_secs() - c0) * 1e3;
        faces = r.mesh.faces.len();
        pipe_reps += 1;
        if cpu > 0.0 {
            best_cpu = best_cpu.min(cpu);
        }
        if total < best_total {
            best_total = total;
            let mut t = r.timings;
            t.encoder_ms = enc;
            best_t = Some((t, r.stats));
        }
    }
    let (t, st) = best_t.unwrap();
    let nv = v0.len() as f64;
    let hm = |h: Head| e1.head_macs_per_point(h) as f64;
    let stages = [
        ("encoder", t.encoder_ms, e1.encoder_macs() as f64),
        ("deform1", t.deform1_ms, hm(Head::Deform1) * nv),
        ("sample1", t.sample1_ms, 0.0),
        ("estimate1", t.estimate1_ms, hm(Head::Estimate1) * opts.num_samples.unwrap_or(10_000) as f64),
        ("prune1", t.prune1_ms, 0.0),
        ("deform2", t.deform2_ms, hm(Head::Deform2) * nv),
        ("sample2", t.sample2_ms, 0.0),
        ("estimate2", t.estimate2_ms, hm(Head::Estimate2) * 10_000.0),
        ("prune2", t.prune2_ms, 0.0),
        ("refine", t.refine_ms, hm(Head::Refine) * st.refined_vertices as f64),
    ];
    let stage_json: Vec<String> = stages.iter().map(|(n, ms, macs)| format!("{{\"name\":\"{n}\",\"ms\":{},\"macs\":{macs}}}", json_f(*ms))).collect();
    let peak = fma_peak(e1.isa());
    let z_json: Vec<String> = z.iter().map(|v| format!("{v:e}")).collect();
    println!(
        "{{\"isa\":\"{}\",\"kernel\":\"{}\",\"head_kernel\":\"{}\",\"packing\":\"{pk:?}\",\"reps\":{reps},\"pipeline_reps\":{pipe_reps},\"fma_peak_gflops\":{},\
\"encoder_macs\":{},\"head_macs_per_point\":{},\"vertices\":{},\
\"enc1\":{{\"wall_ms\":{},\"cpu_ms\":{}}},\"enc2\":{{\"wall_ms\":{},\"cpu_ms\":{}}},\
\"head1\":{{\"wall_ms\":{},\"cpu_ms\":{}}},\"head2\":{{\"wall_ms\":{},\"cpu_ms\":{}}},\
\"pipeline\":{{\"wall_ms\":{},\"cpu_ms\":{},\"stages\":[{}]}},\"faces\":{faces},\"refined\":{},\"algorithms\":\"{}\",\"z\":[{}]}}",
        e1.isa().name(),
        tmnet_lite::kernels::kernel_name(e1.isa()),
        e1.head_kernel_name(),
        json_f(peak),
        e1.encoder_macs(),
        e1.head_macs_per_point(Head::Deform1),
        v0.len(),
        json_f(enc1.wall_ms),
        json_f(enc1.cpu_ms),
        json_f(enc2.wall_ms),
        json_f(enc2.cpu_ms),
        json_f(head1.wall_ms),
        json_f(head1.cpu_ms),
        json_f(head2.wall_ms),
        json_f(head2.cpu_ms),
        json_f(best_total),
        json_f(best_cpu),
        stage_json.join(","),
        st.refined_vertices,
        e1.encoder_algorithms().join(" "),
        z_json.join(",")
    );
}

/// Peak resident set (VmHWM) in bytes.
fn vm_hwm() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<u64>().ok()))
        .map_or(0, |kb| kb * 1024)
}

fn rss(args: &[String]) {
    let (model, input) = (&args[2], &args[3]);
    let pk = packing(args);
    let threads: usize = arg(args, "--threads").map_or(1, |v| v.parse().expect("--threads T"));
    let x = read_f32(input);
    let base = vm_hwm();
    let bytes = std::fs::read(model).unwrap();
    let file = bytes.len();
    let e = engine(&bytes, None, threads, pk, precision(args));
    let after_load = vm_hwm();
    let n = e.config().input_size;
    // Another model's input size: a synthetic image of its size instead.
    let x = if x.len() == 3 * n * n { x } else { (0..3 * n * n).map(|i| ((i * 31 % 97) as f32 / 48.5) - 1.0).collect() };
    let z = e.encode_tensor(&x).unwrap();
    let r = e.reconstruct_latent(&z, &ReconstructOptions::default()).unwrap();
    let peak = vm_hwm();
    println!(
        "{{\"model\":\"{model}\",\"packing\":\"{pk:?}\",\"threads\":{threads},\"file_bytes\":{file},\"prepared_bytes\":{},\"hwm_before_bytes\":{base},\"hwm_after_load_bytes\":{after_load},\"hwm_peak_bytes\":{peak},\"faces\":{}}}",
        e.prepared_bytes(),
        r.mesh.faces.len()
    );
}

/// Runs `f` with the authors'-layout ResNet-18 of MODEL (`args[2]`, `--packing`), its tensor
/// store, the input tensor of INPUT (`args[3]`) and the detected ISA.
fn with_encoder(args: &[String], f: impl FnOnce(&tmnet_lite::nn::ResNet18, tmnet_lite::nn::Store<'_>, &[f32], simd::Isa)) {
    let bytes = std::fs::read(&args[2]).unwrap();
    let w = Weights::from_bytes(&bytes).unwrap();
    let x = read_f32(&args[3]);
    let isa = simd::detect();
    let net = tmnet_lite::nn::ResNet18::load(&w, isa, packing(args), 224, 64, 1024).unwrap();
    f(&net, tmnet_lite::nn::Store::new(&w), &x, isa);
}

/// Encoder with a reused scratch vs a fresh one (on-CPU ms, best of --reps).
fn profile(args: &[String]) {
    use tmnet_lite::kernels::{Ctx, Scratch};
    let reps: usize = arg(args, "--reps").map_or(20, |v| v.parse().expect("--reps N"));
    with_encoder(args, |net, st, x, isa| {
        let (st, x) = (&st, x);
        let ctx = Ctx::with(isa, 1);
        let mut s = Scratch::new();
        for round in 0..3 {
            let fresh = best_of(reps, 1, || {
                black_box(net.forward(st, &ctx, &mut Scratch::new(), x).unwrap());
            });
            let reused = best_of(reps, 1, || {
                black_box(net.forward(st, &ctx, &mut s, x).unwrap());
            });
            println!("round {round}: fresh scratch {:.2} ms wall / {:.2} ms cpu, reused {:.2} / {:.2}", fresh.wall_ms, fresh.cpu_ms, reused.wall_ms, reused.cpu_ms);
        }
    });
}

/// Per-layer encoder times: for each thread count, the best wall ms of every step over --reps
/// forward passes (the steps of `ResNet18::forward_marked`), and the sum of the best.
fn layers(args: &[String]) {
    use tmnet_lite::kernels::{Ctx, Scratch};
    let reps: usize = arg(args, "--reps").map_or(20, |v| v.parse().expect("--reps N"));
    let threads: Vec<usize> = arg(args, "--threads").map_or(vec![1, 2], |v| v.split(',').map(|t| t.parse().expect("--threads 1,2")).collect());
    let warmup_ms: u64 = arg(args, "--warmup-ms").map_or(500, |v| v.parse().expect("--warmup-ms MS"));
    let print_passes = args.iter().any(|a| a == "--passes");
    with_encoder(args, |net, st, x, isa| {
        let (st, x) = (&st, x);
        let mut table: Vec<(&'static str, Vec<f64>)> = Vec::new();
        let (mut totals, mut cpus) = (Vec::new(), Vec::new());
        for (ti, &t) in threads.iter().enumerate() {
            let ctx = Ctx::with(isa, t);
            let mut s = Scratch::new();
            let (mut best_total, mut best_cpu) = (f64::INFINITY, f64::INFINITY);
            // Warm-up of at least --warmup-ms: on the shared 2-vCPU VM the first few hundred ms of
            // 2-thread passes were seen taking the 1-thread wall time at twice its on-CPU time
            // (both threads running at half speed), then dropping to half.
            let w0 = Instant::now();
            while w0.elapsed().as_millis() < warmup_ms as u128 {
                black_box(net.forward(st, &ctx, &mut s, x).unwrap());
            }
            for rep in 0..=reps {
                let mut steps: Vec<(&'static str, f64)> = Vec::new();
                let c0 = process_cpu_secs();
                let t0 = Instant::now();
                let mut last = t0;
                black_box(
                    net.forward_marked(st, &ctx, &mut s, x, &mut |name| {
                        let now = Instant::now();
                        steps.push((name, (now - last).as_secs_f64() * 1e3));
                        last = now;
                    })
                    .unwrap(),
                );
                let total = t0.elapsed().as_secs_f64() * 1e3;
                let cpu = (process_cpu_secs() - c0) * 1e3;
                if print_passes {
                    eprintln!("{t} threads, pass {rep}: {total:.2} ms wall, {cpu:.2} ms on-CPU");
                }
                if rep == 0 {
                    continue; // warm-up
                }
                best_total = best_total.min(total);
                best_cpu = best_cpu.min(cpu);
                for (i, (name, ms)) in steps.into_iter().enumerate() {
                    if table.len() <= i {
                        table.push((name, Vec::new()));
                    }
                    let row = &mut table[i].1;
                    if row.len() <= ti {
                        row.resize(ti + 1, f64::INFINITY);
                    }
                    row[ti] = row[ti].min(ms);
                }
            }
            totals.push(best_total);
            cpus.push(best_cpu);
        }
        let algos = net.step_algorithms();
        let head: Vec<String> = threads.iter().map(|t| format!("{t} thr ms")).collect();
        println!("{:<22} {:<18} {}  speed-up", "step", "algorithm", head.join("  "));
        let mut sums = vec![0.0; threads.len()];
        for (name, row) in &table {
            let algo = algos.iter().find(|(n, _)| n == name).map_or("-", |(_, a)| *a);
            let cells: Vec<String> = row.iter().map(|v| format!("{v:>9.3}")).collect();
            for (s, v) in sums.iter_mut().zip(row) {
                *s += v;
            }
            let sp = if row.len() > 1 { format!("{:.2}x", row[0] / row[row.len() - 1]) } else { String::new() };
            println!("{name:<22} {algo:<18} {}  {sp}", cells.join("  "));
        }
        let cells: Vec<String> = sums.iter().map(|v| format!("{v:>9.3}")).collect();
        println!("{:<22} {:<18} {}  {:.2}x", "sum of best steps", "", cells.join("  "), sums[0] / sums[sums.len() - 1]);
        let cells: Vec<String> = totals.iter().map(|v| format!("{v:>9.3}")).collect();
        println!("{:<22} {:<18} {}  {:.2}x", "best whole pass", "", cells.join("  "), totals[0] / totals[totals.len() - 1]);
        let cells: Vec<String> = cpus.iter().map(|v| format!("{v:>9.3}")).collect();
        println!("{:<22} {:<18} {}", "best on-CPU (process)", "", cells.join("  "));
    });
}

/// The encoder alone, `--reps` passes on `--threads` threads (for profilers); prints the best.
fn encode(args: &[String]) {
    let (model, input) = (&args[2], &args[3]);
    let reps: usize = arg(args, "--reps").map_or(50, |v| v.parse().expect("--reps N"));
    let threads: usize = arg(args, "--threads").map_or(1, |v| v.parse().expect("--threads T"));
    let bytes = std::fs::read(model).unwrap();
    let x = read_f32(input);
    let e = engine(&bytes, None, threads, packing(args), Precision::F32);
    let b = best_of(reps, threads, || {
        black_box(e.encode_tensor(&x).unwrap());
    });
    println!("encoder, {threads} threads: best {:.3} ms wall, {:.3} ms on-CPU", b.wall_ms, b.cpu_ms);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("prepare") => prepare(args.get(2).expect("prepare DIR")),
        Some("time") if args.len() >= 4 => time(&args),
        Some("rss") if args.len() >= 4 => rss(&args),
        Some("profile") if args.len() >= 4 => profile(&args),
        Some("layers") if args.len() >= 4 => layers(&args),
        Some("encode") if args.len() >= 4 => encode(&args),
        Some("peak") => peak(&args),
        _ => {
            eprintln!("usage: bench_engine prepare DIR | time MODEL INPUT [--reps N] [--packing P] [--isa I] | rss MODEL INPUT [--packing P] [--threads T] | peak [--isa I]");
            std::process::exit(2);
        }
    }
}
