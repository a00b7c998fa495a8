//! Rasterises [`Scene`]s into RGB frames, PNG files and animated GIFs.
//!
//! The drawing is tiny-skia's (anti-aliased paths): polygons are filled with the even-odd rule
//! (so concave outlines such as the lunar terrain work), circles are filled, capsules and lines
//! are strokes with round caps. What this module adds is the scene's world-to-pixel map (y up,
//! the scene's view onto the frame) and the files: PNG and GIF are written atomically (a
//! temporary file in the target directory, renamed when complete), so a crash never leaves
//! half an image under the name.

use crate::scene::{Rgb, Scene, Shape};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use tiny_skia::{FillRule, LineCap, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// The largest side of a frame in pixels (PNG and GIF both carry sides as 16-bit numbers in
/// practice: GIF's are, and no viewer wants more).
const MAX_SIDE: u32 = 65_535;

/// Errors of writing frames.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode PNG {path}: {source}")]
    Png {
        path: PathBuf,
        source: png::EncodingError,
    },
    #[error("cannot encode GIF {path}: {source}")]
    Gif {
        path: PathBuf,
        source: gif::EncodingError,
    },
    #[error(
        "frame size {width}x{height} does not fit: {what} (each side 1..=65535, GIF frames \
         all the size of the first)"
    )]
    BadSize {
        width: u32,
        height: u32,
        what: &'static str,
    },
}

/// One rendered image, 8-bit RGB, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl Frame {
    /// Rasterises `scene` at `width` pixels; the height follows the aspect ratio of the
    /// scene's view (at least 1 pixel). Fails for a side over 65,535 pixels.
    pub fn render(scene: &Scene, width: u32) -> Result<Frame, RenderError> {
        let [x0, y0, x1, y1] = scene.view;
        let width = width.max(1);
        let height = ((f64::from(width) * (y1 - y0) / (x1 - x0)).round() as u32).max(1);
        let too_large = RenderError::BadSize {
            width,
            height,
            what: "too large to draw",
        };
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(too_large);
        }
        let mut pixmap = Pixmap::new(width, height).ok_or(too_large)?;
        let [r, g, b] = scene.background;
        pixmap.fill(tiny_skia::Color::from_rgba8(r, g, b, 255));
        // World (metres, y up) to pixels (y down): the view's top-left corner is the origin.
        let scale = f64::from(width) / (x1 - x0);
        let world = Transform::from_row(
            scale as f32,
            0.0,
            0.0,
            -scale as f32,
            (-x0 * scale) as f32,
            (y1 * scale) as f32,
        );
        let paint = |[r, g, b]: Rgb| {
            let mut p = Paint::default();
            p.set_color_rgba8(r, g, b, 255);
            p
        };
        let stroke = |pixmap: &mut Pixmap, a: [f64; 2], b: [f64; 2], width: f64, color: Rgb| {
            let mut pb = PathBuilder::new();
            pb.move_to(a[0] as f32, a[1] as f32);
            pb.line_to(b[0] as f32, b[1] as f32);
            let style = Stroke {
                width: width as f32,
                line_cap: LineCap::Round,
                ..Stroke::default()
            };
            if let Some(path) = pb.finish() {
                pixmap.stroke_path(&path, &paint(color), &style, world, None);
            }
        };
        for shape in &scene.shapes {
            match shape {
                Shape::Polygon { points, fill } => {
                    let mut pb = PathBuilder::new();
                    for (i, p) in points.iter().enumerate() {
                        if i == 0 {
                            pb.move_to(p[0] as f32, p[1] as f32);
                        } else {
                            pb.line_to(p[0] as f32, p[1] as f32);
                        }
                    }
                    pb.close();
                    if let Some(path) = pb.finish().filter(|_| points.len() >= 3) {
                        pixmap.fill_path(&path, &paint(*fill), FillRule::EvenOdd, world, None);
                    }
                }
                Shape::Circle {
                    center,
                    radius,
                    fill,
                } => {
                    let circle = PathBuilder::from_circle(
                        center[0] as f32,
                        center[1] as f32,
                        *radius as f32,
                    );
                    if let Some(path) = circle {
                        pixmap.fill_path(&path, &paint(*fill), FillRule::Winding, world, None);
                    }
                }
                Shape::Capsule { a, b, radius, fill } => {
                    stroke(&mut pixmap, *a, *b, 2.0 * radius, *fill);
                }
                // At least one pixel wide, so thin lines stay visible.
                Shape::Line { a, b, width, color } => {
                    stroke(&mut pixmap, *a, *b, width.max(1.0 / scale), *color);
                }
            }
        }
        // Every pixel is opaque (an opaque background, opaque paints), so the premultiplied
        // RGBA is the plain colour.
        let rgb = pixmap
            .data()
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        Ok(Frame { width, height, rgb })
    }

    /// The colour at pixel `(x, y)` (`y = 0` is the top row).
    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Writes the frame as an 8-bit RGB PNG (atomically).
    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let png_err = |source| RenderError::Png {
            path: path.to_path_buf(),
            source,
        };
        let mut tmp = temp_file_for(path)?;
        {
            let mut encoder = png::Encoder::new(BufWriter::new(&mut tmp), self.width, self.height);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().map_err(png_err)?;
            writer.write_image_data(&self.rgb).map_err(png_err)?;
            writer.finish().map_err(png_err)?;
        }
        persist(tmp, path)
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RenderError + '_ {
    move |source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A temporary file in `path`'s directory (so the final rename stays on one file system).
fn temp_file_for(path: &Path) -> Result<tempfile::NamedTempFile, RenderError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut builder = tempfile::Builder::new();
    builder.prefix(".csp-render-");
    // Readable by others like any file the user writes (temporary files default to 0600).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    builder.tempfile_in(dir).map_err(io_err(path))
}

fn persist(tmp: tempfile::NamedTempFile, path: &Path) -> Result<(), RenderError> {
    tmp.as_file().sync_all().map_err(io_err(path))?;
    tmp.persist(path).map_err(|e| io_err(path)(e.error))?;
    Ok(())
}

/// An animated GIF written frame by frame (looping forever); the file appears under its name
/// when [`GifWriter::finish`] succeeds.
pub struct GifWriter {
    path: PathBuf,
    encoder: gif::Encoder<BufWriter<tempfile::NamedTempFile>>,
    width: u32,
    height: u32,
    /// Frame delay in hundredths of a second.
    delay: u16,
}

impl std::fmt::Debug for GifWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GifWriter")
            .field("path", &self.path)
            .field("size", &(self.width, self.height))
            .field("delay", &self.delay)
            .finish_non_exhaustive()
    }
}

impl GifWriter {
    /// Starts a GIF of `width` x `height` frames shown at `fps` frames per second (GIF delays
    /// are whole hundredths of a second, so 50 fps is the fastest that viewers honour).
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self, RenderError> {
        let (Ok(w), Ok(h)) = (u16::try_from(width), u16::try_from(height)) else {
            return Err(RenderError::BadSize {
                width,
                height,
                what: "GIF sides are at most 65535",
            });
        };
        if w == 0 || h == 0 {
            return Err(RenderError::BadSize {
                width,
                height,
                what: "empty frame",
            });
        }
        let gif_err = |source| RenderError::Gif {
            path: path.to_path_buf(),
            source,
        };
        let tmp = temp_file_for(path)?;
        let mut encoder = gif::Encoder::new(BufWriter::new(tmp), w, h, &[]).map_err(gif_err)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
        Ok(GifWriter {
            path: path.to_path_buf(),
            encoder,
            width,
            height,
            delay: (100.0 / fps.max(1e-3)).round().clamp(2.0, 65535.0) as u16,
        })
    }

    /// Appends one frame (quantised to its own 256-colour palette).
    pub fn push(&mut self, frame: &Frame) -> Result<(), RenderError> {
        if (frame.width, frame.height) != (self.width, self.height) {
            return Err(RenderError::BadSize {
                width: frame.width,
                height: frame.height,
                what: "a GIF's frames must all have the first frame's size",
            });
        }
        let mut f =
            gif::Frame::from_rgb_speed(self.width as u16, self.height as u16, &frame.rgb, 10);
        f.delay = self.delay;
        self.encoder
            .write_frame(&f)
            .map_err(|source| RenderError::Gif {
                path: self.path.clone(),
                source,
            })
    }

    /// Completes the file and moves it to its name.
    pub fn finish(self) -> Result<(), RenderError> {
        let path = self.path;
        let writer = self
            .encoder
            .into_inner()
            .map_err(|source| RenderError::Gif {
                path: path.clone(),
                source,
            })?;
        let mut tmp = writer
            .into_inner()
            .map_err(|e| io_err(&path)(e.into_error()))?;
        tmp.flush().map_err(io_err(&path))?;
        persist(tmp, &path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(shapes: Vec<Shape>) -> Scene {
        Scene {
            shapes,
            view: [0.0, 0.0, 10.0, 5.0],
            background: [255, 255, 255],
        }
    }

    #[test]
    fn height_follows_the_view_aspect() {
        let f = Frame::render(&scene(vec![]), 200).unwrap();
        assert_eq!((f.width, f.height), (200, 100));
        assert!(f.rgb.iter().all(|&c| c == 255));
    }

    #[test]
    fn polygon_fills_its_inside_with_y_up() {
        // The lower-left quarter of the view, in world units (y up).
        let f = Frame::render(
            &scene(vec![Shape::Polygon {
                points: vec![[0.0, 0.0], [5.0, 0.0], [5.0, 2.5], [0.0, 2.5]],
                fill: [255, 0, 0],
            }]),
            100,
        )
        .unwrap();
        assert_eq!(f.pixel(10, 40), [255, 0, 0], "bottom-left is inside");
        assert_eq!(f.pixel(10, 10), [255, 255, 255], "top-left is outside");
        assert_eq!(f.pixel(90, 40), [255, 255, 255], "bottom-right is outside");
        // The edge at x = 5 m = 50 px is sharp: pixel 49 inside, 50 outside.
        assert_eq!(f.pixel(49, 40), [255, 0, 0]);
        assert_eq!(f.pixel(50, 40), [255, 255, 255]);
    }

    #[test]
    fn concave_polygon_leaves_its_notch_empty() {
        // A "U": the notch between x = 4 and 6 above y = 1 stays background.
        let u = vec![
            [2.0, 0.0],
            [8.0, 0.0],
            [8.0, 4.0],
            [6.0, 4.0],
            [6.0, 1.0],
            [4.0, 1.0],
            [4.0, 4.0],
            [2.0, 4.0],
        ];
        let f = Frame::render(
            &scene(vec![Shape::Polygon {
                points: u,
                fill: [0, 0, 0],
            }]),
            100,
        )
        .unwrap();
        assert_eq!(f.pixel(50, 20), [255, 255, 255]);
        assert_eq!(f.pixel(30, 20), [0, 0, 0]);
        assert_eq!(f.pixel(50, 45), [0, 0, 0]);
    }

    #[test]
    fn circle_and_capsule_have_soft_edges() {
        let f = Frame::render(
            &scene(vec![
                Shape::Circle {
                    center: [2.0, 2.5],
                    radius: 1.0,
                    fill: [0, 0, 255],
                },
                Shape::Capsule {
                    a: [5.0, 2.5],
                    b: [9.0, 2.5],
                    radius: 0.5,
                    fill: [0, 255, 0],
                },
            ]),
            100,
        )
        .unwrap();
        assert_eq!(f.pixel(20, 25), [0, 0, 255]);
        assert_eq!(f.pixel(20, 5), [255, 255, 255]);
        assert_eq!(f.pixel(70, 25), [0, 255, 0]);
        assert_eq!(f.pixel(70, 15), [255, 255, 255]);
        // Some pixel on the circle's rim is a blend.
        let rim: Vec<Rgb> = (0..50).map(|y| f.pixel(20, y)).collect();
        assert!(rim.iter().any(|p| p[0] > 0 && p[0] < 255), "{rim:?}");
    }

    #[test]
    fn png_and_gif_files_decode_back() {
        let dir = tempfile::tempdir().unwrap();
        let s = scene(vec![Shape::Polygon {
            points: vec![[1.0, 1.0], [9.0, 1.0], [5.0, 4.0]],
            fill: [10, 200, 30],
        }]);
        let f = Frame::render(&s, 64).unwrap();
        let png_path = dir.path().join("f.png");
        f.write_png(&png_path).unwrap();
        let decoder = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(&png_path).unwrap(),
        ));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (64, 32));
        assert_eq!(&buf[..info.buffer_size()], &f.rgb[..]);

        let gif_path = dir.path().join("a.gif");
        let mut g = GifWriter::create(&gif_path, f.width, f.height, 25.0).unwrap();
        g.push(&f).unwrap();
        g.push(&Frame::render(&scene(vec![]), 64).unwrap()).unwrap();
        let wrong = Frame::render(&s, 32).unwrap();
        assert!(matches!(g.push(&wrong), Err(RenderError::BadSize { .. })));
        g.finish().unwrap();
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::RGBA);
        let mut d = opts
            .read_info(std::fs::File::open(&gif_path).unwrap())
            .unwrap();
        let mut frames = 0;
        while let Some(fr) = d.read_next_frame().unwrap() {
            assert_eq!((fr.width, fr.height, fr.delay), (64, 32, 4));
            frames += 1;
        }
        assert_eq!(frames, 2);
        // Nothing but the two files is left in the directory (temporaries were renamed).
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 2);
    }

    #[test]
    fn a_frame_too_large_is_an_error() {
        // 2^20 pixels wide and half as high: 2 TiB of RGBA.
        let e = Frame::render(&scene(vec![]), 1 << 20).unwrap_err();
        assert!(
            matches!(
                e,
                RenderError::BadSize {
                    width: 1_048_576,
                    height: 524_288,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn unwritable_path_names_the_file() {
        let f = Frame::render(&scene(vec![]), 8).unwrap();
        let err = f
            .write_png(Path::new("/nonexistent-dir/x.png"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent-dir/x.png"), "{err}");
    }
}
