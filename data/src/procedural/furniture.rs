//! Chairs, tables and benches.

use super::{Ctx, M_ACCENT, M_FRAME, M_MAIN};
use glam::{Mat3, Vec3};

/// A leg/post/rod between two points: round (n-gon) or square.
fn rod(c: &mut Ctx, a: Vec3, b: Vec3, w: f32, round: bool, mat: u16) {
    if round {
        c.a.cylinder(a, b, w * 0.5, 14, mat);
    } else {
        c.a.beam(a, b, w, w, mat);
    }
}

/// Tapered round leg or square leg (taper < 1 shrinks the bottom).
fn leg(c: &mut Ctx, top: Vec3, bottom: Vec3, w: f32, round: bool, taper: f32, mat: u16) {
    if round {
        c.a.frustum(bottom, top, w * 0.5 * taper, w * 0.5, 14, mat);
    } else if (taper - 1.0).abs() > 1e-3 {
        let sq = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]];
        let poly: Vec<[f32; 2]> = sq
            .iter()
            .map(|p| [p[0] * w * taper, p[1] * w * taper])
            .collect();
        let d = top - bottom;
        let len = d.length();
        let axis = d / len;
        let (u, v) = crate::parts::perpendicular_basis(axis);
        // loft from bottom (small) to top (large); perpendicular_basis gives u x v = axis
        c.a.loft(bottom, u, v, &poly, len, 1.0 / taper, Vec3::ZERO, mat);
    } else {
        c.a.beam(bottom, top, w, w, mat);
    }
}

/// Geometry of a (possibly tilted) back plane: P(x, t) = (x, y0 + t h, z0 + t h tan(tilt)).
struct BackPlane {
    y0: f32,
    z0: f32,
    h: f32,
    tan: f32,
    rot: Mat3,
    cos: f32,
}

impl BackPlane {
    fn new(y0: f32, z0: f32, h: f32, tilt_deg: f32) -> Self {
        let t = tilt_deg.to_radians();
        let up = Vec3::new(0.0, t.cos(), t.sin());
        let nrm = Vec3::new(0.0, -t.sin(), t.cos());
        BackPlane {
            y0,
            z0,
            h,
            tan: t.tan(),
            rot: Mat3::from_cols(Vec3::X, up, nrm),
            cos: t.cos(),
        }
    }
    fn p(&self, x: f32, t: f32) -> Vec3 {
        Vec3::new(x, self.y0 + t * self.h, self.z0 + t * self.h * self.tan)
    }
    /// Box in the back plane: x range, t range, thickness (along the plane normal), offset
    /// along the normal.
    #[allow(clippy::too_many_arguments)]
    fn slab(&self, c: &mut Ctx, x0: f32, x1: f32, t0: f32, t1: f32, thick: f32, mat: u16) {
        let centre = self.p((x0 + x1) * 0.5, (t0 + t1) * 0.5);
        let half = Vec3::new(
            (x1 - x0) * 0.5,
            (t1 - t0) * self.h * 0.5 / self.cos,
            thick * 0.5,
        );
        c.a.obox(centre, half, self.rot, mat);
    }
}

pub(crate) fn chair(c: &mut Ctx) {
    let sw = c.r.range(0.38, 0.58);
    let sd = c.r.range(0.36, 0.55);
    let sh = c.r.range(0.38, 0.50);
    let st = c.r.range(0.025, 0.075);
    let y0 = sh - st;
    let ymid = sh - st * 0.5;

    let back_style = c.r.weighted(&[0.21, 0.25, 0.17, 0.15, 0.13, 0.09]);
    let stool = back_style == 5;
    let round_seat = stool && c.r.chance(0.6);
    if round_seat {
        c.a.elliptic_frustum(
            Vec3::new(0.0, y0, 0.0),
            Vec3::new(0.0, sh, 0.0),
            Vec3::X,
            Vec3::Z,
            sw * 0.5,
            sd * 0.5,
            1.0,
            28,
            M_MAIN,
        );
        c.tag("seat:round");
    } else {
        c.a.aabox(
            Vec3::new(-sw * 0.5, y0, -sd * 0.5),
            Vec3::new(sw * 0.5, sh, sd * 0.5),
            M_MAIN,
        );
        c.tag("seat:box");
    }

    // ---- legs ----
    let legs_style = if stool {
        c.r.weighted(&[0.7, 0.3, 0.0, 0.0])
    } else {
        c.r.weighted(&[0.6, 0.13, 0.12, 0.15])
    };
    let lt = c.r.range(0.022, 0.05);
    let round = c.r.chance(0.45);
    let sx = if round_seat {
        sw * 0.5 * 0.68
    } else {
        sw * 0.5 - lt * 0.5 - c.r.range(0.006, 0.04)
    };
    let sz = if round_seat {
        sd * 0.5 * 0.68
    } else {
        sd * 0.5 - lt * 0.5 - c.r.range(0.006, 0.04)
    };
    match legs_style {
        0 => {
            c.tag("legs:four");
            let splay = if c.r.chance(0.35) {
                c.r.range(0.01, 0.05)
            } else {
                0.0
            };
            let taper = if c.r.chance(0.3) {
                c.r.range(0.55, 0.9)
            } else {
                1.0
            };
            let corners = [(-1.0f32, -1.0f32), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]; // FL FR BR BL
            let top = |i: usize| Vec3::new(corners[i].0 * sx, ymid, corners[i].1 * sz);
            let bot = |i: usize| {
                Vec3::new(
                    corners[i].0 * (sx + splay),
                    0.0,
                    corners[i].1 * (sz + splay),
                )
            };
            for i in 0..4 {
                leg(c, top(i), bot(i), lt, round, taper, M_FRAME);
            }
            let at = |i: usize, y: f32| -> Vec3 {
                let (a, b) = (bot(i), top(i));
                a + (b - a) * (y / ymid)
            };
            let kind = c.r.weighted(&[0.3, 0.2, 0.35, 0.15]);
            let ys = c.r.range(0.1, 0.35) * sh;
            let ys2 = ys + c.r.range(-0.04, 0.04);
            let w = lt * c.r.range(0.45, 0.75) * taper.max(0.8);
            match kind {
                1 => {
                    c.tag("stretchers:H");
                    rod(c, at(0, ys), at(3, ys), w, round, M_FRAME);
                    rod(c, at(1, ys), at(2, ys), w, round, M_FRAME);
                    let m0 = (at(0, ys) + at(3, ys)) * 0.5;
                    let m1 = (at(1, ys) + at(2, ys)) * 0.5;
                    rod(c, m0, m1, w * 0.9, round, M_FRAME);
                }
                2 => {
                    c.tag("stretchers:box");
                    rod(c, at(0, ys), at(1, ys), w, round, M_FRAME);
                    rod(c, at(3, ys), at(2, ys), w, round, M_FRAME);
                    rod(c, at(0, ys2), at(3, ys2), w, round, M_FRAME);
                    rod(c, at(1, ys2), at(2, ys2), w, round, M_FRAME);
                }
                3 => {
                    c.tag("stretchers:side");
                    rod(c, at(0, ys), at(3, ys), w, round, M_FRAME);
                    rod(c, at(1, ys), at(2, ys), w, round, M_FRAME);
                }
                _ => c.tag("stretchers:none"),
            }
        }
        1 => {
            c.tag("legs:pedestal");
            let rc = c.r.range(0.018, 0.035);
            let hb = c.r.range(0.05, 0.09);
            c.a.cylinder(
                Vec3::new(0.0, hb * 0.5, 0.0),
                Vec3::new(0.0, ymid, 0.0),
                rc,
                16,
                M_FRAME,
            );
            // support plate under the seat
            let pw = c.r.range(0.12, 0.22);
            c.a.aabox(
                Vec3::new(-pw * 0.5, y0 - 0.02, -pw * 0.5),
                Vec3::new(pw * 0.5, ymid, pw * 0.5),
                M_FRAME,
            );
            if c.r.chance(0.3) {
                c.tag("base:disc");
                let rb = c.r.range(0.18, 0.27);
                c.a.cylinder(
                    Vec3::new(0.0, 0.0, 0.0),
                    Vec3::new(0.0, c.r.range(0.015, 0.03), 0.0),
                    rb,
                    32,
                    M_FRAME,
                );
            } else {
                let spokes = if c.r.chance(0.7) { 5 } else { 4 };
                c.tag(format!("base:star({spokes})"));
                let len = c.r.range(0.2, 0.3);
                let bw = c.r.range(0.025, 0.045);
                let wheel_r = c.r.range(0.02, 0.03);
                let phase = c.r.range(0.0, 1.0);
                c.a.cylinder(
                    Vec3::new(0.0, wheel_r * 2.0 - 0.005, 0.0),
                    Vec3::new(0.0, hb + 0.03, 0.0),
                    rc * 1.6,
                    16,
                    M_FRAME,
                );
                for k in 0..spokes {
                    let ang = std::f32::consts::TAU * (k as f32 + phase) / spokes as f32;
                    let d = Vec3::new(ang.cos(), 0.0, ang.sin());
                    let a = Vec3::new(0.0, hb, 0.0);
                    let b = d * len + Vec3::new(0.0, wheel_r * 2.2, 0.0);
                    c.a.beam(a, b, bw, bw * 0.8, M_FRAME);
                    // caster: a short horizontal wheel under the spoke end
                    let side = Vec3::Y.cross(d).normalize();
                    let wc = d * (len - 0.005) + Vec3::new(0.0, wheel_r, 0.0);
                    c.a.cylinder(wc - side * 0.012, wc + side * 0.012, wheel_r, 12, M_ACCENT);
                    c.a.cylinder(
                        b - Vec3::new(0.0, wheel_r * 0.8, 0.0),
                        b + Vec3::new(0.0, 0.01, 0.0),
                        0.006,
                        8,
                        M_FRAME,
                    );
                }
            }
        }
        2 => {
            c.tag("legs:sled");
            let rr = lt * 0.5;
            for s in [-1.0f32, 1.0] {
                let x = s * sx;
                let f = Vec3::new(x, rr, -sz);
                let b = Vec3::new(x, rr, sz);
                c.a.cylinder(
                    Vec3::new(x, rr, -sz - 0.03),
                    Vec3::new(x, rr, sz + 0.03),
                    rr,
                    12,
                    M_FRAME,
                );
                c.a.cylinder(f, Vec3::new(x, ymid, -sz), rr, 12, M_FRAME);
                c.a.cylinder(b, Vec3::new(x, ymid, sz), rr, 12, M_FRAME);
            }
        }
        _ => {
            let pt = c.r.range(0.02, 0.05);
            let x = sw * 0.5 - pt * 0.5 - c.r.range(0.004, 0.02);
            let zf = sd * 0.5 - c.r.range(0.004, 0.03);
            if c.r.chance(0.5) {
                c.tag("legs:panels");
                for s in [-1.0f32, 1.0] {
                    c.a.aabox(
                        Vec3::new(s * x - pt * 0.5, 0.0, -zf),
                        Vec3::new(s * x + pt * 0.5, ymid, zf),
                        M_FRAME,
                    );
                }
            } else {
                c.tag("legs:panel-frames");
                let bar = c.r.range(0.03, 0.06);
                for s in [-1.0f32, 1.0] {
                    let (x0, x1) = (s * x - pt * 0.5, s * x + pt * 0.5);
                    c.a.aabox(Vec3::new(x0, 0.0, -zf), Vec3::new(x1, bar, zf), M_FRAME);
                    c.a.aabox(
                        Vec3::new(x0 + 0.001, bar * 0.5, -zf + 0.002),
                        Vec3::new(x1 - 0.001, ymid, -zf + bar),
                        M_FRAME,
                    );
                    c.a.aabox(
                        Vec3::new(x0 + 0.001, bar * 0.5, zf - bar),
                        Vec3::new(x1 - 0.001, ymid, zf - 0.002),
                        M_FRAME,
                    );
                }
            }
        }
    }

    // ---- back ----
    if stool {
        c.tag("back:none");
        return;
    }
    let bh = c.r.range(0.28, 0.55);
    let tilt = c.r.range(0.0, 16.0);
    let bt = c.r.range(0.018, 0.05);
    let zb = sd * 0.5 - bt * 0.5 - c.r.range(0.004, 0.03);
    let bp = BackPlane::new(sh, zb, bh, tilt);
    let t_pen = -(st * 0.5) / bh; // reach mid-seat
    let bw = sw * c.r.range(0.8, 0.97);
    let pw = c.r.range(0.02, 0.045);
    let px = bw * 0.5 - pw * 0.5;
    let rh = c.r.range(0.04, 0.1);
    let rail_t0 = 1.0 - rh / bh;
    let rail_t1 = 1.0 - 0.012 / bh;
    let rt = pw * c.r.range(0.55, 0.8);
    let has_posts = back_style != 0;
    if has_posts {
        let round_posts = c.r.chance(0.35);
        for s in [-1.0f32, 1.0] {
            if round_posts {
                c.a.cylinder(
                    bp.p(s * px, t_pen),
                    bp.p(s * px, 1.0),
                    pw * 0.5,
                    12,
                    M_FRAME,
                );
            } else {
                bp.slab(
                    c,
                    s * px - pw * 0.5,
                    s * px + pw * 0.5,
                    t_pen,
                    1.0,
                    pw,
                    M_FRAME,
                );
            }
        }
    }
    match back_style {
        0 => {
            c.tag("back:solid");
            bp.slab(c, -bw * 0.5, bw * 0.5, t_pen, 1.0, bt, M_MAIN);
        }
        1 => {
            let n = c.r.int(2, 6) as usize;
            c.tag(format!("back:vslats({n})"));
            bp.slab(c, -px, px, rail_t0, rail_t1, rt, M_MAIN);
            let bottom_rail = c.r.chance(0.4);
            let t_start = if bottom_rail {
                let tb = c.r.range(0.08, 0.25);
                bp.slab(c, -px, px, tb, tb + rh * 0.7 / bh, rt, M_MAIN);
                tb + rh * 0.35 / bh
            } else {
                t_pen
            };
            let inner = 2.0 * (px - pw * 0.5);
            let spacing = inner / n as f32;
            let w = spacing * c.r.range(0.25, 0.6);
            for k in 0..n {
                let x = -px + pw * 0.5 + spacing * (k as f32 + 0.5);
                bp.slab(
                    c,
                    x - w * 0.5,
                    x + w * 0.5,
                    t_start,
                    (rail_t0 + rail_t1) * 0.5,
                    rt * 0.6,
                    M_MAIN,
                );
            }
        }
        2 => {
            let k = c.r.int(2, 4) as usize;
            c.tag(format!("back:ladder({k})"));
            let tl = c.r.range(0.15, 0.4);
            for i in 0..k {
                let t = tl + (1.0 - tl - rh / bh) * i as f32 / (k - 1) as f32;
                let h = rh * c.r.range(0.5, 1.0) / bh;
                let t0 = (t - h * 0.5).min(rail_t1 - h);
                bp.slab(c, -px, px, t0, t0 + h, rt, M_MAIN);
            }
        }
        3 => {
            c.tag("back:frame");
            bp.slab(c, -px, px, rail_t0, rail_t1, rt, M_MAIN);
            if c.r.chance(0.4) {
                let tm = c.r.range(0.3, 0.6);
                bp.slab(c, -px, px, tm, tm + rh * 0.6 / bh, rt, M_MAIN);
                c.tag("back:mid-rail");
            }
        }
        _ => {
            c.tag("back:splat");
            bp.slab(c, -px, px, rail_t0, rail_t1, rt, M_MAIN);
            let w = bw * c.r.range(0.25, 0.5);
            bp.slab(
                c,
                -w * 0.5,
                w * 0.5,
                t_pen,
                (rail_t0 + rail_t1) * 0.5,
                rt * 0.7,
                M_MAIN,
            );
        }
    }

    // ---- armrests ----
    if c.r.chance(0.35) {
        c.tag("arms");
        let ya = sh + c.r.range(0.15, 0.26).min(bh * 0.8);
        let aw = c.r.range(0.03, 0.06);
        let ah = c.r.range(0.02, 0.04);
        let ta = (ya - sh) / bh;
        let zback = bp.p(0.0, ta).z + bt.max(pw) * 0.2;
        let zfront = -sd * 0.5 + c.r.range(0.0, 0.06);
        let xa = if has_posts {
            px
        } else {
            bw * 0.5 - aw * 0.5 - 0.004
        };
        let support_round = c.r.chance(0.5);
        for s in [-1.0f32, 1.0] {
            let x = s * xa;
            c.a.aabox(
                Vec3::new(x - aw * 0.5, ya - ah * 0.5, zfront - 0.02),
                Vec3::new(x + aw * 0.5, ya + ah * 0.5, zback),
                M_FRAME,
            );
            let zs = zfront + 0.01 + c.r.range(0.0, 0.04);
            let sw2 = aw * 0.6;
            if support_round {
                c.a.cylinder(
                    Vec3::new(x, ymid, zs),
                    Vec3::new(x, ya, zs),
                    sw2 * 0.5,
                    12,
                    M_FRAME,
                );
            } else {
                c.a.aabox(
                    Vec3::new(x - sw2 * 0.5, ymid, zs - sw2 * 0.5),
                    Vec3::new(x + sw2 * 0.5, ya, zs + sw2 * 0.5),
                    M_FRAME,
                );
            }
        }
    }
}

pub(crate) fn table(c: &mut Ctx) {
    let top_kind = c.r.weighted(&[0.72, 0.18, 0.10]);
    let tw = c.r.range(0.6, 1.8);
    let td = match top_kind {
        1 => tw.min(1.3),
        _ => c.r.range(0.45, 1.0).min(tw),
    };
    let tw = if top_kind == 1 { td } else { tw };
    let th = c.r.range(0.42, 0.78);
    let tt = c.r.range(0.02, 0.06);
    let y0 = th - tt;
    let ymid = th - tt * 0.5;
    match top_kind {
        0 => {
            c.tag("top:rect");
            c.a.aabox(
                Vec3::new(-tw * 0.5, y0, -td * 0.5),
                Vec3::new(tw * 0.5, th, td * 0.5),
                M_MAIN,
            );
        }
        1 => {
            c.tag("top:round");
            c.a.cylinder(
                Vec3::new(0.0, y0, 0.0),
                Vec3::new(0.0, th, 0.0),
                tw * 0.5,
                40,
                M_MAIN,
            );
        }
        _ => {
            c.tag("top:oval");
            c.a.elliptic_frustum(
                Vec3::new(0.0, y0, 0.0),
                Vec3::new(0.0, th, 0.0),
                Vec3::X,
                Vec3::Z,
                tw * 0.5,
                td * 0.5,
                1.0,
                40,
                M_MAIN,
            );
        }
    }
    let base = if top_kind == 0 {
        c.r.weighted(&[0.56, 0.15, 0.12, 0.17])
    } else {
        c.r.weighted(&[0.55, 0.0, 0.45, 0.0])
    };
    let lt = c.r.range(0.03, 0.07);
    let round = c.r.chance(0.4);
    match base {
        0 => {
            c.tag("base:four-legs");
            let (lx, lz) = if top_kind == 0 {
                (
                    tw * 0.5 - lt * 0.5 - c.r.range(0.01, 0.12),
                    td * 0.5 - lt * 0.5 - c.r.range(0.01, 0.1),
                )
            } else {
                (tw * 0.5 * 0.62, td * 0.5 * 0.62)
            };
            let taper = if c.r.chance(0.3) {
                c.r.range(0.55, 0.9)
            } else {
                1.0
            };
            let corners = [(-1.0f32, -1.0f32), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
            let p = |i: usize, y: f32| Vec3::new(corners[i].0 * lx, y, corners[i].1 * lz);
            for i in 0..4 {
                leg(c, p(i, ymid), p(i, 0.0), lt, round, taper, M_FRAME);
            }
            if top_kind == 0 && c.r.chance(0.55) {
                c.tag("apron");
                let ah = c.r.range(0.05, 0.12);
                let at = lt * 0.45;
                let ya = y0 - ah;
                for (i, j) in [(0, 1), (3, 2), (0, 3), (1, 2)] {
                    let (a, b) = (p(i, 0.0), p(j, 0.0));
                    let d = (b - a).normalize();
                    let side = Vec3::Y.cross(d).normalize();
                    let mid = (a + b) * 0.5;
                    let len = (b - a).length();
                    c.a.obox(
                        Vec3::new(mid.x, (ya + ymid) * 0.5, mid.z),
                        Vec3::new(len * 0.5, (ymid - ya) * 0.5, at * 0.5),
                        Mat3::from_cols(d, Vec3::Y, side),
                        M_FRAME,
                    );
                }
            }
            let lower = c.r.weighted(&[0.2, 0.15, 0.22, 0.28, 0.15]);
            let ys = c.r.range(0.1, 0.3) * th;
            let w = lt * c.r.range(0.4, 0.7) * taper.max(0.75);
            let at = |i: usize, y: f32| {
                let a = p(i, 0.0);
                Vec3::new(a.x, y, a.z)
            };
            match lower {
                1 => {
                    c.tag("stretchers:H");
                    rod(c, at(0, ys), at(3, ys), w, round, M_FRAME);
                    rod(c, at(1, ys), at(2, ys), w, round, M_FRAME);
                    rod(
                        c,
                        (at(0, ys) + at(3, ys)) * 0.5,
                        (at(1, ys) + at(2, ys)) * 0.5,
                        w,
                        round,
                        M_FRAME,
                    );
                }
                2 => {
                    c.tag("stretchers:box");
                    for (i, j) in [(0, 1), (3, 2), (0, 3), (1, 2)] {
                        rod(c, at(i, ys), at(j, ys), w, round, M_FRAME);
                    }
                }
                3 => {
                    c.tag("shelf");
                    let sth = c.r.range(0.015, 0.03);
                    let m = lt * 0.3;
                    c.a.aabox(
                        Vec3::new(-lx - m, ys, -lz - m),
                        Vec3::new(lx + m, ys + sth, lz + m),
                        M_MAIN,
                    );
                }
                4 => {
                    c.tag("stretchers:side");
                    rod(c, at(0, ys), at(3, ys), w, round, M_FRAME);
                    rod(c, at(1, ys), at(2, ys), w, round, M_FRAME);
                }
                _ => c.tag("stretchers:none"),
            }
        }
        1 => {
            let two = c.r.chance(0.55);
            c.tag(if two {
                "base:trestle(2 uprights)"
            } else {
                "base:trestle"
            });
            let ex = tw * 0.5 - c.r.range(0.06, 0.2);
            let fl = td * c.r.range(0.6, 0.9);
            let fh = c.r.range(0.03, 0.06);
            let uw = c.r.range(0.04, 0.08);
            let cleat = c.r.range(0.03, 0.05);
            let ys = c.r.range(0.2, 0.45) * th;
            for s in [-1.0f32, 1.0] {
                let x = s * ex;
                c.a.aabox(
                    Vec3::new(x - uw * 0.5, 0.0, -fl * 0.5),
                    Vec3::new(x + uw * 0.5, fh, fl * 0.5),
                    M_FRAME,
                );
                c.a.aabox(
                    Vec3::new(x - uw * 0.45, y0 - cleat, -fl * 0.45),
                    Vec3::new(x + uw * 0.45, ymid, fl * 0.45),
                    M_FRAME,
                );
                if two {
                    let zz = fl * 0.25;
                    for zs in [-zz, zz] {
                        c.a.aabox(
                            Vec3::new(x - uw * 0.4, fh * 0.5, zs - uw * 0.4),
                            Vec3::new(x + uw * 0.4, y0 - cleat * 0.5, zs + uw * 0.4),
                            M_FRAME,
                        );
                    }
                    c.a.aabox(
                        Vec3::new(x - uw * 0.35, ys - 0.005, -zz),
                        Vec3::new(x + uw * 0.35, ys + 0.065, zz),
                        M_FRAME,
                    );
                } else {
                    c.a.aabox(
                        Vec3::new(x - uw * 0.4, fh * 0.5, -uw),
                        Vec3::new(x + uw * 0.4, y0 - cleat * 0.5, uw),
                        M_FRAME,
                    );
                }
            }
            let sw = c.r.range(0.03, 0.055);
            c.a.aabox(
                Vec3::new(-ex, ys, -sw * 0.5),
                Vec3::new(ex, ys + sw, sw * 0.5),
                M_FRAME,
            );
        }
        2 => {
            c.tag("base:pedestal");
            let rc = c.r.range(0.035, 0.09);
            c.a.cylinder(
                Vec3::new(0.0, 0.01, 0.0),
                Vec3::new(0.0, ymid, 0.0),
                rc,
                20,
                M_FRAME,
            );
            let plate = c.r.range(0.12, 0.3).min(tw * 0.4);
            c.a.cylinder(
                Vec3::new(0.0, y0 - 0.02, 0.0),
                Vec3::new(0.0, ymid, 0.0),
                plate,
                24,
                M_FRAME,
            );
            if c.r.chance(0.5) {
                c.tag("feet:disc");
                c.a.cylinder(
                    Vec3::ZERO,
                    Vec3::new(0.0, c.r.range(0.02, 0.05), 0.0),
                    c.r.range(0.18, 0.35).min(tw * 0.45),
                    32,
                    M_FRAME,
                );
            } else {
                let k = if c.r.chance(0.6) { 4 } else { 3 };
                c.tag(format!("feet:{k}"));
                let len = c.r.range(0.2, 0.4).min(tw * 0.45);
                let fw = c.r.range(0.04, 0.07);
                let phase = if c.r.chance(0.5) { 0.5 } else { 0.0 };
                for i in 0..k {
                    let ang = std::f32::consts::TAU * (i as f32 + phase) / k as f32
                        + std::f32::consts::FRAC_PI_4;
                    let d = Vec3::new(ang.cos(), 0.0, ang.sin());
                    c.a.beam(
                        Vec3::new(0.0, fw * 0.4, 0.0),
                        d * len + Vec3::new(0.0, fw * 0.4, 0.0),
                        fw * 0.8,
                        fw * 0.8,
                        M_FRAME,
                    );
                }
            }
        }
        _ => {
            c.tag("base:panels");
            let pt = c.r.range(0.02, 0.06);
            let ex = tw * 0.5 - pt * 0.5 - c.r.range(0.005, 0.08);
            let pz = td * 0.5 * c.r.range(0.8, 0.96);
            for s in [-1.0f32, 1.0] {
                c.a.aabox(
                    Vec3::new(s * ex - pt * 0.5, 0.0, -pz),
                    Vec3::new(s * ex + pt * 0.5, ymid, pz),
                    M_FRAME,
                );
            }
            match c.r.weighted(&[0.35, 0.35, 0.3]) {
                0 => {
                    c.tag("modesty-panel");
                    let z = pz * c.r.range(0.4, 0.8);
                    // a modesty panel that stops below the top (leaves a slot: genus > 0)
                    let yb = th * c.r.range(0.15, 0.45);
                    let yt = (y0 - c.r.range(0.04, 0.15)).max(yb + 0.05);
                    c.a.aabox(
                        Vec3::new(-ex, yb, z - 0.01),
                        Vec3::new(ex, yt, z + 0.01),
                        M_FRAME,
                    );
                }
                1 => {
                    c.tag("shelf");
                    let ys = th * c.r.range(0.1, 0.35);
                    c.a.aabox(
                        Vec3::new(-ex, ys, -pz * 0.9),
                        Vec3::new(ex, ys + 0.02, pz * 0.9),
                        M_MAIN,
                    );
                }
                _ => c.tag("open"),
            }
        }
    }
}

pub(crate) fn bench(c: &mut Ctx) {
    let bl = c.r.range(0.9, 1.8);
    let bd = c.r.range(0.3, 0.5);
    let bh = c.r.range(0.38, 0.5);
    let st = c.r.range(0.025, 0.05);
    let y0 = bh - st;
    let ymid = bh - st * 0.5;
    let slats = c.r.chance(0.6);
    let legs_kind = c.r.weighted(&[0.4, 0.25, 0.35]);
    let lt = c.r.range(0.035, 0.07);
    let lx = bl * 0.5 - lt * 0.5 - c.r.range(0.03, 0.15);
    let mut lz = bd * 0.5 - lt * 0.5 - c.r.range(0.01, 0.05);
    // Height where legs end (inside the seat or inside the cross members).
    let mut leg_top = ymid;
    if slats {
        let n = c.r.int(3, 6) as usize;
        c.tag(format!("seat:slats({n})"));
        let pitch = bd / n as f32;
        let w = pitch * c.r.range(0.6, 0.85);
        for k in 0..n {
            let z = -bd * 0.5 + pitch * (k as f32 + 0.5);
            c.a.aabox(
                Vec3::new(-bl * 0.5, y0, z - w * 0.5),
                Vec3::new(bl * 0.5, bh, z + w * 0.5),
                M_MAIN,
            );
        }
        // cross members under the slats at the leg positions (and the middle for long benches)
        let ch = c.r.range(0.03, 0.06);
        let cw = lt * c.r.range(0.8, 1.1);
        let mut xs = vec![-lx, lx];
        if bl > 1.3 {
            xs.push(0.0);
        }
        let cz = bd * 0.5 - pitch * 0.5 + w * 0.2;
        for x in xs {
            c.a.aabox(
                Vec3::new(x - cw * 0.5, y0 - ch, -cz),
                Vec3::new(x + cw * 0.5, y0 + st * 0.5, cz),
                M_FRAME,
            );
        }
        leg_top = y0 - ch * 0.5;
        lz = lz.min(cz - lt * 0.5 - 0.003);
    } else {
        c.tag("seat:slab");
        c.a.aabox(
            Vec3::new(-bl * 0.5, y0, -bd * 0.5),
            Vec3::new(bl * 0.5, bh, bd * 0.5),
            M_MAIN,
        );
    }
    let round = c.r.chance(0.35);
    match legs_kind {
        0 => {
            c.tag("legs:four");
            for (sx, sz) in [(-1.0f32, -1.0f32), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                rod(
                    c,
                    Vec3::new(sx * lx, leg_top, sz * lz),
                    Vec3::new(sx * lx, 0.0, sz * lz),
                    lt,
                    round,
                    M_FRAME,
                );
            }
            if c.r.chance(0.6) {
                c.tag("stretchers");
                let ys = c.r.range(0.1, 0.3) * bh;
                let w = lt * 0.6;
                for sx in [-1.0f32, 1.0] {
                    rod(
                        c,
                        Vec3::new(sx * lx, ys, -lz),
                        Vec3::new(sx * lx, ys, lz),
                        w,
                        round,
                        M_FRAME,
                    );
                }
                if c.r.chance(0.5) {
                    rod(
                        c,
                        Vec3::new(-lx, ys, 0.0),
                        Vec3::new(lx, ys, 0.0),
                        w,
                        round,
                        M_FRAME,
                    );
                }
            }
        }
        1 => {
            let pt = c.r.range(0.03, 0.06);
            let pz = lz + lt * 0.5;
            if c.r.chance(0.5) {
                c.tag("legs:end-panels");
                for sx in [-1.0f32, 1.0] {
                    c.a.aabox(
                        Vec3::new(sx * lx - pt * 0.5, 0.0, -pz),
                        Vec3::new(sx * lx + pt * 0.5, leg_top, pz),
                        M_FRAME,
                    );
                }
            } else {
                c.tag("legs:end-frames");
                let bar = c.r.range(0.03, 0.06);
                for sx in [-1.0f32, 1.0] {
                    let (x0, x1) = (sx * lx - pt * 0.5, sx * lx + pt * 0.5);
                    c.a.aabox(
                        Vec3::new(x0, 0.0, -pz),
                        Vec3::new(x0 + pt, bar, pz),
                        M_FRAME,
                    );
                    c.a.aabox(
                        Vec3::new(x0 + 0.001, bar * 0.5, -pz + 0.003),
                        Vec3::new(x1 - 0.001, leg_top, -pz + bar),
                        M_FRAME,
                    );
                    c.a.aabox(
                        Vec3::new(x0 + 0.001, bar * 0.5, pz - bar),
                        Vec3::new(x1 - 0.001, leg_top, pz - 0.003),
                        M_FRAME,
                    );
                }
            }
        }
        _ => {
            c.tag("legs:A-frames");
            let foot = bd * 0.5 * c.r.range(0.75, 1.0);
            let topz = bd * 0.5 * c.r.range(0.15, 0.4);
            let w = lt * 0.8;
            let yc = bh * c.r.range(0.2, 0.45);
            for sx in [-1.0f32, 1.0] {
                let x = sx * lx;
                for sz in [-1.0f32, 1.0] {
                    rod(
                        c,
                        Vec3::new(x, 0.0, sz * foot),
                        Vec3::new(x, leg_top, sz * topz),
                        w,
                        round,
                        M_FRAME,
                    );
                }
                let t = yc / leg_top;
                let zc = foot + (topz - foot) * t;
                rod(
                    c,
                    Vec3::new(x, yc, -zc),
                    Vec3::new(x, yc, zc),
                    w * 0.8,
                    round,
                    M_FRAME,
                );
            }
        }
    }
    // backrest
    if c.r.chance(0.5) {
        let h = c.r.range(0.25, 0.45);
        let tilt = c.r.range(0.0, 18.0);
        let pw = c.r.range(0.03, 0.05);
        let z = bd * 0.5 - pw * 0.5 - 0.006;
        let bp = BackPlane::new(bh, z, h, tilt);
        let tpen = -(st * 0.7) / h;
        let mut xs = vec![-lx, lx];
        if bl > 1.3 && c.r.chance(0.6) {
            xs.push(0.0);
        }
        for &x in &xs {
            bp.slab(c, x - pw * 0.5, x + pw * 0.5, tpen, 1.0, pw, M_FRAME);
        }
        let k = c.r.int(1, 4) as usize;
        c.tag(format!("back:rails({k})"));
        let rh = (c.r.range(0.5, 0.8) * h / (k as f32 * 1.6)).min(0.1);
        let ext = c.r.range(0.0, 0.08);
        let t_first = c.r.range(0.2, 0.5);
        for i in 0..k {
            let t = if k == 1 {
                1.0 - rh / h - 0.03 / h
            } else {
                t_first + (1.0 - rh / h - 0.03 / h - t_first) * i as f32 / (k - 1) as f32
            };
            bp.slab(c, -lx - ext, lx + ext, t, t + rh / h, pw * 0.6, M_MAIN);
        }
        if c.r.chance(0.45) {
            c.tag("arms");
            let ya = bh + c.r.range(0.15, 0.25).min(h * 0.9);
            let aw = c.r.range(0.035, 0.06);
            let ta = (ya - bh) / h;
            let zb = bp.p(0.0, ta).z;
            for sx in [-1.0f32, 1.0] {
                let x = sx * (lx + pw * 0.5 + aw * 0.5 - 0.004).min(bl * 0.5 - aw * 0.5 - 0.005);
                c.a.aabox(
                    Vec3::new(x - aw * 0.5, ya - 0.015, -bd * 0.5 - 0.02),
                    Vec3::new(x + aw * 0.5, ya + 0.015, zb),
                    M_FRAME,
                );
                let zs = -bd * 0.5 + 0.03;
                c.a.aabox(
                    Vec3::new(x - aw * 0.3, ymid, zs - 0.015),
                    Vec3::new(x + aw * 0.3, ya, zs + 0.015),
                    M_FRAME,
                );
            }
        }
    } else {
        c.tag("back:none");
    }
}
