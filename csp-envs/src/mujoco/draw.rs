//! A MuJoCo state as 2-D shapes: every geom projected on the x-z plane (the plane the planar
//! robots move in), from `geom_xpos`, `geom_xmat` and `geom_size`.
//!
//! Capsules become [`Shape::Capsule`]s between their end points, spheres circles, boxes and
//! cylinders the rectangle their x and z axes span; a plane becomes the ground line, with a
//! tick every half metre so forward motion shows. Colours are the geoms' `rgba`.

use super::sim::Sim;
use crate::scene::{Rgb, Scene, Shape};
use mujoco_rs::prelude::MjtGeomBase;

const GROUND: Rgb = [90, 110, 90];

/// The scene of `sim`'s current state inside `view` (`[x_min, y_min, x_max, y_max]`).
pub fn scene(sim: &Sim, view: [f64; 4]) -> Scene {
    let m = sim.model();
    let d = sim.data();
    let (types, sizes, rgba) = (m.geom_type(), m.geom_size(), m.geom_rgba());
    let (xpos, xmat) = (d.geom_xpos(), d.geom_xmat());
    let mut shapes = Vec::with_capacity(types.len() + 16);
    for g in 0..types.len() {
        let c = [xpos[g][0], xpos[g][2]];
        let r = xmat[g];
        // Columns of the row-major rotation: the geom's local x and z axes, projected on x-z.
        let ax = [r[0], r[6]];
        let az = [r[2], r[8]];
        let fill = to_rgb(rgba[g]);
        let s = sizes[g];
        match types[g] {
            MjtGeomBase::mjGEOM_PLANE => ground(&mut shapes, c[1], view),
            MjtGeomBase::mjGEOM_CAPSULE => shapes.push(Shape::Capsule {
                a: [c[0] - s[1] * az[0], c[1] - s[1] * az[1]],
                b: [c[0] + s[1] * az[0], c[1] + s[1] * az[1]],
                radius: s[0],
                fill,
            }),
            MjtGeomBase::mjGEOM_SPHERE => shapes.push(Shape::Circle {
                center: c,
                radius: s[0],
                fill,
            }),
            MjtGeomBase::mjGEOM_BOX => shapes.push(rectangle(c, ax, az, s[0], s[2], fill)),
            MjtGeomBase::mjGEOM_CYLINDER => shapes.push(rectangle(c, ax, az, s[0], s[1], fill)),
            _ => {}
        }
    }
    Scene {
        shapes,
        view,
        background: [255, 255, 255],
    }
}

fn to_rgb(rgba: [f32; 4]) -> Rgb {
    rgba.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)[..3]
        .try_into()
        .expect("three channels")
}

/// The rectangle `c ± hx·ax ± hz·az`.
fn rectangle(c: [f64; 2], ax: [f64; 2], az: [f64; 2], hx: f64, hz: f64, fill: Rgb) -> Shape {
    let corner = |sx: f64, sz: f64| {
        [
            c[0] + sx * hx * ax[0] + sz * hz * az[0],
            c[1] + sx * hx * ax[1] + sz * hz * az[1],
        ]
    };
    Shape::Polygon {
        points: vec![
            corner(-1.0, -1.0),
            corner(1.0, -1.0),
            corner(1.0, 1.0),
            corner(-1.0, 1.0),
        ],
        fill,
    }
}

/// The ground line at height `z` across the view, with ticks every 0.5 m.
fn ground(shapes: &mut Vec<Shape>, z: f64, view: [f64; 4]) {
    let [x0, _, x1, _] = view;
    shapes.push(Shape::Line {
        a: [x0, z],
        b: [x1, z],
        width: 0.02,
        color: GROUND,
    });
    let mut t = (x0 / 0.5).ceil() * 0.5;
    while t <= x1 {
        shapes.push(Shape::Line {
            a: [t, z],
            b: [t, z - 0.08],
            width: 0.01,
            color: GROUND,
        });
        t += 0.5;
    }
}
