// Node side of bench/run.sh: our wasm build (simd128, one thread) against onnxruntime-web (wasm
// backend, SIMD, 1 thread) on the same weights, alternating rounds, best of each.
//
// node bench/wasm/bench.mjs OUT_DIR   (OUT_DIR holds authors_f32.tmw, input.f32, encoder.onnx)
// Environment: BENCH_ROUNDS (3), BENCH_REPS (5).
import { readFileSync } from "node:fs";
import { createRequire } from "node:module";
import { performance } from "node:perf_hooks";
import * as ort from "onnxruntime-web";

const require = createRequire(import.meta.url);
const out = process.argv[2];
const rounds = Number(process.env.BENCH_ROUNDS || 3);
const reps = Number(process.env.BENCH_REPS || 5);
const ours = require("./pkg/tmnet_lite_wasm.js");

ort.env.wasm.numThreads = 1;
ort.env.wasm.simd = true;
ort.env.wasm.proxy = false;

const input = new Float32Array(readFileSync(`${out}/input.f32`).buffer.slice(0));
// The same image as RGBA pixels (ImageNet de-normalisation of the golden input): our API takes
// images; its preprocessing (a 224 -> 224 copy and normalisation) is inside the encoder time.
const mean = [0.485, 0.456, 0.406], std = [0.229, 0.224, 0.225];
const rgba = new Uint8Array(224 * 224 * 4);
for (let i = 0; i < 224 * 224; i++) {
  for (let c = 0; c < 3; c++) {
    rgba[4 * i + c] = Math.max(0, Math.min(255, Math.round((input[c * 224 * 224 + i] * std[c] + mean[c]) * 255)));
  }
  rgba[4 * i + 3] = 255;
}

const rec = new ours.Reconstructor(new Uint8Array(readFileSync(`${out}/authors_f32.tmw`)));
const sess = await ort.InferenceSession.create(readFileSync(`${out}/encoder.onnx`), {
  executionProviders: ["wasm"],
  graphOptimizationLevel: "all",
  executionMode: "sequential",
  intraOpNumThreads: 1,
});
const feeds = { image: new ort.Tensor("float32", input, [1, 3, 224, 224]) };

// On-CPU time of this process (the wasm of both runs on the main thread): the machine may be
// shared, so wall-clock times include waiting for a CPU.
const cpuMs = () => { const u = process.cpuUsage(); return (u.user + u.system) / 1e3; };
let oursEnc = Infinity, ortEnc = Infinity, oursFull = Infinity, faces = 0;
let oursEncCpu = Infinity, ortEncCpu = Infinity;
const encOnly = { stages: 1, prune: false };
for (let r = 0; r < rounds; r++) {
  rec.reconstruct(rgba, 224, 224, encOnly); // warm-up
  for (let i = 0; i < reps; i++) {
    const c0 = cpuMs();
    const m = rec.reconstruct(rgba, 224, 224, encOnly);
    const c1 = cpuMs();
    const t = m.timings();
    oursEnc = Math.min(oursEnc, t.encoderMs);
    // This call also runs the stage-1 head: its CPU time is split in the ratio of the wall times.
    oursEncCpu = Math.min(oursEncCpu, (c1 - c0) * t.encoderMs / t.totalMs);
    m.free();
  }
  await sess.run(feeds);
  for (let i = 0; i < reps; i++) {
    const c0 = cpuMs(), t0 = performance.now();
    await sess.run(feeds);
    ortEnc = Math.min(ortEnc, performance.now() - t0);
    ortEncCpu = Math.min(ortEncCpu, cpuMs() - c0);
  }
  const m = rec.reconstruct(rgba, 224, 224, {});
  oursFull = Math.min(oursFull, m.timings().totalMs);
  faces = m.faceCount;
  m.free();
  console.error(`# wasm round ${r + 1}/${rounds} done`);
}
const ratio = oursEnc / ortEnc;
console.log(`\nNode ${process.version}, onnxruntime-web ${ort.env.versions?.web ?? "1.31.1"} (wasm, SIMD, 1 thread), ours ${ours.isSimdBuild() ? "simd128" : "baseline"} build, isa ${rec.isa}; best of ${rounds} rounds x ${reps} runs\n`);
console.log("| wasm in Node | ours ms | onnxruntime-web ms | ratio | target | met |");
console.log("|---|---|---|---|---|---|");
const ratioCpu = oursEncCpu / ortEncCpu;
console.log(`| encoder, 1 thread (wall) | ${oursEnc.toFixed(2)} | ${ortEnc.toFixed(2)} | ${ratio.toFixed(2)}x | <= 0.75x | ${ratio <= 0.75 ? "yes" : "no"} |`);
console.log(`| encoder, 1 thread (on-CPU) | ${oursEncCpu.toFixed(2)} | ${ortEncCpu.toFixed(2)} | ${ratioCpu.toFixed(2)}x | <= 0.75x | ${ratioCpu <= 0.75 ? "yes" : "no"} |`);
console.log(`| full pipeline, 1 thread (ours, on the 8-bit RGBA image: ${faces} faces) | ${oursFull.toFixed(2)} | - | - | shown in the demo | - |`);
