// Cut-out editor for photos without an alpha channel (issue #25): the user drags a box around the
// object and paints correction strokes; main.js sends both to the worker, which runs the core's
// GrabCut (segmentBox) and returns the mask, shown here as an overlay on the photo.
//
// No segmentation happens here. This file maps pointer positions (mouse, pen and touch: pointer
// events, `touch-action: none` on the canvas) to pixels of the decoded image, rasterises the
// strokes into one byte per image pixel (the core's encoding: 0 none, 1 background, 2 object) and
// composites the photo, the mask overlay, the strokes, the box and the brush outline for display.
//
// Coordinates: `box` ([x, y, width, height]) and `strokes` are in pixels of the original decoded
// image, whatever size the canvas is shown at: a pointer at CSS position (cx, cy) inside the
// canvas's bounding box (left, top, width, height) is image pixel
// ((cx - left) * imageWidth / width, (cy - top) * imageHeight / height); the backing store is the
// CSS size times devicePixelRatio, so the picture stays sharp on high-density screens.

export const STROKE_NONE = 0;
export const STROKE_BACKGROUND = 1;
export const STROKE_OBJECT = 2;

/** A pointer that moves less than this many CSS pixels between down and up clicked: no box. */
export const MIN_DRAG_CSS_PX = 4;
/** Brush radius as a fraction of the image's larger side. */
export const BRUSH_FRACTION = 0.015;

const STROKE_COLOURS = { [STROKE_OBJECT]: "#3ddc84", [STROKE_BACKGROUND]: "#ff5c5c" };
const STROKE_ALPHA = 0.55;
const BOX_COLOUR = "#6fb1ff";

function layer(width, height) {
  const c = document.createElement("canvas");
  c.width = width;
  c.height = height;
  return c;
}

const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));

export class PromptEditor {
  /**
   * `canvas`: the display canvas; `stage`: its container (its width bounds the canvas).
   * `onPrompt(reason)`: the box or the strokes changed ("box" | "stroke" | "clear"), run the cut.
   * `onMessage(text, isError)`: a line for the user. `onChange()`: anything the buttons depend on.
   */
  constructor(canvas, stage, { onPrompt = () => {}, onMessage = () => {}, onChange = () => {} } = {}) {
    this.canvas = canvas;
    this.stage = stage;
    this.ctx = canvas.getContext("2d");
    this.onPrompt = onPrompt;
    this.onMessage = onMessage;
    this.onChange = onChange;
    this.mode = "box"; // "box" | "object" | "background"
    this.overlay = true;
    this.reset();
    // Bookkeeping main.js keeps here, so the page (and the test) sees one object.
    this.segments = 0; // cuts finished (successfully or not)
    this.segmenting = false;
    this.again = false;
    this.lastError = null;
    this.lastPointerType = null; // "mouse" | "pen" | "touch" of the last pointerdown

    canvas.addEventListener("pointerdown", (e) => this.down(e));
    canvas.addEventListener("pointermove", (e) => this.move(e));
    canvas.addEventListener("pointerup", (e) => this.up(e, false));
    canvas.addEventListener("pointercancel", (e) => this.up(e, true));
    canvas.addEventListener("pointerleave", () => {
      if (!this.drag && this.hover) (this.hover = null), this.requestDraw();
    });
    new ResizeObserver(() => this.fit()).observe(stage);
    window.addEventListener("resize", () => this.fit());
    // devicePixelRatio changes (zoom, a window moved to another screen) resize no CSS box.
    const watchDpr = () => {
      matchMedia(`(resolution: ${window.devicePixelRatio}dppx)`).addEventListener("change", () => (this.fit(), watchDpr()), { once: true });
    };
    watchDpr();
  }

  reset() {
    this.image = null;
    this.width = 0;
    this.height = 0;
    this.photo = null; // image-size canvas: the photo
    this.maskLayer = null; // image-size canvas: the overlay (background tinted, object clear)
    this.strokeLayer = null; // image-size canvas: the strokes, opaque colours
    this.strokes = null; // Uint8Array(width * height), 0 none, 1 background, 2 object
    this.strokeCount = 0;
    this.box = null; // [x, y, width, height] in image pixels, integers
    this.mask = null; // Uint8Array(width * height) from segmentBox, object from 128
    this.maskArea = 0;
    this.drag = null;
    this.hover = null;
    this.radius = 0;
    this.revision = 0; // bumped on every change of the prompt (a cut for an older one is stale)
  }

  /** Show a decoded image: { width, height, rgba: Uint8ClampedArray (straight RGBA8) }. */
  open({ width, height, rgba }) {
    const revision = this.revision + 1;
    this.reset();
    this.revision = revision;
    this.image = { width, height };
    this.width = width;
    this.height = height;
    this.photo = layer(width, height);
    this.photo.getContext("2d").putImageData(new ImageData(rgba, width, height), 0, 0);
    this.strokeLayer = layer(width, height);
    this.strokes = new Uint8Array(width * height);
    this.radius = Math.max(2, Math.round(BRUSH_FRACTION * Math.max(width, height)));
    this.fit();
    this.onChange();
  }

  close() {
    this.reset();
    this.revision++;
    this.canvas.width = this.canvas.height = 0;
    this.onChange();
  }

  setMode(mode) {
    if (!["box", "object", "background"].includes(mode)) throw new Error(`unknown mode ${mode}`);
    this.mode = mode;
    this.requestDraw();
    this.onChange();
  }

  setOverlay(on) {
    this.overlay = !!on;
    this.draw();
  }

  clearStrokes() {
    if (!this.image || !this.strokeCount) return;
    this.strokes.fill(STROKE_NONE);
    this.strokeLayer.getContext("2d").clearRect(0, 0, this.width, this.height);
    this.strokeCount = 0;
    this.revision++;
    this.draw();
    this.onChange();
    if (this.box) this.onPrompt("clear");
  }

  /** The cut for the current prompt (or null to drop it): composite the overlay. */
  setMask(mask) {
    this.mask = mask;
    this.maskArea = 0;
    if (!mask) {
      this.maskLayer = null;
      this.draw();
      return;
    }
    if (mask.length !== this.width * this.height) throw new Error(`mask has ${mask.length} values for ${this.width}x${this.height} pixels`);
    const img = new ImageData(this.width, this.height);
    const d = img.data;
    let area = 0;
    for (let i = 0, o = 0; i < mask.length; i++, o += 4) {
      const m = mask[i];
      if (m >= 128) area++;
      // Background dimmed under a dark blue tint, object at full brightness, soft edges between.
      d[o] = 8;
      d[o + 1] = 14;
      d[o + 2] = 32;
      d[o + 3] = ((255 - m) * 184) >> 8;
    }
    this.maskArea = area;
    if (!this.maskLayer) this.maskLayer = layer(this.width, this.height);
    this.maskLayer.getContext("2d").putImageData(img, 0, 0);
    this.draw();
  }

  // ---------------------------------------------------------------- geometry

  /** Size the canvas to the stage: the whole photo, aspect kept, backing store at devicePixelRatio. */
  fit() {
    if (!this.image) return;
    const availW = Math.max(60, this.stage.clientWidth);
    const maxH = Math.max(180, Math.min(560, window.innerHeight * 0.62));
    const scale = Math.min(availW / this.width, maxH / this.height);
    const cssW = Math.max(1, Math.floor(this.width * scale));
    const cssH = Math.max(1, Math.floor(this.height * scale));
    const dpr = window.devicePixelRatio || 1;
    this.canvas.style.width = `${cssW}px`;
    this.canvas.style.height = `${cssH}px`;
    const bw = Math.max(1, Math.round(cssW * dpr));
    const bh = Math.max(1, Math.round(cssH * dpr));
    if (this.canvas.width !== bw || this.canvas.height !== bh) {
      this.canvas.width = bw;
      this.canvas.height = bh;
    }
    this.dpr = bw / cssW;
    this.draw();
  }

  /** Image pixel coordinates (floats, not clamped) of a pointer event. */
  toImage(e) {
    const r = this.canvas.getBoundingClientRect();
    return [((e.clientX - r.left) * this.width) / r.width, ((e.clientY - r.top) * this.height) / r.height];
  }

  /** The box spanned by two image points, clamped to the image, in whole pixels (or null). */
  boxFrom(a, b) {
    const x0 = clamp(Math.floor(Math.min(a[0], b[0])), 0, this.width);
    const y0 = clamp(Math.floor(Math.min(a[1], b[1])), 0, this.height);
    const x1 = clamp(Math.ceil(Math.max(a[0], b[0])), 0, this.width);
    const y1 = clamp(Math.ceil(Math.max(a[1], b[1])), 0, this.height);
    return x1 > x0 && y1 > y0 ? [x0, y0, x1 - x0, y1 - y0] : null;
  }

  // ---------------------------------------------------------------- pointer input

  down(e) {
    if (!this.image || this.drag) return; // one pointer at a time (a second finger is ignored)
    if (e.pointerType === "mouse" && e.button !== 0) return;
    e.preventDefault();
    this.lastPointerType = e.pointerType;
    try {
      this.canvas.setPointerCapture(e.pointerId);
    } catch {
      // not an active pointer (a synthetic event): the canvas still gets its moves
    }
    const p = this.toImage(e);
    this.hover = p;
    if (this.mode === "box") {
      this.drag = { kind: "box", id: e.pointerId, start: p, end: p, client: [e.clientX, e.clientY], moved: 0 };
    } else {
      const value = this.mode === "object" ? STROKE_OBJECT : STROKE_BACKGROUND;
      this.drag = { kind: "stroke", id: e.pointerId, value, last: p };
      this.paint(p, p, value);
    }
    this.requestDraw();
  }

  move(e) {
    if (!this.image) return;
    const d = this.drag;
    if (d && e.pointerId !== d.id) return;
    // Touch has no hover: the brush outline only follows a finger while it paints.
    this.hover = d || e.pointerType !== "touch" ? this.toImage(e) : null;
    if (d && d.kind === "box") {
      d.end = this.hover;
      d.moved = Math.max(d.moved, Math.hypot(e.clientX - d.client[0], e.clientY - d.client[1]));
    } else if (d) {
      const events = typeof e.getCoalescedEvents === "function" ? e.getCoalescedEvents() : [];
      for (const ev of events.length ? events : [e]) {
        const p = this.toImage(ev);
        this.paint(d.last, p, d.value);
        d.last = p;
      }
    }
    this.requestDraw();
  }

  up(e, cancelled) {
    const d = this.drag;
    if (!d || e.pointerId !== d.id) return;
    this.drag = null;
    try {
      if (this.canvas.hasPointerCapture(e.pointerId)) this.canvas.releasePointerCapture(e.pointerId);
    } catch {
      // already released
    }
    if (e.pointerType === "touch") this.hover = null;
    if (d.kind === "stroke") {
      if (!cancelled) {
        const p = this.toImage(e);
        this.paint(d.last, p, d.value);
      }
      this.strokeCount++;
      this.revision++;
      this.draw();
      this.onChange();
      if (this.box) this.onPrompt("stroke");
      else this.onMessage("Draw a box first: the strokes correct a box's cut-out.", false);
      return;
    }
    if (cancelled) return this.draw();
    const moved = Math.max(d.moved, Math.hypot(e.clientX - d.client[0], e.clientY - d.client[1]));
    const box = moved >= MIN_DRAG_CSS_PX ? this.boxFrom(d.start, this.toImage(e)) : null;
    if (!box) {
      this.draw();
      this.onMessage(`Drag to draw a box around the object (a click is not a box)${this.box ? "; the previous box is kept" : ""}.`, false);
      return;
    }
    if (box[2] < 2 || box[3] < 2) {
      this.draw();
      this.onMessage(`That box is ${box[2]}x${box[3]} pixels: drag a larger one around the object.`, true);
      return;
    }
    this.box = box;
    this.revision++;
    this.draw();
    this.onChange();
    this.onPrompt("box");
  }

  /** Rasterise the capsule from `a` to `b` (image pixels, radius `this.radius`) into the strokes. */
  paint(a, b, value) {
    const W = this.width, H = this.height, r = this.radius, r2 = r * r;
    const [ax, ay] = a, [bx, by] = b;
    const x0 = Math.max(0, Math.floor(Math.min(ax, bx) - r)), x1 = Math.min(W - 1, Math.ceil(Math.max(ax, bx) + r));
    const y0 = Math.max(0, Math.floor(Math.min(ay, by) - r)), y1 = Math.min(H - 1, Math.ceil(Math.max(ay, by) + r));
    if (x0 > x1 || y0 > y1) return;
    const dx = bx - ax, dy = by - ay, len2 = dx * dx + dy * dy;
    const s = this.strokes;
    for (let y = y0; y <= y1; y++) {
      const py = y + 0.5;
      for (let x = x0; x <= x1; x++) {
        const px = x + 0.5;
        const t = len2 > 0 ? clamp(((px - ax) * dx + (py - ay) * dy) / len2, 0, 1) : 0;
        const ex = ax + t * dx - px, ey = ay + t * dy - py;
        if (ex * ex + ey * ey <= r2) s[y * W + x] = value;
      }
    }
    // The same capsule, for display.
    const ctx = this.strokeLayer.getContext("2d");
    ctx.fillStyle = ctx.strokeStyle = STROKE_COLOURS[value];
    ctx.lineCap = "round";
    ctx.lineWidth = 2 * r;
    ctx.beginPath();
    if (len2 > 0) {
      ctx.moveTo(ax, ay);
      ctx.lineTo(bx, by);
      ctx.stroke();
    } else {
      ctx.arc(ax, ay, r, 0, 2 * Math.PI);
      ctx.fill();
    }
  }

  // ---------------------------------------------------------------- display

  requestDraw() {
    if (this.frame) return;
    this.frame = requestAnimationFrame(() => this.draw());
  }

  draw() {
    if (this.frame) cancelAnimationFrame(this.frame);
    this.frame = 0;
    const c = this.canvas, ctx = this.ctx;
    if (!this.image || !c.width) return;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.globalAlpha = 1;
    ctx.imageSmoothingEnabled = true;
    ctx.clearRect(0, 0, c.width, c.height);
    ctx.drawImage(this.photo, 0, 0, c.width, c.height);
    if (this.overlay && this.maskLayer) ctx.drawImage(this.maskLayer, 0, 0, c.width, c.height);
    if (this.strokeCount || (this.drag && this.drag.kind === "stroke")) {
      ctx.globalAlpha = STROKE_ALPHA;
      ctx.drawImage(this.strokeLayer, 0, 0, c.width, c.height);
      ctx.globalAlpha = 1;
    }
    const sx = c.width / this.width, sy = c.height / this.height, dpr = this.dpr || 1;
    const box = this.drag && this.drag.kind === "box" ? this.boxFrom(this.drag.start, this.drag.end) : this.box;
    if (box) {
      const rect = [box[0] * sx, box[1] * sy, box[2] * sx, box[3] * sy];
      ctx.lineWidth = 3 * dpr;
      ctx.setLineDash([]);
      ctx.strokeStyle = "rgba(0, 0, 0, 0.6)";
      ctx.strokeRect(...rect);
      ctx.lineWidth = 1.5 * dpr;
      ctx.setLineDash([6 * dpr, 4 * dpr]);
      ctx.strokeStyle = BOX_COLOUR;
      ctx.strokeRect(...rect);
      ctx.setLineDash([]);
    }
    if (this.mode !== "box" && this.hover) {
      // The brush outline: its true radius in image pixels.
      ctx.beginPath();
      ctx.ellipse(this.hover[0] * sx, this.hover[1] * sy, this.radius * sx, this.radius * sy, 0, 0, 2 * Math.PI);
      ctx.lineWidth = 3 * dpr;
      ctx.strokeStyle = "rgba(0, 0, 0, 0.6)";
      ctx.stroke();
      ctx.lineWidth = 1.5 * dpr;
      ctx.strokeStyle = STROKE_COLOURS[this.mode === "object" ? STROKE_OBJECT : STROKE_BACKGROUND];
      ctx.stroke();
    }
  }
}
