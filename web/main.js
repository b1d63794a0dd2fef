// The page: UI, gallery, drag-and-drop, downloads. All inference happens in worker.js.
//
// A photo without alpha opens the cut-out editor (prompt.js): the user drags a box around the object
// and paints corrections, the worker cuts it out (the core's GrabCut, segmentBox) and shows the mask;
// "Reconstruct" then frames the photo with that box prompt. Images with alpha reconstruct at once.
//
// URL parameters: ?flavour=relaxed|simd|baseline caps the wasm build (the worker loads the best one
// the browser supports, no better than that: relaxed -> simd -> baseline); ?simd=0 is
// ?flavour=baseline (?simd=1: any build, as without the parameter),
// ?model=test uses the random test model even when the default model is present, ?nosw skips the
// service worker that keeps the page usable offline.

import { Viewer } from "./viewer.js";
import { writeGlb } from "./glb.js";
import { PromptEditor } from "./prompt.js";

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);

const STAGE_ROWS = [
  ["encoderMs", "encoder (ResNet-18)"],
  ["deform1Ms", "stage 1: deform"],
  ["sample1Ms", "stage 1: sample surface"],
  ["estimate1Ms", "stage 1: estimate error"],
  ["prune1Ms", "stage 1: prune"],
  ["deform2Ms", "stage 2: deform"],
  ["sample2Ms", "stage 2: sample surface"],
  ["estimate2Ms", "stage 2: estimate error"],
  ["prune2Ms", "stage 2: prune"],
  ["refineMs", "stage 3: refine boundary"],
  ["totalMs", "total"],
];

const app = {
  state: "loading",
  manifest: null,
  info: null,
  lastResult: null,
  errors: [],
  viewer: null,
  worker: null,
  nextId: 1,
  pending: new Map(),
  busySince: 0,
  runs: 0, // reconstructions finished (successfully or not)
  prompt: null, // the cut-out editor (PromptEditor): box, strokes, mask, segments, ...
  promptImage: null, // { name, width, height } of the photo in the editor
};
window.tmnet = app; // for the headless test and for poking around in the console

function setState(state, message) {
  app.state = state;
  document.body.dataset.state = state;
  if (message !== undefined) $("status").textContent = message;
  const busy = state === "busy" || state === "loading";
  for (const el of document.querySelectorAll(".gallery button")) el.disabled = busy;
  $("file").disabled = busy;
  updatePromptButtons();
}

/** 12345 -> "12 345" (narrow no-break spaces). */
function fmtCount(n) {
  return String(Math.round(n)).replace(/\B(?=(\d{3})+(?!\d))/g, "\u202f");
}

function fmtMs(ms) {
  return ms >= 1000 ? `${(ms / 1000).toFixed(2)} s` : `${ms.toFixed(1)} ms`;
}

function showError(message) {
  app.errors.push(message);
  setState("error", message);
  $("progress").hidden = true;
}

// ------------------------------------------------------------------ worker

function startWorker(model) {
  const worker = new Worker(new URL("./worker.js", import.meta.url), { type: "module" });
  app.worker = worker;
  worker.onerror = (e) => showError(`worker failed: ${e.message || "could not start (does this browser support module workers?)"}`);
  worker.onmessage = (e) => onWorkerMessage(e.data);
  const maxFlavour = params.get("flavour") || (params.get("simd") === "0" ? "baseline" : undefined);
  // The checksum in the URL keys the Cache API entry, so a changed model is fetched again.
  const modelUrl = model.checksum ? `${model.url}?v=${model.checksum}` : model.url;
  worker.postMessage({ type: "init", modelUrl, modelName: model.name, maxFlavour });
}

function onWorkerMessage(msg) {
  if (msg.type === "status") {
    if (app.state !== "busy") $("status").textContent = msg.message;
    const p = $("progress");
    if (msg.total) {
      p.hidden = false;
      p.max = msg.total;
      p.value = msg.loaded;
    }
    return;
  }
  if (msg.type === "ready") {
    app.info = msg.info;
    $("progress").hidden = true;
    const i = msg.info;
    const capped = i.maxFlavour && i.maxFlavour !== i.flavour ? ` (asked for at most ${i.maxFlavour})` : "";
    $("simd").textContent = i.relaxedSimdBuild
      ? "on (relaxed-simd build)"
      : i.simdBuild
        ? i.relaxedSimdSupported ? "on (simd128 build, forced)" : "on (simd128 build; this browser has no relaxed SIMD)"
        : i.simdSupported ? "off (forced baseline build)" : "off (this browser has no wasm SIMD)";
    $("simd").className = i.simdBuild ? "on" : "off";
    $("flavour").textContent = `${i.flavour}${capped}`;
    $("timings-build").textContent = `(${i.flavour} build, ${i.isa} kernels)`;
    $("isa").textContent = i.isa;
    $("model").textContent = `${i.config.name} (${(i.modelBytes / 1e6).toFixed(2)} MB, ${i.config.inputSize} px, ${i.modelCached ? "from cache" : "downloaded"})`;
    renderTimings(null, i.loadMs);
    setState("ready", `Ready: tmnet-lite ${i.version}, ${i.isa} kernels. Drop an image or pick a sample.`);
    return;
  }
  const waiter = app.pending.get(msg.id);
  if (msg.type === "error") {
    if (waiter) app.pending.delete(msg.id), waiter.reject(msg);
    // A quiet request shows its own error (the cut-out editor, next to the photo).
    if (!waiter?.quiet) showError(`${msg.phase} failed: ${msg.message}`);
    else app.errors.push(`${msg.phase} failed: ${msg.message}`);
    return;
  }
  if (waiter) {
    app.pending.delete(msg.id);
    waiter.resolve(msg);
  }
}

function request(msg, transfer = [], { quiet = false } = {}) {
  const id = app.nextId++;
  return new Promise((resolve, reject) => {
    app.pending.set(id, { resolve, reject, quiet });
    app.worker.postMessage({ ...msg, id }, transfer);
  });
}

// ------------------------------------------------------------------ reconstruct

function readOptions() {
  const o = {};
  const seed = $("opt-seed").value.trim();
  if (seed) {
    try {
      o.seed = BigInt(seed);
    } catch {
      throw new Error(`seed '${seed}' is not an integer`);
    }
  }
  const stages = $("opt-stages").value;
  if (stages) o.stages = Number(stages);
  if (!$("opt-prune").checked) o.prune = false;
  return o;
}

function showPreview(bytes, name) {
  const img = $("preview");
  if (img.src.startsWith("blob:")) URL.revokeObjectURL(img.src);
  img.src = URL.createObjectURL(new Blob([bytes]));
  img.alt = name;
  img.hidden = false;
  $("drop-hint").hidden = true;
}


/** The form's options, or null after showing why they are invalid. */
function readOptionsOrShowError() {
  try {
    return readOptions();
  } catch (e) {
    showError(e.message);
    return null;
  }
}
/**
 * Open an image file given as bytes: an image with alpha is reconstructed at once (resolves with
 * the result message); a photo without alpha opens the cut-out editor (resolves with the decoded
 * image's description), to be reconstructed from the editor's "Reconstruct".
 */
async function run(bytes, name) {
  if (app.state === "busy" || app.state === "loading") return null;
  const options = readOptionsOrShowError();
  if (!options) return null;
  showPreview(bytes, name);
  const copy = bytes.slice(0);
  app.busySince = performance.now();
  setState("busy", `Decoding ${name}…`);
  let img;
  try {
    img = await request({ type: "load", bytes: copy, name }, [copy]);
  } catch {
    closePrompt();
    app.runs++;
    return null; // already shown by onWorkerMessage
  }
  if (img.opaque) {
    openPrompt(img);
    return img;
  }
  closePrompt();
  return reconstruct(name, options, { decoded: true });
}

/** Reconstruct the image the worker holds (the last one opened). Resolves with the result message. */
async function reconstruct(name, options, { decoded = false } = {}) {
  if (!decoded) app.busySince = performance.now();
  setState("busy", `Reconstructing ${name}…`);
  const ticker = setInterval(() => {
    $("status").textContent = `Reconstructing ${name}… ${((performance.now() - app.busySince) / 1000).toFixed(1)} s`;
  }, 100);
  try {
    const res = await request({ type: "reconstruct", name, options });
    app.lastResult = res;
    showResult(res);
    const wall = performance.now() - app.busySince;
    // The core frames the image as the CLI and the C API do; say where the silhouette came from.
    const fr = res.framing;
    const framing = fr ? ` Silhouette: ${silhouetteText(fr)}.${fr.warnings.map((w) => ` Warning: ${w.message}.`).join("")}` : "";
    if (app.promptImage) promptMessage(`Reconstructed: ${res.stats.faces} faces. Silhouette: ${fr ? silhouetteText(fr) : "none"}.`);
    setState("done", `${name}: ${res.stats.faces} faces, ${res.stats.vertices} vertices in ${fmtMs(res.timings.totalMs)} (${fmtMs(wall)} with ${decoded ? "decoding and " : ""}transfer).${framing}`);
    return res;
  } catch (e) {
    return null; // already shown by onWorkerMessage
  } finally {
    clearInterval(ticker);
    app.runs++;
  }
}

/** "box, 12 345 px": where the silhouette came from and its area in source pixels. */
function silhouetteText(fr) {
  return fr.maskArea ? `${fr.maskSource}, ${fmtCount(fr.maskArea)} px` : fr.maskSource;
}

function showResult(res) {
  const { mesh, stats } = res;
  $("viewer-empty").hidden = true;
  app.viewer.show(mesh);
  $("stat-vertices").textContent = stats.vertices;
  $("stat-faces").textContent = stats.faces;
  $("stat-pruned").textContent = `${stats.pruned1} + ${stats.pruned2} of ${mesh.faceStage.length}`;
  $("stat-boundary").textContent = `${mesh.boundaryVertices.length} vertices (${stats.refinedVertices} refined)`;
  $("stat-silhouette").textContent = res.framing ? silhouetteText(res.framing) : "none (not framed)";
  renderTimings(res.timings, null, res.image);
  for (const b of ["dl-obj", "dl-ply", "dl-glb"]) $(b).disabled = false;
}

function renderTimings(t, load, image) {
  const body = $("timings").tBodies[0];
  body.textContent = "";
  const row = (label, ms, cls) => {
    const tr = body.insertRow();
    tr.className = cls || "";
    tr.insertCell().textContent = label;
    tr.insertCell().textContent = fmtMs(ms);
  };
  const l = load || app.info?.loadMs;
  if (l) {
    row("load wasm", l.wasm, "load");
    row(app.info?.modelCached ? "model (cache)" : "model (download)", l.model, "load");
    row("parse weights", l.parse, "load");
  }
  if (image) row(`decode image (${image.decoder})`, image.decodeMs, "load");
  if (t) for (const [k, label] of STAGE_ROWS) row(label, t[k], k === "totalMs" ? "total" : "");
}

// ------------------------------------------------------------------ downloads

function download(bytes, filename, type) {
  const url = URL.createObjectURL(new Blob([bytes], { type }));
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.appendChild(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}

function baseName() {
  const n = app.lastResult?.name || "mesh";
  return n.replace(/\.[^.]*$/, "") || "mesh";
}

// The worker keys exports by the result's id.
async function exportBytes(format) {
  const res = app.lastResult;
  if (!res) return null;
  if (format === "glb") return writeGlb(res.mesh.positions, res.mesh.indices, { name: baseName() });
  const id = res.id;
  return new Promise((resolve, reject) => {
    app.pending.set(id, { resolve: (m) => resolve(m.bytes), reject });
    app.worker.postMessage({ type: "export", id, format });
  });
}
app.exportBytes = exportBytes;

function wireDownloads() {
  const types = { obj: "model/obj", ply: "application/octet-stream", glb: "model/gltf-binary" };
  for (const f of ["obj", "ply", "glb"]) {
    $(`dl-${f}`).addEventListener("click", async () => {
      const bytes = await exportBytes(f);
      if (bytes) download(bytes, `${baseName()}.${f}`, types[f]);
    });
  }
}

// ------------------------------------------------------------------ cut-out editor (photos)

function promptMessage(text, error = false) {
  const el = $("prompt-msg");
  el.textContent = text;
  el.classList.toggle("error", error);
}

function openPrompt(img) {
  app.promptImage = { name: img.name, width: img.width, height: img.height };
  document.body.classList.add("prompting");
  $("prompt-panel").hidden = false; // before open(): the canvas is sized to the panel
  $("preview").hidden = true; // the editor shows the photo
  $("drop-hint").hidden = false;
  $("prompt-size").textContent = `${img.name}, ${img.width}×${img.height}`;
  app.prompt.open({ width: img.width, height: img.height, rgba: img.rgba });
  app.prompt.setMode("box");
  promptMessage(`Drag a box around the object. Brush radius: ${app.prompt.radius} px.`);
  setState("prompt", `${img.name} (${img.width}x${img.height}) has no alpha channel: drag a box around the object, correct the cut-out with the brushes if needed, then press Reconstruct.`);
}

function closePrompt() {
  if (!app.promptImage) return;
  app.promptImage = null;
  app.prompt.close();
  document.body.classList.remove("prompting");
  $("prompt-panel").hidden = true;
  promptMessage("");
}

function updatePromptButtons() {
  const p = app.prompt;
  if (!p) return;
  for (const b of document.querySelectorAll("#prompt-panel [data-mode]")) {
    b.setAttribute("aria-checked", String(b.dataset.mode === p.mode));
    // The brushes correct a box's cut-out: there is nothing to correct without a box.
    if (b.dataset.mode !== "box") b.disabled = !p.box;
  }
  $("clear-strokes").disabled = !p.strokeCount;
  $("reconstruct").disabled = !p.image || app.state === "busy" || app.state === "loading";
}

/** Cut the object out for the editor's box and strokes (in the worker); one cut at a time, the
 * latest prompt wins. */
async function segment() {
  const p = app.prompt;
  if (!p.box) return;
  if (p.segmenting) {
    p.again = true;
    return;
  }
  p.segmenting = true;
  p.again = false;
  const revision = p.revision;
  const strokes = p.strokeCount ? p.strokes.slice() : undefined;
  promptMessage("Cutting out…");
  try {
    const r = await request({ type: "segment", box: p.box.slice(), strokes }, strokes ? [strokes.buffer] : [], { quiet: true });
    if (revision === p.revision) {
      p.lastError = null;
      p.setMask(r.mask);
      const pct = (100 * p.maskArea) / (p.width * p.height);
      const strokesNote = p.strokeCount ? ` with ${p.strokeCount} stroke${p.strokeCount > 1 ? "s" : ""}` : "";
      promptMessage(`Cut-out${strokesNote}: ${fmtCount(p.maskArea)} px (${pct.toFixed(1)} % of the photo) in ${fmtMs(r.ms)}. Correct it with the brushes (radius ${p.radius} px) or press Reconstruct.`);
    }
  } catch (e) {
    if (revision === p.revision) {
      p.lastError = e.message;
      p.setMask(null);
      promptMessage(`Cut-out failed: ${e.message}`, true);
    }
  } finally {
    p.segmenting = false;
    p.segments++;
    if (p.again) segment();
  }
}

async function reconstructPrompt() {
  const p = app.prompt;
  if (!p.image || app.state === "busy" || app.state === "loading") return null;
  const options = readOptionsOrShowError();
  if (!options) return null;
  if (p.box) {
    options.box = p.box.slice();
    if (p.strokeCount) options.strokes = p.strokes.slice();
  } else {
    promptMessage("No box: the silhouette is estimated from the border colour (unreliable on cluttered photos).");
  }
  return reconstruct(app.promptImage.name, options);
}

function wirePrompt() {
  app.prompt = new PromptEditor($("prompt-canvas"), $("prompt-stage"), {
    onPrompt: () => segment(),
    onMessage: (text, error) => promptMessage(text, error),
    onChange: () => updatePromptButtons(),
  });
  for (const b of document.querySelectorAll("#prompt-panel [data-mode]")) {
    b.addEventListener("click", () => app.prompt.setMode(b.dataset.mode));
  }
  $("clear-strokes").addEventListener("click", () => app.prompt.clearStrokes());
  $("show-mask").addEventListener("change", (e) => app.prompt.setOverlay(e.target.checked));
  $("reconstruct").addEventListener("click", () => reconstructPrompt());
}

// ------------------------------------------------------------------ inputs

function wireInputs() {
  const drop = $("drop");
  $("file").addEventListener("change", async (e) => {
    const file = e.target.files[0];
    if (file) await run(await file.arrayBuffer(), file.name);
    e.target.value = "";
  });
  for (const ev of ["dragenter", "dragover"]) {
    drop.addEventListener(ev, (e) => {
      e.preventDefault();
      drop.classList.add("over");
    });
  }
  for (const ev of ["dragleave", "drop"]) drop.addEventListener(ev, () => drop.classList.remove("over"));
  drop.addEventListener("drop", async (e) => {
    e.preventDefault();
    const file = e.dataTransfer.files[0];
    if (file) await run(await file.arrayBuffer(), file.name);
  });
  drop.addEventListener("keydown", (e) => {
    if (e.key === "Enter" || e.key === " ") $("file").click();
  });
  const view = (id, key) => $(id).addEventListener("change", (e) => app.viewer.set({ [key]: e.target.checked }));
  view("wireframe", "wireframe");
  view("by-stage", "byStage");
  view("show-ghosts", "ghosts");
  view("show-boundary", "boundary");
}

function buildGallery(samples) {
  const g = $("gallery");
  g.textContent = "";
  for (const s of samples) {
    const b = document.createElement("button");
    b.type = "button";
    b.title = s.name;
    b.dataset.name = s.name;
    const img = document.createElement("img");
    img.src = s.url;
    img.alt = s.name;
    img.loading = "lazy";
    b.appendChild(img);
    b.addEventListener("click", async () => {
      const resp = await fetch(s.url);
      if (!resp.ok) return showError(`could not load sample ${s.url}: HTTP ${resp.status}`);
      await run(await resp.arrayBuffer(), s.name);
    });
    g.appendChild(b);
  }
  if (!samples.length) g.textContent = "No bundled samples.";
}

// ------------------------------------------------------------------ start

async function main() {
  try {
    app.viewer = new Viewer($("viewer"));
  } catch (e) {
    $("viewer-empty").textContent = `3D view unavailable (WebGL): ${e.message}`;
  }
  wirePrompt();
  wireInputs();
  wireDownloads();
  let manifest;
  try {
    const resp = await fetch("pkg/manifest.json", { cache: "no-cache" });
    if (!resp.ok) throw new Error(`HTTP ${resp.status}`);
    manifest = await resp.json();
  } catch (e) {
    return showError(`pkg/manifest.json is missing (${e.message}): build the demo with scripts/web.sh`);
  }
  app.manifest = manifest;
  buildGallery(manifest.samples || []);
  const useTest = params.get("model") === "test";
  const model = useTest ? manifest.testModel : manifest.model;
  const note = useTest && !manifest.model.test ? "Using the random-weights test model (?model=test): the meshes show the pipeline, not a real reconstruction." : model.note;
  if (note) {
    $("model-note").hidden = false;
    $("model-note").textContent = note;
  }
  app.model = model;
  if ("serviceWorker" in navigator && !params.has("nosw")) {
    navigator.serviceWorker.register("sw.js").catch(() => {});
  }
  startWorker(model);
}

window.addEventListener("error", (e) => app.errors.push(String(e.message)));
window.addEventListener("unhandledrejection", (e) => app.errors.push(String(e.reason?.message || e.reason)));
app.run = run;
app.segment = segment;
main();
