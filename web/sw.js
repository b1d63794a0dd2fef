// Service worker: network first, cache as the fallback, for the page's own files (HTML, JS, wasm,
// three.js, samples), so the demo opens offline after one visit and never serves stale files while
// the server is reachable. The app shell is cached at install; everything else the first time it
// is fetched. The model is cached separately by worker.js (Cache API, cache first).
const CACHE = "tmnet-lite-app-v1";
const SHELL = [
  "./",
  "index.html",
  "main.js",
  "viewer.js",
  "worker.js",
  "features.js",
  "png.js",
  "glb.js",
  "prompt.js",
  "style.css",
  "pkg/manifest.json",
  "pkg/relaxed/tmnet_lite_wasm.js",
  "pkg/relaxed/tmnet_lite_wasm_bg.wasm",
  "pkg/simd/tmnet_lite_wasm.js",
  "pkg/simd/tmnet_lite_wasm_bg.wasm",
  "pkg/nosimd/tmnet_lite_wasm.js",
  "pkg/nosimd/tmnet_lite_wasm_bg.wasm",
  "node_modules/three/build/three.module.js",
  "node_modules/three/build/three.core.js",
  "node_modules/three/examples/jsm/controls/OrbitControls.js",
];

self.addEventListener("install", (e) => {
  e.waitUntil(
    (async () => {
      const cache = await caches.open(CACHE);
      // One by one: a missing file must not stop the others from being cached.
      await Promise.all(SHELL.map((p) => cache.add(new Request(p, { cache: "no-cache" })).catch(() => {})));
      await self.skipWaiting();
    })(),
  );
});
self.addEventListener("activate", (e) => e.waitUntil(self.clients.claim()));

self.addEventListener("fetch", (e) => {
  const req = e.request;
  const url = new URL(req.url);
  if (req.method !== "GET" || url.origin !== self.location.origin || url.pathname.endsWith(".tmw")) return;
  e.respondWith(
    (async () => {
      const cache = await caches.open(CACHE);
      try {
        const resp = await fetch(req);
        if (resp.ok) cache.put(req, resp.clone()).catch(() => {});
        return resp;
      } catch (err) {
        // Query strings (?simd=0, ?model=test) select options, not different files.
        const hit = (await cache.match(req)) || (await cache.match(req, { ignoreSearch: true }));
        if (hit) return hit;
        throw err;
      }
    })(),
  );
});
