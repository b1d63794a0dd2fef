//! Procedural generators for the paper's five categories (plane, bench, chair, table,
//! firearm) plus mug and lamp.
//!
//! Every generator builds a union of convex parts ([`crate::parts`]) in metre-like units in
//! the dataset's convention (**+Y up, front towards -Z**: a chair's back and an aeroplane's
//! tail are at +Z, a rifle's muzzle at -Z, a mug's handle at +X) and is then normalized (bbox
//! centre at the origin, diagonal 1). Parts that join always overlap by a finite depth (legs
//! end inside seats, rails end inside posts) and never share a coplanar outer face, so the
//! outer-surface GT sampler sees proper intersections. Variety comes from continuous
//! dimensions plus discrete styles (leg/back/base types, stretchers, shelves, armrests,
//! handles, trigger guards, scopes, engines...), many of which create holes (genus > 0).

mod firearm;
mod furniture;
mod plane;
mod small;

use crate::parts::{Assembly, PartsShape};
use crate::render::Material;
use crate::rng::Rng;
use crate::{Error, Result};

/// The procedural categories, in dataset order.
pub const CATEGORIES: [&str; 7] = ["plane", "bench", "chair", "table", "firearm", "mug", "lamp"];

/// A generated object.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The normalized parts and materials.
    pub shape: PartsShape,
    /// Discrete style choices, e.g. `["legs:four", "stretchers:box", "back:slats(4)"]`.
    pub style: Vec<String>,
}

/// Generation context passed to the category generators.
pub(crate) struct Ctx<'a> {
    pub r: &'a mut Rng,
    pub a: Assembly,
    pub style: Vec<String>,
}

impl Ctx<'_> {
    pub(crate) fn tag(&mut self, s: impl Into<String>) {
        self.style.push(s.into());
    }
}

/// Generate one object of `category` from `seed`.
pub fn generate(category: &str, seed: u64) -> Result<Generated> {
    let mut r = Rng::derive(seed, category);
    let mats = materials_for(category, &mut r);
    let mut ctx = Ctx {
        r: &mut r,
        a: Assembly::new(),
        style: Vec::new(),
    };
    match category {
        "chair" => furniture::chair(&mut ctx),
        "table" => furniture::table(&mut ctx),
        "bench" => furniture::bench(&mut ctx),
        "plane" => plane::plane(&mut ctx),
        "firearm" => firearm::firearm(&mut ctx),
        "mug" => small::mug(&mut ctx),
        "lamp" => small::lamp(&mut ctx),
        _ => {
            return Err(Error::new(format!(
                "unknown procedural category {category:?}"
            )))
        }
    }
    if ctx.a.parts.is_empty() {
        return Err(Error::new("generator produced no parts"));
    }
    let style = std::mem::take(&mut ctx.style);
    let a = std::mem::take(&mut ctx.a);
    Ok(Generated {
        shape: PartsShape::new(a, mats),
        style,
    })
}

fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h = (h.rem_euclid(1.0)) * 6.0;
    let i = h.floor();
    let f = h - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match i as i32 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

/// A random material. Families roughly follow what R2N2 renders of ShapeNet show: many light
/// greys and whites, woods, dark/black, metals, and some saturated colours.
pub fn random_material(r: &mut Rng) -> Material {
    match r.weighted(&[0.30, 0.20, 0.14, 0.14, 0.22]) {
        0 => {
            // neutral grey / white
            let v = r.range(0.45, 0.95);
            let tint = r.range(-0.03, 0.03);
            Material {
                color: [v + tint, v, v - tint],
                specular: r.range(0.03, 0.2),
                shininess: r.range(10.0, 40.0),
            }
        }
        1 => {
            // wood
            Material {
                color: hsv(r.range(0.055, 0.10), r.range(0.35, 0.7), r.range(0.3, 0.8)),
                specular: r.range(0.02, 0.12),
                shininess: r.range(8.0, 24.0),
            }
        }
        2 => {
            let v = r.range(0.06, 0.25);
            Material {
                color: [v, v, v * r.range(0.95, 1.1)],
                specular: r.range(0.1, 0.35),
                shininess: r.range(16.0, 60.0),
            }
        }
        3 => {
            // metal
            let v = r.range(0.5, 0.8);
            Material {
                color: [v, v, v * 1.02],
                specular: r.range(0.35, 0.6),
                shininess: r.range(30.0, 90.0),
            }
        }
        _ => Material {
            color: hsv(r.f32(), r.range(0.3, 0.8), r.range(0.4, 0.9)),
            specular: r.range(0.05, 0.3),
            shininess: r.range(10.0, 50.0),
        },
    }
}

fn materials_for(category: &str, r: &mut Rng) -> Vec<Material> {
    let main = random_material(r);
    // Secondary material: same as main, a metal, or another random material.
    let second = match r.weighted(&[0.45, 0.25, 0.30]) {
        0 => main,
        1 => {
            let v = r.range(0.45, 0.8);
            Material {
                color: [v, v, v],
                specular: 0.45,
                shininess: 50.0,
            }
        }
        _ => random_material(r),
    };
    let third = if r.chance(0.5) {
        main
    } else {
        random_material(r)
    };
    let _ = category;
    vec![main, second, third]
}

/// Material slots used by the generators.
pub(crate) const M_MAIN: u16 = 0;
pub(crate) const M_FRAME: u16 = 1;
pub(crate) const M_ACCENT: u16 = 2;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_category_generates() {
        for c in CATEGORIES {
            for s in 0..6 {
                let g = generate(c, s).unwrap();
                assert!(!g.shape.parts.is_empty());
                let bb = g.shape.mesh().0.bbox();
                assert!((bb.diagonal() - 1.0).abs() < 1e-4, "{c} {s}");
            }
        }
    }
}
