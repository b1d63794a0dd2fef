// Headless Chromium test of the demo (playwright-core driving the system Chromium; nothing is
// downloaded). Needs a built demo (scripts/web.sh --build-only, or scripts/test-browser.sh).
//
//   node web/test/browser.test.mjs [--out DIR]      (CHROMIUM=/path/to/chromium to override)
//
// Checks: the page loads without errors, the worker picks the SIMD build, a sample image fed
// through the file input gives exactly the face count the native engine gives (manifest.json),
// the canvas is not blank, the page stays responsive during inference, the gallery and the
// non-SIMD build (?simd=0) give the same mesh, OBJ / PLY / GLB downloads parse, and after one visit
// the model comes from the Cache API and the demo works offline. Saves screenshots in --out.

import { chromium } from "playwright-core";
import { mkdtempSync, mkdirSync, readFileSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { startServer } from "../serve.mjs";

const WEB = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "..");
const args = process.argv.slice(2);
const outIdx = args.indexOf("--out");
const OUT = path.resolve(outIdx >= 0 ? args[outIdx + 1] : path.join(WEB, "..", "target", "browser-test"));
const CHROMIUM = process.env.CHROMIUM || "/usr/bin/chromium";
const TIMEOUT = Number(process.env.TMNET_BROWSER_TIMEOUT_MS || 120_000);

let failures = 0;
const t0 = Date.now();
function check(cond, what, detail = "") {
  const tag = cond ? "ok  " : "FAIL";
  console.log(`${tag} ${what}${detail ? `: ${detail}` : ""}`);
  if (!cond) failures++;
  return cond;
}

const manifest = JSON.parse(readFileSync(path.join(WEB, "pkg", "manifest.json"), "utf8"));
const modelKey = manifest.model.test ? "test" : "default";
const sample = manifest.samples[0];
if (!sample) throw new Error("manifest.json lists no samples");

mkdirSync(OUT, { recursive: true });
const profile = mkdtempSync(path.join(tmpdir(), "tmnet-chromium-"));
const { server, url } = await startServer({ port: 0 });
console.log(`serving ${WEB} at ${url}; chromium ${CHROMIUM}; profile ${profile}`);

const context = await chromium.launchPersistentContext(profile, {
  executablePath: CHROMIUM,
  headless: true,
  viewport: { width: 1280, height: 800 },
  acceptDownloads: true,
  args: [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    // WebGL without a GPU: SwiftShader, which newer Chromium only allows when asked for.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
  ],
});

const consoleErrors = [];
function watch(page) {
  page.on("console", (m) => {
    if (m.type() === "error") consoleErrors.push(m.text());
  });
  page.on("pageerror", (e) => consoleErrors.push(String(e)));
}

async function waitState(page, states, timeout = TIMEOUT) {
  await page.waitForFunction((s) => s.includes(document.body.dataset.state), states, { timeout });
  return page.evaluate(() => ({ state: document.body.dataset.state, status: document.getElementById("status").textContent }));
}

async function openDemo(page, query = "") {
  await page.goto(url + query, { waitUntil: "load" });
  const s = await waitState(page, ["ready", "error"]);
  check(s.state === "ready", `demo ready${query ? ` (${query})` : ""}`, s.status);
  return page.evaluate(() => window.tmnet.info);
}

try {
  const page = await context.newPage();
  watch(page);

  // 1. Load, SIMD detection, model download.
  const info = await openDemo(page);
  check(info.simdBuild === true && info.isa === "simd128", "SIMD build chosen by feature detection", `${info.flavour}, kernels ${info.isa}`);
  check(info.modelCached === false, "model downloaded on the first visit", `${info.modelBytes} bytes`);
  const simdText = await page.textContent("#simd");
  check(/on/.test(simdText), "page shows SIMD on", simdText);

  // 2. Feed a sample image through the file input; the page must stay responsive meanwhile.
  const expected = sample.expected[modelKey];
  await page.setInputFiles("#file", path.join(WEB, "pkg", "samples", sample.name));
  const busy = await page.evaluate(async () => {
    // Count animation frames while the worker computes: a frozen page would show ~0.
    const start = performance.now();
    let frames = 0;
    while (document.body.dataset.state === "busy" && performance.now() - start < 60_000) {
      await new Promise((r) => requestAnimationFrame(r));
      frames++;
    }
    return { frames, ms: performance.now() - start };
  });
  let s = await waitState(page, ["done", "error"]);
  check(s.state === "done", "reconstruction finished", s.status);
  const res = await page.evaluate(() => {
    const r = window.tmnet.lastResult;
    return { faces: r.stats.faces, vertices: r.stats.vertices, indices: r.mesh.indices.length, timings: r.timings, decoder: r.image.decoder, isa: r.isa };
  });
  check(res.faces === expected.faces && res.indices === 3 * expected.faces, `face count equals the native engine's (${sample.name})`, `${res.faces} vs native ${expected.faces}`);
  check(res.vertices === expected.vertices, "vertex count equals the native engine's", `${res.vertices} vs native ${expected.vertices}`);
  check(res.decoder === "png.js", "PNG decoded exactly (png.js)", res.decoder);
  check(res.timings.totalMs > 0 && res.timings.encoderMs > 0, "per-stage timings measured", `total ${res.timings.totalMs.toFixed(1)} ms, encoder ${res.timings.encoderMs.toFixed(1)} ms`);
  check(busy.ms < 200 || busy.frames >= Math.min(5, busy.ms / 100), "page stayed responsive during inference", `${busy.frames} frames in ${busy.ms.toFixed(0)} ms`);
  const facesText = await page.textContent("#stat-faces");
  check(Number(facesText) === expected.faces, "page shows the face count", facesText);

  // 3. The canvas is not blank.
  const px = await page.evaluate(() => window.tmnet.viewer.pixelStats());
  check(px.fraction > 0.02 && px.colours > 8, "canvas is not blank", `${(100 * px.fraction).toFixed(1)}% non-background pixels, ${px.colours} colours, ${px.width}x${px.height}`);
  const shot = path.join(OUT, "demo.png");
  await page.screenshot({ path: shot });
  console.log(`screenshot: ${shot}`);

  // 4. Wireframe toggle changes the picture.
  await page.check("#wireframe");
  const wire = await page.evaluate(() => window.tmnet.viewer.pixelStats());
  check(Math.abs(wire.changed - px.changed) > 0.01 * px.width * px.height || wire.colours !== px.colours, "wireframe toggle changes the rendering", `${px.changed} -> ${wire.changed} pixels`);
  await page.screenshot({ path: path.join(OUT, "demo-wireframe.png") });
  await page.uncheck("#wireframe");

  // 5. Downloads: OBJ, PLY, GLB.
  const exports = {};
  for (const f of ["obj", "ply", "glb"]) {
    const [dl] = await Promise.all([page.waitForEvent("download", { timeout: 30_000 }), page.click(`#dl-${f}`)]);
    const file = path.join(OUT, `mesh.${f}`);
    await dl.saveAs(file);
    exports[f] = readFileSync(file);
  }
  const obj = exports.obj.toString("utf8");
  check(obj.split("\n").filter((l) => l.startsWith("f ")).length === expected.faces, "OBJ download has every face");
  const plyHead = exports.ply.subarray(0, 400).toString("latin1");
  check(plyHead.startsWith("ply\nformat binary_little_endian") && plyHead.includes(`element face ${expected.faces}\n`), "PLY download has every face");
  const glb = await page.evaluate(async (b64) => {
    const { GLTFLoader } = await import("three/addons/loaders/GLTFLoader.js");
    const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
    const gltf = await new GLTFLoader().parseAsync(bytes.buffer, "");
    let faces = 0, vertices = 0;
    gltf.scene.traverse((o) => {
      if (o.isMesh) (faces += o.geometry.index.count / 3), (vertices += o.geometry.attributes.position.count);
    });
    return { faces, vertices };
  }, exports.glb.toString("base64"));
  check(glb.faces === expected.faces && glb.vertices === expected.vertices, "GLB download parses in three.js GLTFLoader", `${glb.faces} faces, ${glb.vertices} vertices`);

  // 6. The gallery gives the same mesh for the same sample.
  await page.click(`#gallery button[data-name="${sample.name}"]`);
  s = await waitState(page, ["done", "error"]);
  const again = await page.evaluate(() => window.tmnet.lastResult.stats.faces);
  check(s.state === "done" && again === expected.faces, "gallery sample gives the same face count", String(again));
  // Every other sample reconstructs to the native face count too.
  for (const other of manifest.samples.slice(1)) {
    await page.click(`#gallery button[data-name="${other.name}"]`);
    s = await waitState(page, ["done", "error"]);
    const f = await page.evaluate(() => window.tmnet.lastResult.stats.faces);
    check(f === other.expected[modelKey].faces, `gallery ${other.name}`, `${f} vs native ${other.expected[modelKey].faces}`);
  }
  // Errors surface as messages, not crashes: a file that is not an image.
  await page.setInputFiles("#file", { name: "not-an-image.png", mimeType: "image/png", buffer: Buffer.from("definitely not a png") });
  s = await waitState(page, ["error", "done"]);
  check(s.state === "error" && /decode|reconstruct/.test(s.status), "a broken file shows an error message", s.status);
  await page.close();

  // 7. The non-SIMD build, chosen with ?simd=0, gives the same mesh.
  const page2 = await context.newPage();
  watch(page2);
  const info2 = await openDemo(page2, "?simd=0");
  check(info2.simdBuild === false && info2.isa === "generic", "non-SIMD build loads", `${info2.flavour}, kernels ${info2.isa}`);
  check(info2.modelCached === true, "second visit: model comes from the Cache API");
  await page2.setInputFiles("#file", path.join(WEB, "pkg", "samples", sample.name));
  s = await waitState(page2, ["done", "error"]);
  const f2 = await page2.evaluate(() => window.tmnet.lastResult.stats.faces);
  check(f2 === expected.faces, "non-SIMD build gives the native face count", `${f2}`);
  const simdText2 = await page2.textContent("#simd");
  check(/off/.test(simdText2), "page shows SIMD off", simdText2);
  await page2.close();

  // 8. Offline: the service worker serves the page, the Cache API the model.
  await context.setOffline(true);
  const page3 = await context.newPage();
  watch(page3);
  const info3 = await openDemo(page3);
  check(info3.modelCached === true, "offline: model loads from the cache");
  await page3.setInputFiles("#file", path.join(WEB, "pkg", "samples", sample.name));
  s = await waitState(page3, ["done", "error"]);
  check(s.state === "done", "offline: reconstruction works", s.status);
  await page3.close();
  await context.setOffline(false);

  const unexpected = consoleErrors.filter((e) => !/not-an-image|decode failed|reconstruct failed|Failed to load resource/.test(e));
  check(unexpected.length === 0, "no console errors", unexpected.join(" | "));
} catch (e) {
  check(false, "browser test ran to the end", e.stack || String(e));
} finally {
  await context.close().catch(() => {});
  server.close();
  rmSync(profile, { recursive: true, force: true });
}

const summary = { failures, seconds: (Date.now() - t0) / 1000, out: OUT };
writeFileSync(path.join(OUT, "summary.json"), JSON.stringify(summary, null, 2));
console.log(failures ? `browser test: ${failures} failure(s)` : `browser test: all checks passed in ${summary.seconds.toFixed(1)} s`);
process.exit(failures ? 1 : 0);
