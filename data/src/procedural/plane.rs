//! Aeroplanes: nose towards -Z, wings along X, +Y up.

use super::{Ctx, M_ACCENT, M_FRAME, M_MAIN};
use glam::Vec3;

/// Convex airfoil-like hexagon/heptagon: chord `c` along the second coordinate from 0
/// (leading edge) to c, thickness `t` along the first.
fn airfoil(c: f32, t: f32) -> Vec<[f32; 2]> {
    vec![
        [0.0, 0.0],
        [0.5 * t, 0.12 * c],
        [0.45 * t, 0.45 * c],
        [0.08 * t, c],
        [-0.08 * t, c],
        [-0.3 * t, 0.45 * c],
        [-0.35 * t, 0.12 * c],
    ]
}

fn ellipse(rx: f32, ry: f32, n: usize) -> Vec<[f32; 2]> {
    (0..n)
        .map(|k| {
            let a = std::f32::consts::TAU * (k as f32 + 0.5) / n as f32;
            [rx * a.cos(), ry * a.sin()]
        })
        .collect()
}

/// A pair of mirrored wings (or stabilizers): root leading edge at (0, y, z), span `half`
/// per side, root chord `c`, thickness `t`, taper `s`, sweep `dz` and dihedral `dy` at the tip.
#[allow(clippy::too_many_arguments)]
fn wing_pair(
    cx: &mut Ctx,
    y: f32,
    z: f32,
    half: f32,
    c: f32,
    t: f32,
    s: f32,
    dz: f32,
    dy: f32,
    mat: u16,
) {
    let foil = airfoil(c, t);
    // right wing: u = Y, v = Z -> extrude along +X
    cx.a.loft(
        Vec3::new(0.0, y, z),
        Vec3::Y,
        Vec3::Z,
        &foil,
        half,
        s,
        Vec3::new(0.0, dy, dz),
        mat,
    );
    // left wing: u = Z, v = Y -> extrude along -X
    let swapped: Vec<[f32; 2]> = foil.iter().map(|p| [p[1], p[0]]).collect();
    cx.a.loft(
        Vec3::new(0.0, y, z),
        Vec3::Z,
        Vec3::Y,
        &swapped,
        half,
        s,
        Vec3::new(0.0, dy, dz),
        mat,
    );
}

pub(crate) fn plane(c: &mut Ctx) {
    let kind = c.r.weighted(&[0.45, 0.2, 0.25, 0.1]); // airliner, fighter, prop, glider
    c.tag(["type:airliner", "type:fighter", "type:prop", "type:glider"][kind]);
    let l = 1.0f32;
    let z0 = -0.5 * l;
    let r = l * match kind {
        0 => c.r.range(0.04, 0.065),
        1 => c.r.range(0.035, 0.06),
        2 => c.r.range(0.035, 0.055),
        _ => c.r.range(0.025, 0.04),
    };
    let rx = r;
    let ry = r * c.r.range(0.95, 1.25);
    let n = 16;
    let poly = ellipse(rx, ry, n);

    // ---- fuselage: nose cap, nose, body, tail cone (homothetic lofts along +Z) ----
    let nose_len = l * c.r.range(0.08, if kind == 1 { 0.25 } else { 0.14 });
    let tail_len = l * c.r.range(0.2, 0.32);
    let tip = c.r.range(0.08, 0.2);
    let droop = if kind == 0 {
        -ry * c.r.range(0.0, 0.25)
    } else {
        0.0
    };
    let mid_s = c.r.range(0.6, 0.8);
    let small: Vec<[f32; 2]> = poly.iter().map(|p| [p[0] * tip, p[1] * tip]).collect();
    let n1 = nose_len * 0.45;
    c.a.loft(
        Vec3::new(0.0, droop, z0),
        Vec3::X,
        Vec3::Y,
        &small,
        n1,
        mid_s / tip,
        Vec3::new(0.0, -droop * 0.5, 0.0),
        M_MAIN,
    );
    let mid: Vec<[f32; 2]> = poly.iter().map(|p| [p[0] * mid_s, p[1] * mid_s]).collect();
    c.a.loft(
        Vec3::new(0.0, droop * 0.5, z0 + n1),
        Vec3::X,
        Vec3::Y,
        &mid,
        nose_len - n1,
        1.0 / mid_s,
        Vec3::new(0.0, -droop * 0.5, 0.0),
        M_MAIN,
    );
    let zb = z0 + nose_len;
    let body_len = l - nose_len - tail_len;
    c.a.loft(
        Vec3::new(0.0, 0.0, zb),
        Vec3::X,
        Vec3::Y,
        &poly,
        body_len,
        1.0,
        Vec3::ZERO,
        M_MAIN,
    );
    let zt = zb + body_len;
    let tail_s = c.r.range(0.18, 0.4);
    let rise = ry * c.r.range(0.2, 0.7);
    c.a.loft(
        Vec3::new(0.0, 0.0, zt),
        Vec3::X,
        Vec3::Y,
        &poly,
        tail_len,
        tail_s,
        Vec3::new(0.0, rise, 0.0),
        M_MAIN,
    );
    // centre height and vertical radius of the tail cone at z
    let tail_cy = move |z: f32| rise * ((z - zt) / tail_len).clamp(0.0, 1.0);
    let tail_r = move |z: f32| ry * (1.0 + (tail_s - 1.0) * ((z - zt) / tail_len).clamp(0.0, 1.0));

    // ---- wings ----
    let (half, cr, taper, sweep) = match kind {
        0 => (
            l * c.r.range(0.38, 0.55),
            l * c.r.range(0.14, 0.24),
            c.r.range(0.22, 0.45),
            c.r.range(0.35, 0.9),
        ),
        1 => (
            l * c.r.range(0.22, 0.35),
            l * c.r.range(0.25, 0.4),
            c.r.range(0.1, 0.35),
            c.r.range(0.8, 1.4),
        ),
        2 => (
            l * c.r.range(0.4, 0.6),
            l * c.r.range(0.12, 0.2),
            c.r.range(0.45, 0.9),
            c.r.range(-0.05, 0.2),
        ),
        _ => (
            l * c.r.range(0.6, 0.85),
            l * c.r.range(0.08, 0.13),
            c.r.range(0.3, 0.6),
            c.r.range(0.0, 0.15),
        ),
    };
    let wt = cr * c.r.range(0.08, 0.14);
    let wing_y = match c.r.weighted(&[0.45, 0.25, 0.3]) {
        0 => {
            c.tag("wing:low");
            -ry * 0.55
        }
        1 => {
            c.tag("wing:mid");
            0.0
        }
        _ => {
            c.tag("wing:high");
            ry * 0.6
        }
    };
    let wz = zb + (body_len - cr) * c.r.range(0.25, 0.6);
    let dz = half * sweep;
    let dy = half * c.r.range(-0.03, 0.1);
    wing_pair(c, wing_y, wz, half, cr, wt, taper, dz, dy, M_MAIN);

    // ---- tail ----
    let hs_half = half * c.r.range(0.28, 0.45);
    let hs_c = cr * c.r.range(0.35, 0.6);
    let fin_c = cr * c.r.range(0.45, 0.9);
    let fin_h = l * c.r.range(0.09, 0.2);
    let fin_t = fin_c * 0.1;
    let t_tail = kind != 1 && c.r.chance(0.15);
    let twin = kind == 1 && c.r.chance(0.6);
    let z_fin = 0.5 * l - fin_c - 0.005;
    let fin_sweep = fin_h * c.r.range(0.3, 1.1);
    let fin_taper = c.r.range(0.3, 0.75);
    let fin_foil = airfoil(fin_c, fin_t);
    // vertical fin(s): u = Z, v = X -> extrude along +Y; poly coords [z, x]
    let fin_poly: Vec<[f32; 2]> = fin_foil.iter().map(|p| [p[1], p[0]]).collect();
    let zfm = z_fin + fin_c * 0.5;
    let fin_root_y = tail_cy(zfm) + tail_r(zfm) * 0.2;
    let tail_ry = tail_r(zfm);
    if twin {
        c.tag("tail:twin-fin");
        let xo = rx * c.r.range(0.5, 1.1);
        for s in [-1.0f32, 1.0] {
            c.a.loft(
                Vec3::new(s * xo, fin_root_y - tail_ry * 0.4, z_fin),
                Vec3::Z,
                Vec3::X,
                &fin_poly,
                fin_h,
                fin_taper,
                Vec3::new(s * fin_h * 0.15, 0.0, fin_sweep),
                M_MAIN,
            );
        }
    } else {
        c.a.loft(
            Vec3::new(0.0, fin_root_y, z_fin),
            Vec3::Z,
            Vec3::X,
            &fin_poly,
            fin_h,
            fin_taper,
            Vec3::new(0.0, 0.0, fin_sweep),
            M_MAIN,
        );
    }
    if t_tail {
        c.tag("tail:T");
        let yt = fin_root_y + fin_h - fin_c * fin_taper * 0.02;
        let zt2 = z_fin + fin_sweep + fin_c * fin_taper * 0.1;
        let ts = c.r.range(0.4, 0.8);
        wing_pair(
            c,
            yt - fin_t * 0.2,
            zt2,
            hs_half,
            hs_c.min(fin_c * fin_taper * 0.9),
            hs_c * 0.08,
            ts,
            hs_half * 0.3,
            0.0,
            M_MAIN,
        );
    } else {
        let zs = 0.5 * l - hs_c - 0.01;
        let ys = tail_cy(zs + hs_c * 0.5);
        let (ts, tdy) = (c.r.range(0.35, 0.8), c.r.range(0.0, 0.1));
        wing_pair(
            c,
            ys,
            zs,
            hs_half,
            hs_c,
            hs_c * 0.09,
            ts,
            hs_half * sweep.max(0.1) * 0.8,
            hs_half * tdy,
            M_MAIN,
        );
    }

    // ---- engines / propeller ----
    let wing_le = |x: f32| wz + dz * (x / half);
    let chord = |x: f32| cr * (1.0 + (taper - 1.0) * (x / half));
    let wing_yat = |x: f32| wing_y + dy * (x / half);
    match kind {
        0 => {
            let count = if c.r.chance(0.75) { 2 } else { 4 };
            let rear = count == 2 && c.r.chance(0.15);
            let re = r * c.r.range(0.35, 0.6);
            let le = l * c.r.range(0.1, 0.17);
            if rear {
                c.tag("engines:rear(2)");
                let ze = zt + tail_len * 0.1;
                let xo = rx + re + r * 0.3;
                for s in [-1.0f32, 1.0] {
                    let cen = Vec3::new(s * xo, tail_cy(ze) + ry * 0.3, ze);
                    c.a.frustum(
                        cen - Vec3::Z * le * 0.5,
                        cen + Vec3::Z * le * 0.5,
                        re,
                        re * 0.8,
                        14,
                        M_ACCENT,
                    );
                    c.a.beam(Vec3::new(0.0, cen.y, ze), cen, re * 0.6, le * 0.4, M_FRAME);
                }
            } else {
                c.tag(format!("engines:wing({count})"));
                let mut xs = vec![half * c.r.range(0.25, 0.4)];
                if count == 4 {
                    xs.push(half * c.r.range(0.55, 0.72));
                }
                for x in xs {
                    for s in [-1.0f32, 1.0] {
                        let yw = wing_yat(x);
                        let cy = yw - wt * 0.3 - re - r * 0.15;
                        let zf = wing_le(x) - le * 0.55;
                        let a = Vec3::new(s * x, cy, zf);
                        let b = Vec3::new(s * x, cy, zf + le);
                        c.a.frustum(a, b, re, re * 0.75, 14, M_ACCENT);
                        // pylon from inside the nacelle to inside the wing
                        let pz0 = zf + le * 0.35;
                        let pz1 = wing_le(x) + chord(x) * 0.5;
                        c.a.aabox(
                            Vec3::new(s * x - re * 0.2, cy + re * 0.5, pz0),
                            Vec3::new(s * x + re * 0.2, yw, pz1.max(pz0 + 0.01)),
                            M_FRAME,
                        );
                    }
                }
            }
        }
        2 => {
            let blades = c.r.int(2, 4) as usize;
            c.tag(format!("propeller({blades})"));
            let tip_z = z0;
            let sp_len = l * c.r.range(0.03, 0.05);
            let sp_r = rx * tip * 1.4 + 0.004;
            c.a.frustum(
                Vec3::new(0.0, droop, tip_z + 0.01),
                Vec3::new(0.0, droop, tip_z - sp_len),
                sp_r,
                sp_r * 0.2,
                12,
                M_ACCENT,
            );
            let blen = l * c.r.range(0.1, 0.16);
            let phase = c.r.range(0.0, 1.0);
            for k in 0..blades {
                let a = std::f32::consts::TAU * (k as f32 + phase) / blades as f32;
                let d = Vec3::new(a.cos(), a.sin(), 0.0);
                let cen = Vec3::new(0.0, droop, tip_z - sp_len * 0.4);
                c.a.beam(cen, cen + d * blen, 0.008, blen * 0.18, M_FRAME);
            }
            if c.r.chance(0.4) {
                c.tag("engines:wing-props(2)");
                let x = half * c.r.range(0.25, 0.4);
                for s in [-1.0f32, 1.0] {
                    let yw = wing_yat(x);
                    let le = l * 0.12;
                    let a = Vec3::new(s * x, yw, wing_le(x) - le * 0.4);
                    c.a.frustum(a, a + Vec3::Z * le, r * 0.45, r * 0.35, 12, M_ACCENT);
                }
            }
        }
        _ => {}
    }
}
