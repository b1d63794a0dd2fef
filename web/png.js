// Exact PNG decoding to straight-alpha RGBA8, so the browser feeds the engine the same pixels as
// the native CLI (a 2D canvas premultiplies alpha and would change semi-transparent pixels).
// Inflate is the platform's DecompressionStream("deflate"). Interlaced PNGs return null (the caller
// falls back to the browser's decoder). 16-bit channels are rounded to 8 bits, round(v / 257).

const SIGNATURE = [137, 80, 78, 71, 13, 10, 26, 10];

async function inflate(bytes) {
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}

function paeth(a, b, c) {
  const p = a + b - c;
  const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
  return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
}

/** True when `bytes` starts with the PNG signature. */
export function isPng(bytes) {
  return bytes.length >= 8 && SIGNATURE.every((v, i) => bytes[i] === v);
}

/**
 * Decode a PNG. Returns { width, height, data: Uint8ClampedArray (RGBA8) }, or null when the file
 * is interlaced; throws on malformed files.
 */
export async function decodePng(buffer) {
  const bytes = new Uint8Array(buffer);
  if (!isPng(bytes)) throw new Error("not a PNG file");
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  let pos = 8, width = 0, height = 0, depth = 0, ctype = 0, interlace = 0;
  let palette = null, trns = null;
  const idat = [];
  while (pos + 8 <= bytes.length) {
    const len = view.getUint32(pos);
    const type = String.fromCharCode(...bytes.subarray(pos + 4, pos + 8));
    const body = bytes.subarray(pos + 8, pos + 8 + len);
    if (body.length !== len) throw new Error(`PNG chunk ${type} is truncated`);
    if (type === "IHDR") {
      width = view.getUint32(pos + 8);
      height = view.getUint32(pos + 12);
      depth = body[8];
      ctype = body[9];
      interlace = body[12];
    } else if (type === "PLTE") palette = body;
    else if (type === "tRNS") trns = body;
    else if (type === "IDAT") idat.push(body);
    else if (type === "IEND") break;
    pos += 12 + len;
  }
  if (!width || !height) throw new Error("PNG has no IHDR");
  if (interlace) return null;
  const channels = { 0: 1, 2: 3, 3: 1, 4: 2, 6: 4 }[ctype];
  if (!channels || ![1, 2, 4, 8, 16].includes(depth)) throw new Error(`unsupported PNG colour type ${ctype} / depth ${depth}`);
  const raw = await inflate(new Uint8Array(await new Blob(idat).arrayBuffer()));
  const bpp = Math.max(1, (channels * depth) >> 3); // bytes per pixel for filtering
  const stride = Math.ceil((width * channels * depth) / 8);
  if (raw.length < height * (stride + 1)) throw new Error("PNG image data is truncated");
  // Unfilter in place into `img` (rows without the filter byte).
  const img = new Uint8Array(height * stride);
  for (let y = 0; y < height; y++) {
    const f = raw[y * (stride + 1)];
    const src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const row = img.subarray(y * stride, (y + 1) * stride);
    const up = y > 0 ? img.subarray((y - 1) * stride, y * stride) : null;
    for (let i = 0; i < stride; i++) {
      const a = i >= bpp ? row[i - bpp] : 0;
      const b = up ? up[i] : 0;
      const c = up && i >= bpp ? up[i - bpp] : 0;
      let v = src[i];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) v += paeth(a, b, c);
      else if (f !== 0) throw new Error(`bad PNG filter ${f}`);
      row[i] = v & 255;
    }
  }
  // Sample reader: value of channel sample `k` in row `y`, scaled to 8 bits (palette: the index).
  const maxv = (1 << depth) - 1;
  const sample = (y, k) => {
    const row = y * stride;
    if (depth === 8) return img[row + k];
    if (depth === 16) return img[row + 2 * k] * 256 + img[row + 2 * k + 1];
    const bit = k * depth;
    return (img[row + (bit >> 3)] >> (8 - depth - (bit & 7))) & maxv;
  };
  const to8 = (v) => (depth === 16 ? Math.floor((v + 128) / 257) : depth === 8 || ctype === 3 ? v : Math.round((v * 255) / maxv));
  const out = new Uint8ClampedArray(width * height * 4);
  const trnsKey = trns && (ctype === 0 || ctype === 2) ? new DataView(trns.buffer, trns.byteOffset, trns.byteLength) : null;
  for (let y = 0; y < height; y++) {
    for (let x = 0; x < width; x++) {
      const o = (y * width + x) * 4;
      const s = x * channels;
      if (ctype === 3) {
        const i = sample(y, s);
        if (!palette || 3 * i + 2 >= palette.length) throw new Error("PNG palette index out of range");
        out[o] = palette[3 * i];
        out[o + 1] = palette[3 * i + 1];
        out[o + 2] = palette[3 * i + 2];
        out[o + 3] = trns && i < trns.length ? trns[i] : 255;
      } else if (ctype === 0 || ctype === 4) {
        const g = sample(y, s);
        out[o] = out[o + 1] = out[o + 2] = to8(g);
        out[o + 3] = ctype === 4 ? to8(sample(y, s + 1)) : trnsKey && g === trnsKey.getUint16(0) ? 0 : 255;
      } else {
        const r = sample(y, s), g = sample(y, s + 1), b = sample(y, s + 2);
        out[o] = to8(r);
        out[o + 1] = to8(g);
        out[o + 2] = to8(b);
        if (ctype === 6) out[o + 3] = to8(sample(y, s + 3));
        else out[o + 3] = trnsKey && r === trnsKey.getUint16(0) && g === trnsKey.getUint16(2) && b === trnsKey.getUint16(4) ? 0 : 255;
      }
    }
  }
  return { width, height, data: out };
}
