#!/usr/bin/env node
// Helpers of scripts/lib-wasm.sh around wasm-opt (Node built-ins only).
//
//   node scripts/wasm-tool.mjs fix-table-exports FILE.wasm
//       binaryen 108 (Debian bookworm) writes the export of wasm-bindgen's externref table
//       (`__wbindgen_externrefs`) pointing at the funcref table; the module then fails to
//       instantiate ("WebAssembly.Table.set(): Argument 1 is invalid for table"). Points such an
//       export back at the module's externref table. Does nothing to a correct module.
//
//   node scripts/wasm-tool.mjs compare-native PKG_DIR NATIVE_MESH
//       Loads a built package and reconstructs the image that wasm/tests/native.rs used (the
//       sidecars NATIVE_MESH.{tmw,rgba,json} it writes): same face stages, same faces, vertices
//       within 1e-4 of the native mesh. Prints the largest difference.
//
//   node scripts/wasm-tool.mjs check REFERENCE_PKG_DIR CANDIDATE_PKG_DIR [MODEL.tmw]
//       Instantiates both wasm-bindgen `--target web` packages in Node and, given a model,
//       reconstructs the same synthetic image with each: the meshes must be bit-identical.
//       Exit 0 when the candidate is good.
//
//   node scripts/wasm-tool.mjs parity PKG_DIR MODEL.tmw IMAGE.pam OUT.obj
//       Reconstructs a PAM image (P7, RGB_ALPHA or RGB) with a built package on the generic
//       kernels (the default framing, default options) and writes the OBJ bytes: the wasm part of
//       scripts/test-parity.sh, which compares them with the CLI's and the C API's.
//
//   node scripts/wasm-tool.mjs probe simd|relaxed
//       Exit 0 when this Node validates the feature's probe module (web/features.js). For
//       relaxed, scripts/lib-wasm.sh tries it with and without --experimental-wasm-relaxed-simd.
//
//   node scripts/wasm-tool.mjs write-probe simd|relaxed FILE.wasm
//       Writes that probe module (scripts/lib-wasm.sh asks wasm-opt whether it can read it).

import { readFileSync, writeFileSync } from "node:fs";
import path from "node:path";
import { pathToFileURL } from "node:url";
import { RELAXED_SIMD_PROBE, SIMD_PROBE, relaxedSimdSupported, simdSupported } from "../web/features.js";

const EXTERNREF = 0x6f;
const EXPORTS_NAME = "__wbindgen_externrefs";

function readLeb(b, p) {
  let r = 0, s = 0, x;
  do {
    x = b[p++];
    r |= (x & 0x7f) << s;
    s += 7;
  } while (x & 0x80);
  return [r >>> 0, p];
}

function leb(n) {
  const out = [];
  do {
    let x = n & 0x7f;
    n >>>= 7;
    if (n) x |= 0x80;
    out.push(x);
  } while (n);
  return Buffer.from(out);
}

function sections(b) {
  if (b.readUInt32LE(0) !== 0x6d736100) throw new Error("not a wasm module");
  const list = [];
  let p = 8;
  while (p < b.length) {
    const id = b[p];
    const [size, body] = readLeb(b, p + 1);
    list.push({ id, start: p, body, end: body + size });
    p = body + size;
  }
  return list;
}

/** Element types of every table, imported ones first (module index order). */
function tableTypes(b, secs) {
  const types = [];
  const imp = secs.find((s) => s.id === 2);
  if (imp) {
    let [n, p] = readLeb(b, imp.body);
    for (let i = 0; i < n; i++) {
      let len;
      [len, p] = readLeb(b, p);
      p += len; // module
      [len, p] = readLeb(b, p);
      p += len; // field
      const kind = b[p++];
      if (kind === 0) [, p] = readLeb(b, p);
      else if (kind === 1) {
        types.push(b[p++]);
        const flags = b[p++];
        [, p] = readLeb(b, p);
        if (flags & 1) [, p] = readLeb(b, p);
      } else if (kind === 2) {
        const flags = b[p++];
        [, p] = readLeb(b, p);
        if (flags & 1) [, p] = readLeb(b, p);
      } else if (kind === 3) p += 2;
      else throw new Error(`unsupported import kind ${kind}`);
    }
  }
  const tab = secs.find((s) => s.id === 4);
  if (tab) {
    let [n, p] = readLeb(b, tab.body);
    for (let i = 0; i < n; i++) {
      if (b[p] === 0x40) throw new Error("tables with initialisers are not supported");
      types.push(b[p++]);
      const flags = b[p++];
      [, p] = readLeb(b, p);
      if (flags & 1) [, p] = readLeb(b, p);
    }
  }
  return types;
}

function fixTableExports(file) {
  const b = readFileSync(file);
  const secs = sections(b);
  const types = tableTypes(b, secs);
  const ext = secs.find((s) => s.id === 7);
  if (!ext) return console.log("fix-table-exports: no export section");
  const externTables = types.map((t, i) => (t === EXTERNREF ? i : -1)).filter((i) => i >= 0);
  let [n, p] = readLeb(b, ext.body);
  const entries = [];
  let fixed = 0;
  for (let i = 0; i < n; i++) {
    let len;
    [len, p] = readLeb(b, p);
    const name = b.subarray(p, p + len);
    p += len;
    const kind = b[p++];
    let index;
    [index, p] = readLeb(b, p);
    if (kind === 1 && name.toString() === EXPORTS_NAME && types[index] !== EXTERNREF && externTables.length === 1) {
      index = externTables[0];
      fixed++;
    }
    entries.push(Buffer.concat([leb(name.length), name, Buffer.from([kind]), leb(index)]));
  }
  if (!fixed) return console.log("fix-table-exports: table exports are consistent");
  const body = Buffer.concat([leb(n), ...entries]);
  const out = Buffer.concat([b.subarray(0, ext.start), Buffer.from([7]), leb(body.length), body, b.subarray(ext.end)]);
  writeFileSync(file, out);
  console.log(`fix-table-exports: pointed ${EXPORTS_NAME} at the externref table (binaryen bug)`);
}

/** A 80x80 RGBA test image: a shaded disc on a transparent background. */
function testImage() {
  const n = 80, px = new Uint8Array(n * n * 4);
  for (let y = 0; y < n; y++) {
    for (let x = 0; x < n; x++) {
      const dx = x - 40, dy = y - 44, i = (y * n + x) * 4;
      const inside = dx * dx * 4 + dy * dy * 9 < 30 * 30 * 4 || (Math.abs(dx) < 4 && y < 44);
      px[i] = 60 + x * 2;
      px[i + 1] = 200 - y;
      px[i + 2] = (x * y) % 251;
      px[i + 3] = inside ? 255 : 0;
    }
  }
  return px;
}

async function load(dir) {
  const m = await import(pathToFileURL(path.resolve(dir, "tmnet_lite_wasm.js")).href + `?${Math.random()}`);
  m.initSync({ module: readFileSync(path.resolve(dir, "tmnet_lite_wasm_bg.wasm")) });
  return m;
}

async function check(refDir, candDir, modelPath) {
  const ref = await load(refDir);
  const cand = await load(candDir);
  if (ref.version() !== cand.version() || ref.buildFlavour() !== cand.buildFlavour()) throw new Error("version or build flavour differs");
  try {
    new cand.Reconstructor(new Uint8Array([1, 2, 3]));
    throw new Error("bad weights did not throw");
  } catch (e) {
    if (e.name !== "TmnetError" || e.kind !== "format") throw new Error(`bad weights: unexpected error ${e}`);
  }
  if (!modelPath) return "instantiates";
  const model = readFileSync(modelPath);
  const img = testImage();
  const run = (m) => {
    const r = new m.Reconstructor(new Uint8Array(model));
    const res = r.reconstruct(img, 80, 80, { seed: 7n });
    const out = { pos: Buffer.from(res.positions().buffer), idx: Buffer.from(res.indices().buffer), faces: res.faceCount };
    res.free();
    r.free();
    return out;
  };
  const a = run(ref), b = run(cand);
  if (!a.pos.equals(b.pos) || !a.idx.equals(b.idx)) throw new Error(`meshes differ (${a.faces} vs ${b.faces} faces)`);
  return `instantiates and reconstructs bit-identically (${b.faces} faces)`;
}

/** The file wasm/tests/common/mod.rs `MeshFile::to_bytes` writes. */
function readMeshFile(b) {
  if (b.subarray(0, 8).toString("latin1") !== "TMWNMSH1") throw new Error("not a native mesh file");
  const nv = b.readUInt32LE(16), nf = b.readUInt32LE(20), ns = b.readUInt32LE(24);
  let o = 28;
  const pos = new Float32Array(nv * 3);
  for (let i = 0; i < nv * 3; i++, o += 4) pos[i] = b.readFloatLE(o);
  const idx = new Uint32Array(nf * 3);
  for (let i = 0; i < nf * 3; i++, o += 4) idx[i] = b.readUInt32LE(o);
  return { pos, idx, stage: new Uint8Array(b.subarray(o, o + ns)) };
}

async function compareNative(dir, meshPath) {
  const m = await load(dir);
  const meta = JSON.parse(readFileSync(`${meshPath}.json`, "utf8"));
  const native = readMeshFile(readFileSync(meshPath));
  const r = new m.Reconstructor(new Uint8Array(readFileSync(`${meshPath}.tmw`)));
  const res = r.reconstruct(new Uint8Array(readFileSync(`${meshPath}.rgba`)), meta.width, meta.height, { seed: BigInt(meta.seed) });
  const pos = res.positions(), idx = res.indices(), stage = res.faceStage();
  const isa = r.isa;
  res.free();
  r.free();
  const same = (a, b) => a.length === b.length && a.every((v, i) => v === b[i]);
  if (!same(stage, native.stage)) throw new Error(`${isa}: face stages differ from native (${meta.isa})`);
  if (!same(idx, native.idx)) throw new Error(`${isa}: faces differ from native (${idx.length / 3} vs ${native.idx.length / 3})`);
  if (pos.length !== native.pos.length) throw new Error(`${isa}: vertex counts differ`);
  let d = 0;
  for (let i = 0; i < pos.length; i++) d = Math.max(d, Math.abs(pos[i] - native.pos[i]));
  if (!(d <= 1e-4)) throw new Error(`${isa}: max vertex difference ${d} > 1e-4`);
  return `${path.basename(path.resolve(dir))} (${m.buildFlavour()} build, ${isa}) vs native (${meta.isa}): ${idx.length / 3} faces and ${pos.length / 3} vertices, faces identical, max vertex difference ${d.toExponential(2)}`;
}

/** A PAM (P7) file's pixels: { width, height, depth, data }. */
function readPam(b) {
  const end = b.indexOf("ENDHDR\n");
  if (b.subarray(0, 3).toString("latin1") !== "P7\n" || end < 0) throw new Error("not a PAM (P7) file");
  const head = Object.fromEntries(b.subarray(3, end).toString("latin1").trim().split("\n").map((l) => l.split(" ")));
  const [width, height, depth] = [head.WIDTH, head.HEIGHT, head.DEPTH].map(Number);
  if (head.MAXVAL !== "255" || !(depth === 3 || depth === 4)) throw new Error("PAM: MAXVAL 255 and depth 3 or 4 only");
  const data = new Uint8Array(b.subarray(end + 7, end + 7 + width * height * depth));
  if (data.length !== width * height * depth) throw new Error("PAM: truncated pixels");
  return { width, height, depth, data };
}

async function parity(dir, modelPath, pamPath, outPath) {
  const m = await load(dir);
  const img = readPam(readFileSync(pamPath));
  const r = m.Reconstructor.withOptions(new Uint8Array(readFileSync(modelPath)), { isa: "generic" });
  const res = img.depth === 4 ? r.reconstruct(img.data, img.width, img.height, {}) : r.reconstructRgb(img.data, img.width, img.height, {});
  const obj = res.toObj();
  const fr = res.framing();
  const msg = `${m.buildFlavour()} build, ${res.isa}: ${res.faceCount} faces, ${res.vertexCount} vertices, silhouette ${fr.maskSource}, ${obj.length} OBJ bytes`;
  res.free();
  r.free();
  writeFileSync(outPath, obj);
  return msg;
}

const [cmd, ...rest] = process.argv.slice(2);
try {
  if (cmd === "fix-table-exports") fixTableExports(rest[0]);
  else if (cmd === "check") console.log(`check: ${await check(rest[0], rest[1], rest[2])}`);
  else if (cmd === "compare-native") console.log(`compare-native: ${await compareNative(rest[0], rest[1])}`);
  else if (cmd === "parity" && rest.length === 4) console.log(`parity: ${await parity(...rest)}`);
  else if (cmd === "probe" && (rest[0] === "simd" || rest[0] === "relaxed")) {
    const ok = rest[0] === "simd" ? simdSupported() : relaxedSimdSupported();
    console.log(`probe ${rest[0]}: ${ok ? "supported" : "not supported"} (node ${process.version}${process.execArgv.length ? ` ${process.execArgv.join(" ")}` : ""})`);
    process.exit(ok ? 0 : 1);
  } else if (cmd === "write-probe" && (rest[0] === "simd" || rest[0] === "relaxed") && rest[1]) {
    writeFileSync(rest[1], rest[0] === "simd" ? SIMD_PROBE : RELAXED_SIMD_PROBE);
  } else throw new Error("usage: wasm-tool.mjs fix-table-exports FILE | check REF_DIR CAND_DIR [MODEL] | compare-native PKG_DIR NATIVE_MESH | parity PKG_DIR MODEL PAM OUT.obj | probe simd|relaxed | write-probe simd|relaxed FILE");
} catch (e) {
  console.error(`wasm-tool ${cmd}: ${e.message}`);
  process.exit(1);
}
