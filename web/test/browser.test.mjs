// Headless Chromium test of the demo (playwright-core driving the system Chromium; nothing is
// downloaded). Needs a built demo (scripts/web.sh --build-only, or scripts/test-browser.sh).
//
//   node web/test/browser.test.mjs [--out DIR]      (CHROMIUM=/path/to/chromium to override)
//
// Checks, with the seeded random test model (?model=test): the page loads without errors, the
// worker picks the relaxed-SIMD build (feature detection; Chromium has relaxed SIMD) and the page
// shows it next to the timings, a sample image fed through the file input gives exactly the face and
// vertex counts the native engine gives (manifest.json), the canvas is not blank, the wireframe
// toggle works, OBJ / PLY / GLB downloads hold every face, every gallery sample matches native, a
// broken file shows an error, the plain SIMD build (?flavour=simd) and the baseline build
// (?simd=0) give the same mesh with the model from the Cache API, and the demo works offline. With the default model (when the repo has one): it
// reconstructs, the page keeps rendering frames meanwhile, the canvas is not blank.
// A photo without alpha (a render pasted onto a real photo, flattened to an opaque PNG): the
// cut-out editor opens, a box dragged with the mouse gives the box in image pixels and a mask (the
// core's GrabCut, in the worker) with IoU >= 0.6 against the render's alpha, the overlay shows and
// hides, an object stroke outside the box joins the mask, a click is not a box, a segmentation
// error is a message, "Reconstruct" frames with the box (maskSource "box"), a touch drag draws the
// same box. Screenshots and downloads go to --out; TMNET_UPDATE_DOCS_IMG=1 also copies the four
// cut-out screenshots to docs/img/web-box/.

import { chromium } from "playwright-core";
import { copyFileSync, existsSync, mkdtempSync, mkdirSync, readFileSync, rmSync, writeFileSync } from "node:fs";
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
const SHARED = process.env.TMNET_SHARED || path.join(WEB, "..", "..", "shared");
const DOCS_IMG = path.join(WEB, "..", "docs", "img", "web-box");
const UPDATE_DOCS_IMG = process.env.TMNET_UPDATE_DOCS_IMG === "1";

let failures = 0;
const t0 = Date.now();
function check(cond, what, detail = "") {
  const tag = cond ? "ok  " : "FAIL";
  console.log(`${tag} ${what}${detail ? `: ${detail}` : ""}`);
  if (!cond) failures++;
  return cond;
}

const manifest = JSON.parse(readFileSync(path.join(WEB, "pkg", "manifest.json"), "utf8"));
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

/** Run `action` (which starts one reconstruction) and wait until the page has finished it. */
async function reconstructVia(page, action) {
  const before = await page.evaluate(() => window.tmnet.runs);
  await action();
  await page.waitForFunction((n) => window.tmnet.runs > n, before, { timeout: TIMEOUT });
  return page.evaluate(() => ({ state: document.body.dataset.state, status: document.getElementById("status").textContent }));
}

const lastResult = (page) =>
  page.evaluate(() => {
    const r = window.tmnet.lastResult;
    return { faces: r.stats.faces, vertices: r.stats.vertices, indices: r.mesh.indices.length, positions: r.mesh.positions.length, timings: r.timings, decoder: r.image.decoder, isa: r.isa };
  });

const samplePath = (s) => path.join(WEB, "pkg", "samples", s.name);

const b64 = (buf) => Buffer.from(buf).toString("base64");

/**
 * The test photo, made in `page`: a render with alpha pasted at a known place onto a real photo
 * (../shared/data/images; a bundled sample on a generated background when that is missing),
 * flattened to an opaque PNG. Returns { png: Buffer, width, height, truth: Uint8Array (1 where
 * the pasted render's alpha >= 128), bbox: [x0, y0, x1, y1], what }.
 */
async function makePhoto(page) {
  const renderFile = path.join(SHARED, "data", "images", "renders", "p2m_chair_0.png");
  const photoFile = path.join(SHARED, "data", "images", "photos", "pool_table.jpg");
  const real = existsSync(renderFile) && existsSync(photoFile);
  const fallback = manifest.samples.find((s) => s.name === "chair.png") || manifest.samples[0];
  const render = readFileSync(real ? renderFile : samplePath(fallback));
  const photo = real ? readFileSync(photoFile) : null;
  const made = await page.evaluate(
    async ({ renderB64, photoB64 }) => {
      const bytes = (s) => Uint8Array.from(atob(s), (c) => c.charCodeAt(0));
      const W = 480, H = 360, scale = 2;
      const canvas = new OffscreenCanvas(W, H);
      const ctx = canvas.getContext("2d");
      if (photoB64) {
        const bmp = await createImageBitmap(new Blob([bytes(photoB64)], { type: "image/jpeg" }));
        ctx.drawImage(bmp, 0, 0, W, H);
      } else {
        // A textured background unlike the sample's colours.
        const g = ctx.createLinearGradient(0, 0, W, H);
        g.addColorStop(0, "#1f3f6b");
        g.addColorStop(1, "#5a2f4a");
        ctx.fillStyle = g;
        ctx.fillRect(0, 0, W, H);
        ctx.fillStyle = "rgba(255, 150, 60, 0.2)";
        for (let x = 0; x < W; x += 24) ctx.fillRect(x, 0, 8, H);
      }
      const rbmp = await createImageBitmap(new Blob([bytes(renderB64)], { type: "image/png" }));
      const rw = rbmp.width * scale, rh = rbmp.height * scale;
      const x = Math.round((W - rw) / 2) + 40, y = Math.round((H - rh) / 2);
      ctx.drawImage(rbmp, x, y, rw, rh);
      // The truth: the same render, same place, alone on a transparent canvas.
      const t = new OffscreenCanvas(W, H);
      const tctx = t.getContext("2d", { willReadFrequently: true });
      tctx.drawImage(rbmp, x, y, rw, rh);
      const a = tctx.getImageData(0, 0, W, H).data;
      const truth = new Uint8Array(W * H);
      let x0 = W, y0 = H, x1 = 0, y1 = 0;
      for (let i = 0; i < W * H; i++) {
        if (a[4 * i + 3] < 128) continue;
        truth[i] = 1;
        const px = i % W, py = (i / W) | 0;
        (x0 = Math.min(x0, px)), (y0 = Math.min(y0, py)), (x1 = Math.max(x1, px + 1)), (y1 = Math.max(y1, py + 1));
      }
      const opaque = ctx.getImageData(0, 0, W, H).data.every((v, i) => i % 4 !== 3 || v === 255);
      const png = new Uint8Array(await (await canvas.convertToBlob({ type: "image/png" })).arrayBuffer());
      let s = "";
      for (let i = 0; i < png.length; i += 0x8000) s += String.fromCharCode(...png.subarray(i, i + 0x8000));
      let ts = "";
      for (let i = 0; i < truth.length; i += 0x8000) ts += String.fromCharCode(...truth.subarray(i, i + 0x8000));
      return { png: btoa(s), truth: btoa(ts), width: W, height: H, bbox: [x0, y0, x1, y1], opaque, at: [x, y, rw, rh] };
    },
    { renderB64: b64(render), photoB64: photo ? b64(photo) : null },
  );
  return {
    ...made,
    png: Buffer.from(made.png, "base64"),
    truth: new Uint8Array(Buffer.from(made.truth, "base64")),
    what: real ? "p2m_chair_0.png pasted onto pool_table.jpg (480x360)" : `${fallback.name} on a generated background (no ${SHARED}/data/images)`,
  };
}

/** Wait until the editor has finished one more cut than `before`. */
async function waitCut(page, before) {
  await page.waitForFunction((n) => window.tmnet.prompt.segments > n && !window.tmnet.prompt.segmenting, before, { timeout: TIMEOUT });
}

async function boxPromptSection() {
  const page = await context.newPage();
  watch(page);
  await page.setViewportSize({ width: 1000, height: 700 });
  await openDemo(page, "?model=test");
  const shots = [];
  const shoot = async (name) => {
    const file = path.join(OUT, `web-box-${name}`);
    await page.screenshot({ path: file });
    shots.push([file, name]);
  };
  const photo = await makePhoto(page);
  const { width: W, height: H, truth } = photo;
  check(photo.opaque, "test photo is opaque (no alpha)", photo.what);
  const prompt = () => page.evaluate(() => {
    const p = window.tmnet.prompt;
    return { box: p.box, segments: p.segments, segmenting: p.segmenting, strokeCount: p.strokeCount, maskArea: p.maskArea, mode: p.mode, radius: p.radius, width: p.width, height: p.height, lastError: p.lastError, pointerType: p.lastPointerType };
  });
  const message = () => page.textContent("#prompt-msg");

  // Open the photo: no reconstruction yet, the editor instead.
  const runsBefore = await page.evaluate(() => window.tmnet.runs);
  await page.setInputFiles("#file", { name: "photo-chair.png", mimeType: "image/png", buffer: photo.png });
  const st = await waitState(page, ["prompt", "error", "done"]);
  const panelShown = await page.isVisible("#prompt-panel");
  let p = await prompt();
  check(st.state === "prompt" && panelShown && p.width === W && p.height === H, "a photo without alpha opens the cut-out editor", `${st.state}, ${p.width}x${p.height}: ${st.status}`);
  check((await page.evaluate(() => window.tmnet.runs)) === runsBefore && !(await page.evaluate(() => window.tmnet.prompt.mask)), "no reconstruction and no cut before a box");
  check((await page.isDisabled("#mode-object")) && (await page.isDisabled("#mode-background")) && !(await page.isDisabled("#reconstruct")), "brushes wait for a box; Reconstruct is available");

  // Image pixels -> page (CSS) coordinates of the canvas, computed here from its bounding box.
  const canvasBox = await page.locator("#prompt-canvas").boundingBox();
  const toPage = ([x, y]) => [canvasBox.x + (x * canvasBox.width) / W, canvasBox.y + (y * canvasBox.height) / H];
  const dpr = await page.evaluate(() => ({ dpr: window.devicePixelRatio, backing: [document.getElementById("prompt-canvas").width, document.getElementById("prompt-canvas").height] }));
  check(Math.abs(dpr.backing[0] - Math.round(canvasBox.width * dpr.dpr)) <= 1, "canvas backing store = CSS size x devicePixelRatio", `${canvasBox.width.toFixed(0)}x${canvasBox.height.toFixed(0)} CSS px, ${dpr.backing.join("x")} backing, dpr ${dpr.dpr}; photo ${W}x${H}`);

  // The true box grown by 8 % of its size on each side (~15 % larger), as the benchmark's prompts.
  const [tx0, ty0, tx1, ty1] = photo.bbox;
  const gx = 0.08 * (tx1 - tx0), gy = 0.08 * (ty1 - ty0);
  const want = [Math.max(0, tx0 - gx), Math.max(0, ty0 - gy), Math.min(W, tx1 + gx), Math.min(H, ty1 + gy)];
  const a = toPage([want[0], want[1]]), b = toPage([want[2], want[3]]);
  let before = p.segments;
  await page.mouse.move(a[0], a[1]);
  await page.mouse.down();
  await page.mouse.move((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, { steps: 6 });
  await page.mouse.move(b[0], b[1], { steps: 6 });
  await shoot("01-box.png"); // the rubber band, before the button is released
  await page.mouse.up();
  await waitCut(page, before);
  p = await prompt();
  const boxErr = p.box ? Math.max(Math.abs(p.box[0] - want[0]), Math.abs(p.box[1] - want[1]), Math.abs(p.box[0] + p.box[2] - want[2]), Math.abs(p.box[1] + p.box[3] - want[3])) : Infinity;
  check(boxErr <= 1.5, "mouse-drawn box is in image pixels", `box ${JSON.stringify(p.box)}, wanted [${want.map((v) => v.toFixed(1)).join(", ")}] (x0 y0 x1 y1), off by ${boxErr.toFixed(2)} px; true bbox ${JSON.stringify(photo.bbox)}`);
  const iou = await page.evaluate((t64) => {
    const t = Uint8Array.from(atob(t64), (c) => c.charCodeAt(0));
    const m = window.tmnet.prompt.mask;
    if (!m || m.length !== t.length) return { iou: -1, n: m ? m.length : 0 };
    let inter = 0, union = 0;
    for (let i = 0; i < t.length; i++) {
      const o = m[i] >= 128, q = t[i] === 1;
      inter += o && q;
      union += o || q;
    }
    return { iou: inter / union, n: m.length };
  }, b64(truth));
  check(iou.iou >= 0.6, "box cut-out (segmentBox in the worker) matches the pasted object", `IoU ${iou.iou.toFixed(3)} vs the render's alpha (>= 0.6), ${p.maskArea} object px; ${photo.what}`);
  const msg1 = await message();
  check(/Cut-out: [\d\u202f]+ px/.test(msg1), "editor reports the cut-out", msg1);

  // The overlay: background dimmed, object at full brightness; the toggle hides and shows it.
  const shade = () => page.evaluate(() => {
    const p = window.tmnet.prompt;
    const c = document.getElementById("prompt-canvas");
    const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let bg = 0, nb = 0, obj = 0, no = 0;
    for (let y = 0; y < c.height; y++) {
      const iy = Math.min(p.height - 1, Math.floor(((y + 0.5) * p.height) / c.height));
      for (let x = 0; x < c.width; x++) {
        const ix = Math.min(p.width - 1, Math.floor(((x + 0.5) * p.width) / c.width));
        const m = p.mask[iy * p.width + ix];
        const [bx, by, bw, bh] = p.box;
        const inBox = ix >= bx - 3 && ix < bx + bw + 3 && iy >= by - 3 && iy < by + bh + 3;
        const o = 4 * (y * c.width + x), lum = 0.299 * d[o] + 0.587 * d[o + 1] + 0.114 * d[o + 2];
        if (m === 0 && !inBox) (bg += lum), nb++; // background, away from the box's outline
        else if (m === 255) (obj += lum), no++;
      }
    }
    return { background: bg / Math.max(1, nb), object: obj / Math.max(1, no) };
  });
  const on = await shade();
  await shoot("02-overlay.png");
  await page.uncheck("#show-mask");
  const off = await shade();
  await page.check("#show-mask");
  const on2 = await shade();
  check(on.background < 0.5 * off.background && Math.abs(on.object - off.object) < 2, "mask overlay dims the background, not the object", `background luminance ${off.background.toFixed(1)} -> ${on.background.toFixed(1)}, object ${off.object.toFixed(1)} -> ${on.object.toFixed(1)}`);
  check(Math.abs(on2.background - on.background) < 0.5, "mask overlay toggles off and on", `${on.background.toFixed(1)} -> ${off.background.toFixed(1)} -> ${on2.background.toFixed(1)}`);

  // An object stroke outside the box: a short drag in object-brush mode.
  await page.click("#mode-object");
  p = await prompt();
  check(p.mode === "object" && (await page.getAttribute("#mode-object", "aria-checked")) === "true", "object brush selected", `radius ${p.radius} px (1.5 % of ${Math.max(W, H)})`);
  const [bx, by, bw, bh] = p.box;
  const left = bx, right = W - (bx + bw);
  const sx = left >= right ? bx / 2 : bx + bw + right / 2; // the middle of the wider margin
  const sy0 = by + 0.35 * bh, sy1 = by + 0.55 * bh;
  const maskAt = () => page.evaluate(() => {
    const p = window.tmnet.prompt;
    let painted = 0, inMask = 0, inBox = 0, far = 0;
    const [bx, by, bw, bh] = p.box;
    for (let i = 0; i < p.strokes.length; i++) {
      if (p.strokes[i] !== 2) continue;
      painted++;
      if (p.mask[i] >= 128) inMask++;
      const x = i % p.width, y = (i / p.width) | 0;
      if (x >= bx && x < bx + bw && y >= by && y < by + bh) inBox++;
    }
    return { painted, inMask, inBox };
  });
  const s0 = await page.evaluate(([x, y0, y1]) => {
    const p = window.tmnet.prompt;
    let n = 0, obj = 0;
    for (let y = Math.ceil(y0); y <= y1; y++) n++, (obj += p.mask[y * p.width + Math.round(x)] >= 128);
    return { n, obj };
  }, [sx, sy0, sy1]);
  before = p.segments;
  const c0 = toPage([sx, sy0]), c1 = toPage([sx, sy1]);
  await page.mouse.move(c0[0], c0[1]);
  await page.mouse.down();
  await page.mouse.move(c1[0], c1[1], { steps: 8 });
  await page.mouse.up();
  await waitCut(page, before);
  p = await prompt();
  const s1 = await maskAt();
  // The painted pixels: a capsule of the brush radius around the drag, in image pixels.
  const geometry = await page.evaluate(([x, y0, y1]) => {
    const p = window.tmnet.prompt;
    let outside = 0;
    for (let i = 0; i < p.strokes.length; i++) {
      if (p.strokes[i] !== 2) continue;
      const px = (i % p.width) + 0.5, py = ((i / p.width) | 0) + 0.5;
      const cy = Math.min(y1, Math.max(y0, py));
      if (Math.hypot(px - x, py - cy) > p.radius + 1.5) outside++;
    }
    return outside;
  }, [sx, sy0, sy1]);
  check(p.strokeCount === 1 && s1.painted > 0 && geometry === 0 && s1.inBox === 0, "object stroke rasterised in image pixels, outside the box", `${s1.painted} px painted, ${geometry} off the brush capsule, ${s1.inBox} inside the box`);
  check(s0.obj === 0 && s1.inMask === s1.painted, "the mask now includes the stroke's pixels", `before: ${s0.obj} of ${s0.n} pixels on the stroke line were object; after: ${s1.inMask} of ${s1.painted} painted pixels`);
  check(!(await page.isDisabled("#clear-strokes")), "Clear strokes enabled after a stroke");
  await shoot("03-stroke.png");

  // A click without a drag is not a box: no cut, a message, the box stays.
  await page.click("#mode-box");
  before = p.segments;
  const boxBefore = p.box;
  const mid = toPage([bx + bw / 2, by + bh / 2]);
  await page.mouse.click(mid[0], mid[1]);
  await page.waitForTimeout(300);
  p = await prompt();
  const clickMsg = await message();
  check(p.segments === before && !p.segmenting && JSON.stringify(p.box) === JSON.stringify(boxBefore) && /click is not a box/.test(clickMsg), "a click without a drag does not cut", clickMsg);

  // A segmentation error (a zero-area box, as a bad caller would send) is a message, not a crash.
  before = p.segments;
  await page.evaluate(() => {
    window.tmnet.prompt.box = [10, 10, 0, 0];
    window.tmnet.segment();
  });
  await waitCut(page, before);
  const errMsg = await message();
  const errCls = await page.getAttribute("#prompt-msg", "class");
  p = await prompt();
  check(/failed/.test(errMsg) && /error/.test(errCls) && /invalid-prompt/.test(p.lastError || ""), "a segmentBox error is shown in the editor", errMsg);
  before = p.segments;
  await page.evaluate((box) => {
    window.tmnet.prompt.box = box;
    window.tmnet.prompt.revision++;
    window.tmnet.segment();
  }, boxBefore);
  await waitCut(page, before);

  // Reconstruct with the box and the stroke.
  const cut = await prompt();
  const r = await reconstructVia(page, () => page.click("#reconstruct"));
  const fr = await page.evaluate(() => ({ framing: window.tmnet.lastResult?.framing, faces: window.tmnet.lastResult?.stats.faces, silhouette: document.getElementById("stat-silhouette").textContent }));
  check(r.state === "done" && fr.faces > 0 && fr.framing?.maskSource === "box", "Reconstruct frames the photo with the box prompt", `${fr.faces} faces, maskSource ${fr.framing?.maskSource}: ${r.status}`);
  check(/Silhouette: box, [\d\u202f]+ px/.test(r.status) && /^box, [\d\u202f]+ px$/.test(fr.silhouette), "page shows the mask source and area", fr.silhouette);
  check(fr.framing?.maskArea === cut.maskArea, "reconstruct's silhouette is the cut-out shown", `maskArea ${fr.framing?.maskArea}, editor ${cut.maskArea} object px`);
  const px = await page.evaluate(() => window.tmnet.viewer.pixelStats());
  check(px.fraction > 0.01, "canvas is not blank (box prompt)", `${(100 * px.fraction).toFixed(1)}% non-background pixels`);
  await shoot("04-mesh.png");

  // Touch: the same drag with a finger (CDP touch events -> pointer events, pointerType "touch")
  // gives the same box.
  const cdp = await page.context().newCDPSession(page);
  await cdp.send("Emulation.setTouchEmulationEnabled", { enabled: true, maxTouchPoints: 1 });
  await page.evaluate(() => (window.tmnet.prompt.box = null)); // so the touch box is new
  before = (await prompt()).segments;
  const touch = (type, pt) => cdp.send("Input.dispatchTouchEvent", { type, touchPoints: pt ? [{ x: pt[0], y: pt[1] }] : [] });
  await touch("touchStart", a);
  for (let i = 1; i <= 8; i++) await touch("touchMove", [a[0] + ((b[0] - a[0]) * i) / 8, a[1] + ((b[1] - a[1]) * i) / 8]);
  await touch("touchEnd", null);
  await waitCut(page, before);
  const pt = await prompt();
  check(pt.pointerType === "touch" && JSON.stringify(pt.box) === JSON.stringify(boxBefore), "a touch drag draws the same box", `${pt.pointerType}: ${JSON.stringify(pt.box)} vs mouse ${JSON.stringify(boxBefore)}`);

  // devicePixelRatio 2 (a high-density screen): twice the backing store, the same box for the
  // same CSS drag.
  await cdp.send("Emulation.setTouchEmulationEnabled", { enabled: false });
  await cdp.send("Emulation.setDeviceMetricsOverride", { width: 1000, height: 700, deviceScaleFactor: 2, mobile: false });
  await page.waitForFunction(() => window.devicePixelRatio === 2);
  await page.waitForFunction(() => {
    const c = document.getElementById("prompt-canvas");
    return Math.abs(c.width - 2 * c.getBoundingClientRect().width) <= 1;
  }, null, { timeout: 10_000 }).catch(() => {});
  const hi = await page.evaluate(() => {
    const c = document.getElementById("prompt-canvas");
    return { dpr: window.devicePixelRatio, backing: c.width, css: c.getBoundingClientRect().width };
  });
  await page.evaluate(() => (window.tmnet.prompt.box = null));
  before = (await prompt()).segments;
  const box2 = await page.locator("#prompt-canvas").boundingBox();
  const toPage2 = ([x, y]) => [box2.x + (x * box2.width) / W, box2.y + (y * box2.height) / H];
  const a2 = toPage2([want[0], want[1]]), b2 = toPage2([want[2], want[3]]);
  await page.mouse.move(a2[0], a2[1]);
  await page.mouse.down();
  await page.mouse.move(b2[0], b2[1], { steps: 8 });
  await page.mouse.up();
  await waitCut(page, before);
  const p2 = await prompt();
  check(hi.dpr === 2 && Math.abs(hi.backing - 2 * hi.css) <= 1 && JSON.stringify(p2.box) === JSON.stringify(boxBefore), "devicePixelRatio 2: backing store doubles, the same drag gives the same box", `${hi.css.toFixed(0)} CSS px -> ${hi.backing} backing; ${JSON.stringify(p2.box)}`);
  await cdp.send("Emulation.clearDeviceMetricsOverride");
  await cdp.detach();

  // Without a box, "Reconstruct" falls back to the border estimate, as before the editor.
  await page.evaluate(() => {
    window.tmnet.prompt.box = null;
    window.tmnet.prompt.clearStrokes();
  });
  const rn = await reconstructVia(page, () => page.click("#reconstruct"));
  const fn = await page.evaluate(() => window.tmnet.lastResult.framing.maskSource);
  check(rn.state === "done" && fn === "border-estimate", "Reconstruct without a box uses the border estimate", rn.status);

  // An image with alpha still reconstructs in one click, and the editor closes.
  const alphaSample = manifest.samples[0];
  const ra = await reconstructVia(page, () => page.click(`#gallery button[data-name="${alphaSample.name}"]`));
  const fa = await page.evaluate(() => window.tmnet.lastResult.framing.maskSource);
  check(ra.state === "done" && fa === "alpha" && !(await page.isVisible("#prompt-panel")), "an image with alpha still reconstructs in one click (editor closed)", `${alphaSample.name}: maskSource ${fa}`);

  console.log(`screenshots: ${shots.map(([f]) => path.basename(f)).join(", ")} in ${OUT}`);
  if (UPDATE_DOCS_IMG) {
    mkdirSync(DOCS_IMG, { recursive: true });
    for (const [file, name] of shots) copyFileSync(file, path.join(DOCS_IMG, name));
    console.log(`copied to ${DOCS_IMG} (TMNET_UPDATE_DOCS_IMG=1)`);
  }
  await page.close();
}

try {
  // ---- A. The random test model (?model=test): meshes must equal the native engine's exactly.
  const page = await context.newPage();
  watch(page);
  const info = await openDemo(page, "?model=test");
  check(info.relaxedSimdSupported === true, "this Chromium validates the relaxed-simd probe");
  check(info.flavour === "relaxed" && info.relaxedSimdBuild === true && info.simdBuild === true && info.isa === "simd128", "relaxed-SIMD build chosen by feature detection", `${info.flavour}, kernels ${info.isa}`);
  const buildText = await page.textContent("#flavour");
  const timingsBuild = await page.textContent("#timings-build");
  check(buildText === "relaxed" && /relaxed build, simd128 kernels/.test(timingsBuild), "page shows the relaxed build next to the timings", `${buildText}; ${timingsBuild}`);
  check(info.modelCached === false, "model downloaded on the first visit", `${info.modelBytes} bytes`);
  const simdText = await page.textContent("#simd");
  check(/on/.test(simdText), "page shows SIMD on", simdText);

  const expected = sample.expected.test;
  let s = await reconstructVia(page, () => page.setInputFiles("#file", samplePath(sample)));
  check(s.state === "done", "reconstruction finished", s.status);
  const res = await lastResult(page);
  check(res.faces === expected.faces && res.indices === 3 * expected.faces, `face count equals the native engine's (${sample.name})`, `${res.faces} vs native ${expected.faces}`);
  check(res.vertices === expected.vertices && res.positions === 3 * expected.vertices, "vertex count equals the native engine's", `${res.vertices} vs native ${expected.vertices}`);
  check(res.decoder === "png.js", "PNG decoded exactly (png.js)", res.decoder);
  check(res.timings.totalMs > 0 && res.timings.encoderMs > 0, "per-stage timings measured", `total ${res.timings.totalMs.toFixed(1)} ms, encoder ${res.timings.encoderMs.toFixed(1)} ms`);
  const facesText = await page.textContent("#stat-faces");
  check(Number(facesText) === expected.faces, "page shows the face count", facesText);

  // The canvas is not blank.
  const px = await page.evaluate(() => window.tmnet.viewer.pixelStats());
  check(px.fraction > 0.02 && px.colours > 8, "canvas is not blank", `${(100 * px.fraction).toFixed(1)}% non-background pixels, ${px.colours} colours, ${px.width}x${px.height}`);
  const shot = path.join(OUT, "demo.png");
  await page.screenshot({ path: shot });
  console.log(`screenshot: ${shot}`);

  // Wireframe toggle changes the picture.
  await page.check("#wireframe");
  const wire = await page.evaluate(() => window.tmnet.viewer.pixelStats());
  check(wire.changed !== px.changed || wire.colours !== px.colours, "wireframe toggle changes the rendering", `${px.changed} -> ${wire.changed} pixels`);
  await page.screenshot({ path: path.join(OUT, "demo-wireframe.png") });
  await page.uncheck("#wireframe");

  // Downloads: OBJ, PLY, GLB.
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

  // Every gallery sample gives the native face count.
  for (const other of manifest.samples) {
    s = await reconstructVia(page, () => page.click(`#gallery button[data-name="${other.name}"]`));
    const r = await lastResult(page);
    check(s.state === "done" && r.faces === other.expected.test.faces, `gallery ${other.name}`, `${r.faces} vs native ${other.expected.test.faces}`);
  }
  // Errors surface as messages, not crashes: a file that is not an image.
  s = await reconstructVia(page, () => page.setInputFiles("#file", { name: "not-an-image.png", mimeType: "image/png", buffer: Buffer.from("definitely not a png") }));
  check(s.state === "error" && /failed/.test(s.status), "a broken file shows an error message", s.status);
  await page.close();

  // ---- B. The plain SIMD build, chosen with ?flavour=simd, gives the same mesh; the model is
  // cached now.
  const pageS = await context.newPage();
  watch(pageS);
  const infoS = await openDemo(pageS, "?model=test&flavour=simd");
  check(infoS.flavour === "simd" && infoS.simdBuild === true && infoS.relaxedSimdBuild === false && infoS.isa === "simd128", "plain SIMD build loads (?flavour=simd)", `${infoS.flavour}, kernels ${infoS.isa}`);
  check(infoS.modelCached === true, "second visit: model comes from the Cache API");
  s = await reconstructVia(pageS, () => pageS.setInputFiles("#file", samplePath(sample)));
  const rS = await lastResult(pageS);
  check(rS.faces === expected.faces && rS.vertices === expected.vertices, "plain SIMD build gives the native mesh size", `${rS.faces} faces`);
  check(/on/.test(await pageS.textContent("#simd")) && (await pageS.textContent("#flavour")).startsWith("simd"), "page shows the simd build");
  console.log(`encoder: relaxed ${res.timings.encoderMs.toFixed(1)} ms, simd ${rS.timings.encoderMs.toFixed(1)} ms (test model, one run each; not a benchmark)`);
  await pageS.close();

  // ---- C. The baseline build, chosen with ?simd=0, gives the same mesh.
  const page2 = await context.newPage();
  watch(page2);
  const info2 = await openDemo(page2, "?model=test&simd=0");
  check(info2.simdBuild === false && info2.isa === "generic", "non-SIMD build loads", `${info2.flavour}, kernels ${info2.isa}`);
  check(info2.modelCached === true, "third visit: model comes from the Cache API");
  s = await reconstructVia(page2, () => page2.setInputFiles("#file", samplePath(sample)));
  const r2 = await lastResult(page2);
  check(r2.faces === expected.faces && r2.vertices === expected.vertices, "non-SIMD build gives the native mesh size", `${r2.faces} faces`);
  check(/off/.test(await page2.textContent("#simd")), "page shows SIMD off");
  await page2.close();

  // ---- D. The default model, as users see the demo (when the repo has one).
  if (!manifest.model.test) {
    const page3 = await context.newPage();
    watch(page3);
    const info3 = await openDemo(page3);
    check(info3.config.name !== "tmnet-lite-test-random", "default model loads", `${info3.config.name}, ${(info3.modelBytes / 1e6).toFixed(1)} MB`);
    const before = await page3.evaluate(() => window.tmnet.runs);
    await page3.setInputFiles("#file", samplePath(sample));
    // Count animation frames while the worker computes: a frozen page would show about none.
    const busy = await page3.evaluate(async (n) => {
      const start = performance.now();
      let frames = 0;
      while (window.tmnet.runs <= n && performance.now() - start < 120_000) {
        await new Promise((r) => requestAnimationFrame(r));
        frames++;
      }
      return { frames, ms: performance.now() - start };
    }, before);
    const r3 = await lastResult(page3);
    check(r3.faces > 0 && r3.indices === 3 * r3.faces, "default model reconstructs", `${r3.faces} faces in ${r3.timings.totalMs.toFixed(0)} ms (encoder ${r3.timings.encoderMs.toFixed(0)} ms)`);
    check(busy.ms < 150 || busy.frames >= busy.ms / 100, "page stayed responsive during inference", `${busy.frames} frames in ${busy.ms.toFixed(0)} ms`);
    const native = sample.expected.default;
    // Informational: this model's stage-1 mesh is close to degenerate, so sampling amplifies ulp-level
    // kernel differences; native AVX2 / AVX-512 / generic already disagree by a few faces.
    console.log(`note: default model on ${sample.name}: ${r3.faces} faces in the browser (${r3.isa}), ${native?.faces} native (host's best ISA)`);
    const px3 = await page3.evaluate(() => window.tmnet.viewer.pixelStats());
    check(px3.fraction > 0.005, "canvas is not blank (default model)", `${(100 * px3.fraction).toFixed(1)}% non-background pixels`);
    await page3.screenshot({ path: path.join(OUT, "demo-default-model.png") });
    await page3.close();
  }

  // ---- E. A photo without alpha: the cut-out editor (box prompt, strokes), then "Reconstruct".
  await boxPromptSection();

  // ---- F. Offline: the service worker serves the page, the Cache API the model.
  await context.setOffline(true);
  const page4 = await context.newPage();
  watch(page4);
  const info4 = await openDemo(page4, "?model=test");
  check(info4.modelCached === true, "offline: model loads from the cache");
  s = await reconstructVia(page4, () => page4.setInputFiles("#file", samplePath(sample)));
  const r4 = await lastResult(page4);
  check(s.state === "done" && r4.faces === expected.faces, "offline: reconstruction works", s.status);
  await page4.close();
  await context.setOffline(false);

  const unexpected = consoleErrors.filter((e) => !/Failed to load resource/.test(e));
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
