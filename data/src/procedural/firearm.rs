//! Firearms (rifles, shotguns, SMGs, pistols): muzzle towards -Z, +Y up, the gun lies in the
//! YZ plane.

use super::{Ctx, M_ACCENT, M_FRAME, M_MAIN};
use glam::{Mat3, Vec3};
use std::f32::consts::PI;

/// A box tilted about X by `deg` (positive tilts the bottom towards +Z), hanging from `top`
/// (centre of its top face) downwards by `len`.
fn hanging_box(c: &mut Ctx, top: Vec3, w: f32, d: f32, len: f32, deg: f32, mat: u16) {
    let t = deg.to_radians();
    let down = Vec3::new(0.0, -t.cos(), t.sin());
    let fwd = Vec3::new(0.0, t.sin(), t.cos());
    let centre = top + down * (len * 0.5);
    c.a.obox(
        centre,
        Vec3::new(w * 0.5, len * 0.5, d * 0.5),
        Mat3::from_cols(Vec3::X, -down, fwd),
        mat,
    );
}

/// Side-profile polygon (z, y) extruded symmetrically along X with width `w`.
fn profile(c: &mut Ctx, pts: &[[f32; 2]], w: f32, mat: u16) {
    // u = Z, v = Y -> normal -X; start at +w/2 and extrude by w.
    c.a.loft(
        Vec3::new(w * 0.5, 0.0, 0.0),
        Vec3::Z,
        Vec3::Y,
        pts,
        w,
        1.0,
        Vec3::ZERO,
        mat,
    );
}

/// Trigger guard below y = 0 around z = zc: a torus half-ring (or a rectangular loop).
fn trigger_guard(c: &mut Ctx, zc: f32, rw: f32) {
    let rr = c.r.range(0.02, 0.032);
    let tube = c.r.range(0.0035, 0.006);
    if c.r.chance(0.75) {
        c.tag("trigger-guard:ring");
        c.a.torus_arc(
            Vec3::new(0.0, 0.004, zc),
            Vec3::Z,
            -Vec3::Y,
            rr,
            tube,
            tube * 1.2,
            -0.35,
            PI + 0.35,
            10,
            8,
            M_FRAME,
        );
    } else {
        c.tag("trigger-guard:box");
        let h = rr * 1.3;
        let t = tube * 2.0;
        c.a.aabox(
            Vec3::new(-t * 0.6, -h, zc - rr),
            Vec3::new(t * 0.6, -h + t, zc + rr),
            M_FRAME,
        );
        c.a.aabox(
            Vec3::new(-t * 0.5, -h + t * 0.5, zc - rr),
            Vec3::new(t * 0.5, 0.01, zc - rr + t),
            M_FRAME,
        );
        c.a.aabox(
            Vec3::new(-t * 0.5, -h + t * 0.5, zc + rr - t),
            Vec3::new(t * 0.5, 0.01, zc + rr),
            M_FRAME,
        );
    }
    // trigger blade
    c.a.beam(
        Vec3::new(0.0, 0.005, zc - 0.002),
        Vec3::new(0.0, -rr * 0.7, zc - 0.008),
        rw * 0.15,
        0.005,
        M_ACCENT,
    );
}

pub(crate) fn firearm(c: &mut Ctx) {
    let kind = c.r.weighted(&[0.55, 0.15, 0.18, 0.12]); // rifle, shotgun, smg, pistol
    c.tag(["type:rifle", "type:shotgun", "type:smg", "type:pistol"][kind]);
    if kind == 3 {
        pistol(c);
        return;
    }
    let rw = c.r.range(0.025, 0.045);
    let rh = c.r.range(0.05, 0.09);
    let rl = if kind == 2 {
        c.r.range(0.18, 0.28)
    } else {
        c.r.range(0.2, 0.35)
    };
    let zr0 = -rl * 0.5;
    let zr1 = rl * 0.5;
    // receiver
    if c.r.chance(0.3) {
        // slightly tapered receiver (loft of a rectangle, narrower at the front)
        let pts = [[zr0, 0.0], [zr1, 0.0], [zr1, rh], [zr0 + 0.02, rh]];
        profile(c, &pts, rw, M_MAIN);
    } else {
        c.a.aabox(
            Vec3::new(-rw * 0.5, 0.0, zr0),
            Vec3::new(rw * 0.5, rh, zr1),
            M_MAIN,
        );
    }
    // barrel
    let rb = c.r.range(0.007, 0.014) * if kind == 1 { 1.3 } else { 1.0 };
    let lb = match kind {
        0 => c.r.range(0.3, 0.55),
        1 => c.r.range(0.4, 0.6),
        _ => c.r.range(0.1, 0.22),
    };
    let yb = rh * c.r.range(0.55, 0.75);
    let zm = zr0 - lb;
    c.a.cylinder(
        Vec3::new(0.0, yb, zr0 + 0.02),
        Vec3::new(0.0, yb, zm),
        rb,
        12,
        M_FRAME,
    );
    if c.r.chance(0.4) {
        c.tag("muzzle-brake");
        c.a.cylinder(
            Vec3::new(0.0, yb, zm + 0.01),
            Vec3::new(0.0, yb, zm - c.r.range(0.02, 0.05)),
            rb * c.r.range(1.3, 1.8),
            12,
            M_FRAME,
        );
    }
    // handguard / forend
    if kind == 1 {
        c.tag("tube-magazine+pump");
        let ym = yb - rb - c.r.range(0.01, 0.015);
        let rm = rb * 0.8;
        c.a.cylinder(
            Vec3::new(0.0, ym, zr0 + 0.02),
            Vec3::new(0.0, ym, zm + lb * 0.15),
            rm,
            12,
            M_FRAME,
        );
        let pl = c.r.range(0.1, 0.18);
        let pz = zr0 - c.r.range(0.03, 0.12);
        c.a.cylinder(
            Vec3::new(0.0, ym, pz),
            Vec3::new(0.0, ym, pz - pl),
            rm * c.r.range(1.8, 2.4),
            14,
            M_MAIN,
        );
    } else if c.r.chance(0.75) {
        let hl = (lb * c.r.range(0.35, 0.7)).min(0.3);
        if c.r.chance(0.5) {
            c.tag("handguard:round");
            c.a.cylinder(
                Vec3::new(0.0, yb, zr0 + 0.01),
                Vec3::new(0.0, yb, zr0 - hl),
                rb + c.r.range(0.008, 0.018),
                14,
                M_MAIN,
            );
        } else {
            c.tag("handguard:box");
            let hw = rw * c.r.range(0.75, 0.95);
            let hy0 = yb - rb - c.r.range(0.01, 0.03);
            c.a.aabox(
                Vec3::new(-hw * 0.5, hy0, zr0 - hl),
                Vec3::new(hw * 0.5, yb + rb + 0.004, zr0 + 0.01),
                M_MAIN,
            );
        }
        if kind == 0 && c.r.chance(0.12) {
            c.tag("bipod");
            let z = zr0 - hl * 0.8;
            let len = c.r.range(0.12, 0.2);
            for s in [-1.0f32, 1.0] {
                c.a.cylinder(
                    Vec3::new(0.0, yb, z),
                    Vec3::new(s * len * 0.35, yb - len, z - len * 0.3),
                    0.004,
                    8,
                    M_FRAME,
                );
            }
        }
    }
    if c.r.chance(0.5) {
        c.tag("front-sight");
        let z = zm + c.r.range(0.02, 0.06);
        c.a.aabox(
            Vec3::new(-0.003, yb, z - 0.006),
            Vec3::new(0.003, yb + rb + c.r.range(0.01, 0.025), z + 0.006),
            M_FRAME,
        );
    }

    // stock
    let ls = if kind == 2 {
        c.r.range(0.15, 0.25)
    } else {
        c.r.range(0.22, 0.34)
    };
    let drop = c.r.range(0.0, 0.04);
    let butt_low = -c.r.range(0.06, 0.12);
    let sw = rw * c.r.range(0.8, 1.05);
    let stock_kind = if kind == 2 {
        c.r.weighted(&[0.3, 0.5, 0.2])
    } else {
        c.r.weighted(&[0.72, 0.2, 0.08])
    };
    match stock_kind {
        0 => {
            c.tag("stock:solid");
            let pts = [
                [zr1 - 0.03, rh * 0.85],
                [zr1 + ls, rh * 0.75 - drop],
                [zr1 + ls, butt_low],
                [zr1 - 0.03, rh * 0.05],
            ];
            profile(c, &pts, sw, M_ACCENT);
        }
        1 => {
            c.tag("stock:skeleton");
            let t = c.r.range(0.012, 0.02);
            let top0 = Vec3::new(0.0, rh * 0.7, zr1 - 0.02);
            let top1 = Vec3::new(0.0, rh * 0.7 - drop, zr1 + ls);
            let bot0 = Vec3::new(0.0, rh * 0.15, zr1 - 0.02);
            let bot1 = Vec3::new(0.0, butt_low * 0.8, zr1 + ls);
            c.a.beam(
                top0,
                top1 + Vec3::new(0.0, 0.0, 0.005),
                t,
                sw * 0.6,
                M_FRAME,
            );
            c.a.beam(
                bot0,
                bot1 + Vec3::new(0.0, 0.0, 0.005),
                t,
                sw * 0.6,
                M_FRAME,
            );
            let bp = 0.02;
            c.a.aabox(
                Vec3::new(-sw * 0.5, butt_low * 0.8 - t, zr1 + ls - bp * 0.5),
                Vec3::new(sw * 0.5, rh * 0.7 - drop + t, zr1 + ls + bp * 0.5),
                M_ACCENT,
            );
        }
        _ => c.tag("stock:none"),
    }

    // grip
    let zg = zr1 - c.r.range(0.03, 0.07);
    let has_grip = kind == 2 || stock_kind != 0 || c.r.chance(0.6);
    if has_grip {
        c.tag("pistol-grip");
        let gl = c.r.range(0.08, 0.12);
        let (gd, ga) = (c.r.range(0.025, 0.035), c.r.range(12.0, 25.0));
        hanging_box(
            c,
            Vec3::new(0.0, 0.012, zg),
            rw * 0.85,
            gd,
            gl,
            ga,
            M_ACCENT,
        );
    }
    // trigger guard in front of the grip
    if c.r.chance(0.88) {
        let zt = zg - c.r.range(0.04, 0.055);
        trigger_guard(c, zt, rw);
    }
    // magazine
    if kind != 1 && c.r.chance(0.75) {
        let zmag = zg - c.r.range(0.09, 0.13);
        let ml = c.r.range(0.07, 0.16);
        let md = c.r.range(0.025, 0.04);
        let mw = rw * 0.7;
        if c.r.chance(0.3) {
            c.tag("magazine:curved");
            hanging_box(
                c,
                Vec3::new(0.0, 0.01, zmag),
                mw,
                md,
                ml * 0.55,
                -8.0,
                M_FRAME,
            );
            let t = (-8.0f32).to_radians();
            let joint = Vec3::new(0.0, 0.01, zmag) + Vec3::new(0.0, -t.cos(), t.sin()) * (ml * 0.5);
            hanging_box(c, joint, mw * 0.98, md * 0.98, ml * 0.55, -25.0, M_FRAME);
        } else {
            c.tag("magazine:straight");
            let ma = c.r.range(-8.0, 6.0);
            hanging_box(c, Vec3::new(0.0, 0.01, zmag), mw, md, ml, ma, M_FRAME);
        }
    }
    // optics / carry handle
    match c.r.weighted(&[0.55, 0.33, 0.12]) {
        1 => {
            c.tag("scope");
            let sr = c.r.range(0.012, 0.022);
            let sl = c.r.range(0.16, 0.3).min(rl + 0.15);
            let gap = c.r.range(0.015, 0.035);
            let ys = rh + gap + sr;
            let zc = c.r.range(-0.03, 0.03);
            c.a.cylinder(
                Vec3::new(0.0, ys, zc - sl * 0.5),
                Vec3::new(0.0, ys, zc + sl * 0.5),
                sr,
                14,
                M_FRAME,
            );
            c.a.frustum(
                Vec3::new(0.0, ys, zc - sl * 0.45),
                Vec3::new(0.0, ys, zc - sl * 0.5 - 0.04),
                sr,
                sr * c.r.range(1.2, 1.6),
                14,
                M_FRAME,
            );
            c.a.frustum(
                Vec3::new(0.0, ys, zc + sl * 0.45),
                Vec3::new(0.0, ys, zc + sl * 0.5 + 0.03),
                sr,
                sr * 1.2,
                14,
                M_FRAME,
            );
            let mw = c.r.range(0.008, 0.015);
            let sep = (sl * c.r.range(0.3, 0.45))
                .min(rl * 0.5 - zc.abs() - mw)
                .max(0.02);
            for dz in [-sep, sep] {
                c.a.aabox(
                    Vec3::new(-sr * 0.6, rh - 0.01, zc + dz - mw * 0.5),
                    Vec3::new(sr * 0.6, ys, zc + dz + mw * 0.5),
                    M_FRAME,
                );
            }
        }
        2 => {
            c.tag("carry-handle");
            let hh = c.r.range(0.03, 0.05);
            let ht = c.r.range(0.008, 0.014);
            let hl = rl * c.r.range(0.45, 0.7);
            c.a.aabox(
                Vec3::new(-rw * 0.3, rh + hh, -hl * 0.5),
                Vec3::new(rw * 0.3, rh + hh + ht, hl * 0.5),
                M_MAIN,
            );
            for dz in [-hl * 0.5 + ht * 0.5, hl * 0.5 - ht * 0.5] {
                c.a.aabox(
                    Vec3::new(-rw * 0.25, rh - 0.01, dz - ht * 0.5),
                    Vec3::new(rw * 0.25, rh + hh + ht * 0.5, dz + ht * 0.5),
                    M_MAIN,
                );
            }
        }
        _ => {
            if c.r.chance(0.5) {
                c.tag("rear-sight");
                c.a.aabox(
                    Vec3::new(-0.004, rh - 0.005, zr0 + 0.02),
                    Vec3::new(0.004, rh + 0.012, zr0 + 0.03),
                    M_FRAME,
                );
            }
        }
    }
}

fn pistol(c: &mut Ctx) {
    let sl = c.r.range(0.15, 0.22);
    let sw = c.r.range(0.022, 0.032);
    let sh = c.r.range(0.028, 0.04);
    let fh = c.r.range(0.015, 0.025);
    // frame (bottom) and slide (top)
    c.a.aabox(
        Vec3::new(-sw * 0.45, 0.0, -sl * 0.45),
        Vec3::new(sw * 0.45, fh + 0.004, sl * 0.45),
        M_FRAME,
    );
    c.a.aabox(
        Vec3::new(-sw * 0.5, fh, -sl * 0.5),
        Vec3::new(sw * 0.5, fh + sh, sl * 0.5),
        M_MAIN,
    );
    let rb = sh * 0.22;
    c.a.cylinder(
        Vec3::new(0.0, fh + sh * 0.55, -sl * 0.45),
        Vec3::new(0.0, fh + sh * 0.55, -sl * 0.5 - c.r.range(0.002, 0.02)),
        rb,
        12,
        M_FRAME,
    );
    let zg = sl * 0.5 - c.r.range(0.035, 0.05);
    let gl = c.r.range(0.09, 0.13);
    let (gd, ga) = (c.r.range(0.03, 0.045), c.r.range(12.0, 22.0));
    hanging_box(c, Vec3::new(0.0, 0.01, zg), sw * 0.95, gd, gl, ga, M_ACCENT);
    let zt = zg - c.r.range(0.045, 0.06);
    trigger_guard(c, zt, sw);
    if c.r.chance(0.3) {
        c.tag("revolver-cylinder");
        c.a.cylinder(
            Vec3::new(0.0, fh + sh * 0.3, zg - 0.07),
            Vec3::new(0.0, fh + sh * 0.3, zg - 0.02),
            sh * 0.7,
            12,
            M_FRAME,
        );
    }
}
