#!/usr/bin/env node
// A tiny static file server for the demo (Node built-ins only). Serves web/ (this directory) with
// the right MIME types (application/wasm for instantiateStreaming) and no caching, so rebuilds show.
//
//   node web/serve.mjs [--port 8080] [--host 127.0.0.1]     (port 0 picks a free port)
//
// Also importable: `const { server, url } = await startServer({ port: 0 })`.

import { createServer } from "node:http";
import { createReadStream, promises as fs } from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

const ROOT = path.dirname(fileURLToPath(import.meta.url));

const MIME = {
  ".html": "text/html; charset=utf-8",
  ".js": "text/javascript; charset=utf-8",
  ".mjs": "text/javascript; charset=utf-8",
  ".css": "text/css; charset=utf-8",
  ".json": "application/json; charset=utf-8",
  ".wasm": "application/wasm",
  ".png": "image/png",
  ".jpg": "image/jpeg",
  ".jpeg": "image/jpeg",
  ".webp": "image/webp",
  ".svg": "image/svg+xml",
  ".ico": "image/x-icon",
  ".tmw": "application/octet-stream",
  ".glb": "model/gltf-binary",
  ".obj": "text/plain; charset=utf-8",
  ".ply": "application/octet-stream",
  ".map": "application/json",
  ".txt": "text/plain; charset=utf-8",
  ".md": "text/markdown; charset=utf-8",
  ".ts": "text/plain; charset=utf-8",
};

async function handle(req, res, root) {
  if (req.method !== "GET" && req.method !== "HEAD") {
    res.writeHead(405, { allow: "GET, HEAD" }).end();
    return;
  }
  let pathname;
  try {
    pathname = decodeURIComponent(new URL(req.url, "http://localhost").pathname);
  } catch {
    res.writeHead(400).end("bad request");
    return;
  }
  // Resolve inside root only (no "..", no absolute escapes).
  let file = path.resolve(root, "." + path.posix.normalize(pathname));
  if (file !== root && !file.startsWith(root + path.sep)) {
    res.writeHead(403).end("forbidden");
    return;
  }
  let stat;
  try {
    stat = await fs.stat(file);
    if (stat.isDirectory()) {
      if (!pathname.endsWith("/")) {
        res.writeHead(301, { location: pathname + "/" }).end();
        return;
      }
      file = path.join(file, "index.html");
      stat = await fs.stat(file);
    }
  } catch {
    res.writeHead(404, { "content-type": "text/plain; charset=utf-8" }).end(`not found: ${pathname}\n`);
    return;
  }
  res.writeHead(200, {
    "content-type": MIME[path.extname(file).toLowerCase()] || "application/octet-stream",
    "content-length": stat.size,
    "cache-control": "no-cache",
    "x-content-type-options": "nosniff",
  });
  if (req.method === "HEAD") return res.end();
  createReadStream(file).on("error", () => res.destroy()).pipe(res);
}

/** Start the server; resolves with { server, url } once listening. */
export function startServer({ port = 8080, host = "127.0.0.1", root = ROOT, quiet = true } = {}) {
  const abs = path.resolve(root);
  const server = createServer((req, res) => {
    handle(req, res, abs).catch(() => res.destroy());
    if (!quiet) res.on("finish", () => console.log(`${res.statusCode} ${req.method} ${req.url}`));
  });
  return new Promise((resolve, reject) => {
    server.once("error", reject);
    server.listen(port, host, () => {
      const a = server.address();
      resolve({ server, url: `http://${host.includes(":") ? `[${host}]` : host}:${a.port}/` });
    });
  });
}

if (process.argv[1] && path.resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const args = process.argv.slice(2);
  const opt = (name, def) => {
    const i = args.indexOf(`--${name}`);
    return i >= 0 && args[i + 1] !== undefined ? args[i + 1] : def;
  };
  const port = Number(opt("port", process.env.PORT || 8080));
  const host = opt("host", "127.0.0.1");
  const { url } = await startServer({ port, host, quiet: !args.includes("--log") }).catch((e) => {
    console.error(`cannot listen on ${host}:${port}: ${e.message}`);
    process.exit(1);
  });
  console.log(`tmnet-lite demo: ${url}  (serving ${ROOT}; Ctrl-C to stop)`);
}
