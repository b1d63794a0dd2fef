// Module Web Worker: every wasm call runs here, so the page never freezes.
//
// Protocol (page -> worker):
//   { type: "init", modelUrl, modelName, maxFlavour? }         load the wasm build + the model
//       maxFlavour "relaxed" | "simd" | "baseline": the best build to consider (default: any);
//       the worker loads the best one this engine validates (web/features.js)
//   { type: "load", id, bytes: ArrayBuffer, name }              decode an image file and keep it
//   { type: "segment", id, box: [x, y, w, h], strokes? }       the core's GrabCut on the kept image
//       (segmentBox; strokes: Uint8Array, one value per pixel, 0 none, 1 background, 2 object)
//   { type: "reconstruct", id, bytes?: ArrayBuffer, name, options }  reconstruct an image file, or
//       the kept image when bytes is absent; options may hold box and strokes (a box prompt)
//   { type: "export", id, format: "obj" | "ply" }              bytes of the last result
// (worker -> page):
//   { type: "status", phase, message, loaded?, total? }         progress
//   { type: "ready", info }                                     after init
//   { type: "loaded", id, name, width, height, decoder, decodeMs, opaque, rgba }  rgba (transferred
//       Uint8ClampedArray, straight RGBA8) only for an opaque image: the page shows it to be boxed
//   { type: "mask", id, mask, ms }                              mask: Uint8Array, width * height
//   { type: "result", id, mesh, timings, stats, image, framing }  typed arrays are transferred;
//       framing: how the core framed the image (maskSource, crop, bbox, warnings), as the CLI does
//   { type: "export", id, format, bytes }
//   { type: "error", id?, phase, message, kind? }              a TmnetError carries the core's kind

import { decodePng, isPng } from "./png.js";
import { pickFlavour, relaxedSimdSupported, simdSupported } from "./features.js";

const MODEL_CACHE = "tmnet-lite-models-v1";

let wasm = null; // the imported wasm-bindgen module
let engine = null; // Reconstructor
let last = null; // { id, result: MeshResult }
let image = null; // the last decoded image: { name, width, height, data, decoder, decodeMs }

const post = (msg, transfer = []) => self.postMessage(msg, transfer);
const status = (phase, message, extra = {}) => post({ type: "status", phase, message, ...extra });

function errorMessage(e) {
  if (e && typeof e === "object" && "message" in e) return String(e.message);
  return String(e);
}

/** Fetch `url` once and keep it in the Cache API; later loads (also offline) come from the cache. */
async function fetchModel(url) {
  const absolute = new URL(url, self.location.href).href;
  let cache = null;
  try {
    cache = await caches.open(MODEL_CACHE);
  } catch {
    cache = null; // Cache API unavailable (e.g. an insecure origin): download every time
  }
  if (cache) {
    const hit = await cache.match(absolute);
    if (hit) {
      const bytes = new Uint8Array(await hit.arrayBuffer());
      status("model", `model loaded from the browser cache (${(bytes.length / 1e6).toFixed(2)} MB)`, { loaded: bytes.length, total: bytes.length, cached: true });
      return { bytes, cached: true };
    }
  }
  const resp = await fetch(absolute);
  if (!resp.ok) throw new Error(`fetching the model ${url} failed: HTTP ${resp.status}`);
  const total = Number(resp.headers.get("content-length")) || 0;
  const reader = resp.body.getReader();
  const parts = [];
  let loaded = 0;
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    parts.push(value);
    loaded += value.length;
    status("model", `downloading the model: ${(loaded / 1e6).toFixed(2)}${total ? ` / ${(total / 1e6).toFixed(2)}` : ""} MB`, { loaded, total });
  }
  const bytes = new Uint8Array(loaded);
  let o = 0;
  for (const p of parts) bytes.set(p, o), (o += p.length);
  if (cache) {
    try {
      await cache.put(absolute, new Response(bytes, { headers: { "content-type": "application/octet-stream" } }));
      // Drop older versions of the same file (same path, another ?v=checksum).
      const path = new URL(absolute).pathname;
      for (const key of await cache.keys()) {
        if (key.url !== absolute && new URL(key.url).pathname === path) await cache.delete(key);
      }
    } catch (e) {
      status("model", `could not store the model in the cache: ${errorMessage(e)}`);
    }
  }
  return { bytes, cached: false };
}

async function init({ modelUrl, modelName, maxFlavour }) {
  const pick = pickFlavour(maxFlavour || undefined);
  status("wasm", `loading the ${pick.label} WebAssembly build`);
  const t0 = performance.now();
  wasm = await import(`./pkg/${pick.dir}/tmnet_lite_wasm.js`);
  await wasm.default();
  // The module says what it was compiled as; a mismatch would be a packaging error.
  const flavour = wasm.buildFlavour();
  if (flavour !== pick.name) throw new Error(`pkg/${pick.dir} holds the ${flavour} build, expected ${pick.name}`);
  const tWasm = performance.now() - t0;
  const t1 = performance.now();
  const { bytes, cached } = await fetchModel(modelUrl);
  const tFetch = performance.now() - t1;
  status("model", "parsing the weights");
  const t2 = performance.now();
  engine = new wasm.Reconstructor(bytes);
  const tParse = performance.now() - t2;
  post({
    type: "ready",
    info: {
      version: wasm.version(),
      simdBuild: wasm.isSimdBuild(),
      relaxedSimdBuild: wasm.isRelaxedSimdBuild(),
      simdSupported: simdSupported(),
      relaxedSimdSupported: relaxedSimdSupported(),
      flavour,
      flavourLabel: pick.label,
      maxFlavour: maxFlavour || null,
      isa: engine.isa,
      config: engine.config(),
      modelName,
      modelUrl,
      modelBytes: bytes.length,
      modelCached: cached,
      loadMs: { wasm: tWasm, model: tFetch, parse: tParse },
    },
  });
}

/** Decode an image file to straight-alpha RGBA8: exact for PNG, the browser's decoder otherwise. */
async function decodeImage(buffer) {
  const bytes = new Uint8Array(buffer);
  if (isPng(bytes)) {
    const img = await decodePng(buffer);
    if (img) return { ...img, decoder: "png.js" };
  }
  const bitmap = await createImageBitmap(new Blob([bytes]), { premultiplyAlpha: "none", colorSpaceConversion: "none" });
  const canvas = new OffscreenCanvas(bitmap.width, bitmap.height);
  const ctx = canvas.getContext("2d", { willReadFrequently: true });
  ctx.drawImage(bitmap, 0, 0);
  const data = ctx.getImageData(0, 0, bitmap.width, bitmap.height).data;
  return { width: bitmap.width, height: bitmap.height, data, decoder: "browser" };
}

async function decodeAndKeep(bytes, name) {
  status("decode", `decoding ${name}`);
  image = null;
  const t0 = performance.now();
  const img = await decodeImage(bytes);
  image = { name, ...img, decodeMs: performance.now() - t0 };
  return image;
}

/** True when every pixel is opaque: the image has no silhouette of its own (a photo). */
function isOpaque(data) {
  for (let i = 3; i < data.length; i += 4) if (data[i] !== 255) return false;
  return true;
}

const rgbaBytes = (img) => new Uint8Array(img.data.buffer, img.data.byteOffset, img.data.byteLength);

async function load({ id, bytes, name }) {
  const img = await decodeAndKeep(bytes, name);
  const opaque = isOpaque(img.data);
  const rgba = opaque ? new Uint8ClampedArray(img.data) : null;
  post(
    { type: "loaded", id, name, width: img.width, height: img.height, decoder: img.decoder, decodeMs: img.decodeMs, opaque, rgba },
    rgba ? [rgba.buffer] : [],
  );
}

function segment({ id, box, strokes }) {
  if (!wasm) throw new Error("the module is not loaded yet");
  if (!image) throw new Error("no image is loaded");
  const t0 = performance.now();
  const mask = wasm.segmentBox(rgbaBytes(image), image.width, image.height, box, strokes || undefined);
  post({ type: "mask", id, mask, ms: performance.now() - t0 }, [mask.buffer]);
}

async function reconstruct({ id, bytes, name, options }) {
  if (!engine) throw new Error("the model is not loaded yet");
  const img = bytes ? await decodeAndKeep(bytes, name) : image;
  if (!img) throw new Error("no image is loaded");
  status("reconstruct", `reconstructing ${name} (${img.width}x${img.height})`);
  const result = engine.reconstruct(rgbaBytes(img), img.width, img.height, options || undefined);
  if (last) last.result.free();
  last = { id, result };
  const mesh = {
    positions: result.positions(),
    indices: result.indices(),
    templatePositions: result.templatePositions(),
    templateIndices: result.templateIndices(),
    faceStage: result.faceStage(),
    boundaryVertices: result.boundaryVertices(),
  };
  const transfer = Object.values(mesh).map((a) => a.buffer);
  post(
    {
      type: "result",
      id,
      name,
      mesh,
      timings: result.timings(),
      stats: result.stats(),
      isa: result.isa,
      image: { width: img.width, height: img.height, decoder: img.decoder, decodeMs: img.decodeMs },
      framing: result.framing(),
    },
    transfer,
  );
}

function exportMesh({ id, format }) {
  if (!last || last.id !== id) throw new Error("that result is no longer available");
  const bytes = format === "obj" ? last.result.toObj() : format === "ply" ? last.result.toPly() : null;
  if (!bytes) throw new Error(`unknown format ${format}`);
  post({ type: "export", id, format, bytes }, [bytes.buffer]);
}

// Messages are handled one at a time, in order.
let queue = Promise.resolve();
self.onmessage = (e) => {
  const msg = e.data;
  queue = queue.then(async () => {
    try {
      if (msg.type === "init") await init(msg);
      else if (msg.type === "load") await load(msg);
      else if (msg.type === "segment") segment(msg);
      else if (msg.type === "reconstruct") await reconstruct(msg);
      else if (msg.type === "export") exportMesh(msg);
      else throw new Error(`unknown message ${msg.type}`);
    } catch (err) {
      post({ type: "error", id: msg.id, phase: msg.type, message: errorMessage(err), kind: err && err.kind });
    }
  });
};
