//! Mugs (handle towards +X) and lamps (desk-lamp heads towards -Z).

use super::{Ctx, M_ACCENT, M_FRAME, M_MAIN};
use glam::Vec3;
use std::f32::consts::{PI, TAU};

pub(crate) fn mug(c: &mut Ctx) {
    let h = c.r.range(0.08, 0.13);
    let r = c.r.range(0.035, 0.06);
    let wall = c.r.range(0.0035, 0.008);
    let taper = if c.r.chance(0.6) {
        c.r.range(0.95, 1.08)
    } else {
        c.r.range(0.8, 1.3)
    };
    let bt = c.r.range(0.005, 0.014);
    let nseg = 28;
    c.a.tube_wall(
        Vec3::ZERO,
        Vec3::new(0.0, h, 0.0),
        r - wall,
        r,
        taper,
        nseg,
        M_MAIN,
    );
    // bottom: raised by 1 mm so it never shares the wall's bottom plane
    c.a.cylinder(
        Vec3::new(0.0, 0.001, 0.0),
        Vec3::new(0.0, bt, 0.0),
        r - wall * 0.5,
        nseg,
        M_MAIN,
    );
    let r_at = |y: f32| r * (1.0 + (taper - 1.0) * y / h);
    let wall_at = |y: f32| wall * (1.0 + (taper - 1.0) * y / h);
    match c.r.weighted(&[0.74, 0.18, 0.08]) {
        0 => {
            c.tag("handle:ring");
            let hr = h * c.r.range(0.22, 0.38);
            let alpha = c.r.range(0.45, 1.05);
            let yh = h * c.r.range(0.45, 0.58);
            let xend = r_at(yh) - wall_at(yh) * 0.5;
            let xc = xend + hr * alpha.cos();
            let rr = c.r.range(0.0035, 0.007);
            let ra = c.r.range(0.004, 0.011);
            c.a.torus_arc(
                Vec3::new(xc, yh, 0.0),
                Vec3::X,
                Vec3::Y,
                hr,
                rr,
                ra,
                -(PI - alpha),
                PI - alpha,
                16,
                8,
                M_ACCENT,
            );
        }
        1 => {
            c.tag("handle:square");
            let t = c.r.range(0.006, 0.01);
            let out = c.r.range(0.02, 0.035);
            let y0 = h * c.r.range(0.15, 0.3);
            let y1 = h * c.r.range(0.7, 0.88);
            let w = c.r.range(0.008, 0.016);
            let x0 = r.min(r_at(h)) - wall * 0.5;
            let x1 = r.max(r_at(h)) + out;
            c.a.aabox(
                Vec3::new(x0, y0, -w * 0.5),
                Vec3::new(x1, y0 + t, w * 0.5),
                M_ACCENT,
            );
            c.a.aabox(
                Vec3::new(x0, y1 - t, -w * 0.5),
                Vec3::new(x1, y1, w * 0.5),
                M_ACCENT,
            );
            c.a.aabox(
                Vec3::new(x1 - t, y0 + t * 0.5, -w * 0.45),
                Vec3::new(x1, y1 - t * 0.5, w * 0.45),
                M_ACCENT,
            );
        }
        _ => c.tag("handle:none"),
    }
}

/// A lamp shade: solid frustum, or hollow (open) frustum wall held by `spokes` rods from a
/// hub on the stem.
fn shade(c: &mut Ctx, y0: f32, hgt: f32, rb: f32, rt: f32, stem_top: Vec3) {
    if c.r.chance(0.5) {
        c.tag("shade:solid");
        c.a.frustum(
            Vec3::new(stem_top.x, y0, stem_top.z),
            Vec3::new(stem_top.x, y0 + hgt, stem_top.z),
            rb,
            rt,
            28,
            M_MAIN,
        );
    } else {
        let wall = c.r.range(0.003, 0.006);
        let k = c.r.int(2, 4) as usize;
        c.tag(format!("shade:open({k} spokes)"));
        let base = Vec3::new(stem_top.x, y0, stem_top.z);
        c.a.tube_wall(
            base,
            base + Vec3::new(0.0, hgt, 0.0),
            rb - wall,
            rb,
            rt / rb,
            36,
            M_MAIN,
        );
        let ys = (y0 + hgt * c.r.range(0.5, 0.95))
            .min(stem_top.y - 0.005)
            .max(y0 + hgt * 0.05);
        let rs = rb + (rt - rb) * (ys - y0) / hgt - wall * 0.7;
        let hub = Vec3::new(stem_top.x, ys, stem_top.z);
        c.a.cylinder(
            hub - Vec3::Y * 0.01,
            hub + Vec3::Y * 0.01,
            0.008,
            10,
            M_FRAME,
        );
        let phase = c.r.range(0.0, 1.0);
        for i in 0..k {
            let a = TAU * (i as f32 + phase) / k as f32;
            let d = Vec3::new(a.cos(), 0.0, a.sin());
            c.a.cylinder(hub, hub + d * rs, 0.0025, 6, M_FRAME);
        }
    }
}

fn base(c: &mut Ctx, rmax: f32) -> f32 {
    match c.r.weighted(&[0.55, 0.25, 0.2]) {
        0 => {
            c.tag("base:disc");
            let t = c.r.range(0.012, 0.03);
            c.a.frustum(
                Vec3::ZERO,
                Vec3::new(0.0, t, 0.0),
                rmax,
                rmax * c.r.range(0.75, 1.0),
                32,
                M_FRAME,
            );
            t
        }
        1 => {
            c.tag("base:square");
            let t = c.r.range(0.015, 0.03);
            let s = rmax * 1.6;
            c.a.aabox(
                Vec3::new(-s * 0.5, 0.0, -s * 0.5),
                Vec3::new(s * 0.5, t, s * 0.5),
                M_FRAME,
            );
            t
        }
        _ => {
            c.tag("base:vase");
            let h1 = c.r.range(0.04, 0.1);
            let h2 = c.r.range(0.03, 0.08);
            let rmid = rmax * c.r.range(0.8, 1.2);
            c.a.frustum(
                Vec3::ZERO,
                Vec3::new(0.0, h1, 0.0),
                rmax * 0.7,
                rmid,
                24,
                M_ACCENT,
            );
            c.a.frustum(
                Vec3::new(0.0, h1, 0.0),
                Vec3::new(0.0, h1 + h2, 0.0),
                rmid,
                rmax * 0.25,
                24,
                M_ACCENT,
            );
            h1 + h2
        }
    }
}

pub(crate) fn lamp(c: &mut Ctx) {
    let kind = c.r.weighted(&[0.42, 0.2, 0.28, 0.1]);
    match kind {
        0 | 1 => {
            let floor = kind == 1;
            c.tag(if floor { "type:floor" } else { "type:table" });
            let rbase = if floor {
                c.r.range(0.12, 0.2)
            } else {
                c.r.range(0.06, 0.12)
            };
            let bh = base(c, rbase);
            let stem_h = if floor {
                c.r.range(1.1, 1.6)
            } else {
                c.r.range(0.15, 0.4)
            };
            let sr = c.r.range(0.006, 0.015) * if floor { 1.3 } else { 1.0 };
            let top = Vec3::new(0.0, bh + stem_h, 0.0);
            c.a.cylinder(Vec3::new(0.0, bh * 0.5, 0.0), top, sr, 12, M_FRAME);
            let shade_h = if floor {
                c.r.range(0.18, 0.35)
            } else {
                c.r.range(0.12, 0.28)
            };
            let rb = shade_h * c.r.range(0.6, 1.2);
            let rt = rb * c.r.range(0.45, 1.0);
            let y0 = top.y - shade_h * c.r.range(0.3, 0.6);
            shade(c, y0, shade_h, rb, rt, top);
            if floor && c.r.chance(0.3) {
                c.tag("stem-collar");
                let y = bh + stem_h * c.r.range(0.3, 0.6);
                c.a.cylinder(
                    Vec3::new(0.0, y - 0.02, 0.0),
                    Vec3::new(0.0, y + 0.02, 0.0),
                    sr * 1.8,
                    12,
                    M_ACCENT,
                );
            }
        }
        2 => {
            c.tag("type:desk-arm");
            let rbase = c.r.range(0.06, 0.1);
            let bh = base(c, rbase);
            let p0 = Vec3::new(0.0, bh * 0.5, 0.0);
            let l1 = c.r.range(0.2, 0.38);
            let l2 = c.r.range(0.18, 0.35);
            let a1 = c.r.range(55.0f32, 85.0).to_radians(); // from horizontal, leaning back (+Z)
            let a2 = c.r.range(-30.0f32, 20.0).to_radians(); // second segment, forward (-Z)
            let p1 = p0 + Vec3::new(0.0, a1.sin(), a1.cos()) * l1;
            let p2 = p1 + Vec3::new(0.0, a2.sin(), -a2.cos()) * l2;
            let rr = c.r.range(0.005, 0.009);
            let twin = c.r.chance(0.55);
            for (a, b) in [(p0, p1), (p1, p2)] {
                if twin {
                    let off = Vec3::new(c.r.range(0.012, 0.025), 0.0, 0.0);
                    c.a.cylinder(a + off, b + off, rr * 0.8, 10, M_FRAME);
                    c.a.cylinder(a - off, b - off, rr * 0.8, 10, M_FRAME);
                } else {
                    c.a.cylinder(a, b, rr, 10, M_FRAME);
                }
            }
            if twin {
                c.tag("arm:parallel-rods");
            }
            let jw = if twin { 0.035 } else { 0.02 };
            for p in [p0, p1, p2] {
                c.a.cylinder(p - Vec3::X * jw, p + Vec3::X * jw, rr * 1.8, 12, M_ACCENT);
            }
            // head: a cone shade pointing down and forward
            let hl = c.r.range(0.08, 0.16);
            let tilt = c.r.range(20.0f32, 70.0).to_radians();
            let dir = Vec3::new(0.0, -tilt.sin(), -tilt.cos());
            let hr0 = c.r.range(0.015, 0.03);
            let hr1 = hl * c.r.range(0.4, 0.8);
            let start = p2 - dir * (rr * 1.5);
            if c.r.chance(0.5) {
                c.tag("head:cone");
                c.a.frustum(start, start + dir * hl, hr0, hr1, 24, M_MAIN);
            } else {
                c.tag("head:open-cone");
                let wall = 0.004;
                c.a.frustum(
                    start,
                    start + dir * (hl * 0.25),
                    hr0,
                    hr0 + (hr1 - hr0) * 0.25 + wall,
                    24,
                    M_MAIN,
                );
                let s0 = start + dir * (hl * 0.2);
                let rin = hr0 + (hr1 - hr0) * 0.2;
                c.a.tube_wall(s0, start + dir * hl, rin - wall, rin, hr1 / rin, 24, M_MAIN);
            }
        }
        _ => {
            c.tag("type:tripod");
            let hgt = c.r.range(0.9, 1.5);
            let spread = c.r.range(0.2, 0.35);
            let hub = Vec3::new(0.0, hgt, 0.0);
            let lr = c.r.range(0.008, 0.015);
            let phase = c.r.range(0.0, 1.0);
            for i in 0..3 {
                let a = TAU * (i as f32 + phase) / 3.0;
                c.a.cylinder(
                    hub,
                    Vec3::new(a.cos() * spread, 0.0, a.sin() * spread),
                    lr,
                    10,
                    M_FRAME,
                );
            }
            c.a.cylinder(
                hub - Vec3::Y * 0.03,
                hub + Vec3::Y * 0.05,
                lr * 2.5,
                12,
                M_ACCENT,
            );
            let shade_h = c.r.range(0.2, 0.35);
            let rb = shade_h * c.r.range(0.6, 1.1);
            let rt = rb * c.r.range(0.6, 1.0);
            shade(c, hgt - 0.02, shade_h, rb, rt, hub + Vec3::Y * 0.05);
        }
    }
}
