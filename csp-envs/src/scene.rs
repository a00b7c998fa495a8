//! What an environment looks like at one instant, as flat 2-D shapes in world coordinates.
//!
//! Every family describes its current state as a [`Scene`] (planar bodies as capsules and
//! polygons, the lander and its terrain, the cart and pole); `render` rasterises scenes into
//! PNG frames or an animated GIF. Keeping the description separate from the rasteriser means a
//! family never touches pixels.

/// An RGB colour.
pub type Rgb = [u8; 3];

/// One primitive, in world coordinates (metres, y up).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A filled polygon (vertices in order).
    Polygon { points: Vec<[f64; 2]>, fill: Rgb },
    /// A filled circle.
    Circle {
        center: [f64; 2],
        radius: f64,
        fill: Rgb,
    },
    /// A filled capsule: the segment `a`-`b` thickened by `radius` (MuJoCo's capsule geoms).
    Capsule {
        a: [f64; 2],
        b: [f64; 2],
        radius: f64,
        fill: Rgb,
    },
    /// A line of the given width (metres).
    Line {
        a: [f64; 2],
        b: [f64; 2],
        width: f64,
        color: Rgb,
    },
}

/// The shapes of one frame and the world-space window to show.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub shapes: Vec<Shape>,
    /// `[x_min, y_min, x_max, y_max]` of the visible world rectangle.
    pub view: [f64; 4],
    /// Background colour.
    pub background: Rgb,
}
