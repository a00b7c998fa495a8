//! Rasterises [`Scene`]s into RGB frames, PNG files and animated GIFs.
//!
//! Four primitives need no drawing library: polygons are filled scanline by scanline with
//! 4x4 supersampling (even-odd rule, so concave outlines such as the lunar terrain work), and
//! circles, capsules and lines get analytic anti-aliasing from their distance field (coverage
//! `clamp(r - d + 1/2, 0, 1)` at the pixel centre). Each shape is blended over the frame with
//! its coverage, in scene order. Files are written atomically (a temporary file in the target
//! directory, renamed when complete), so a crash never leaves half an image under the name.

use crate::scene::{Rgb, Scene, Shape};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Subsamples per pixel side for polygon fills.
const POLYGON_SAMPLES: usize = 4;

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
    /// scene's view (at least 1 pixel).
    pub fn render(scene: &Scene, width: u32) -> Frame {
        let [x0, y0, x1, y1] = scene.view;
        let width = width.max(1);
        let height = ((f64::from(width) * (y1 - y0) / (x1 - x0)).round() as u32).max(1);
        let mut frame = Frame {
            width,
            height,
            rgb: scene
                .background
                .iter()
                .copied()
                .cycle()
                .take(width as usize * height as usize * 3)
                .collect(),
        };
        let scale = f64::from(width) / (x1 - x0);
        let to_px = |p: [f64; 2]| [(p[0] - x0) * scale, (y1 - p[1]) * scale];
        for shape in &scene.shapes {
            match shape {
                Shape::Polygon { points, fill } => {
                    let pts: Vec<[f64; 2]> = points.iter().map(|&p| to_px(p)).collect();
                    frame.fill_polygon(&pts, *fill);
                }
                Shape::Circle {
                    center,
                    radius,
                    fill,
                } => {
                    let c = to_px(*center);
                    frame.fill_capsule(c, c, radius * scale, *fill);
                }
                Shape::Capsule { a, b, radius, fill } => {
                    frame.fill_capsule(to_px(*a), to_px(*b), radius * scale, *fill);
                }
                Shape::Line { a, b, width, color } => {
                    // At least one pixel wide, so thin lines stay visible.
                    let r = (width * scale / 2.0).max(0.5);
                    frame.fill_capsule(to_px(*a), to_px(*b), r, *color);
                }
            }
        }
        frame
    }

    /// The colour at pixel `(x, y)` (`y = 0` is the top row).
    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    fn blend(&mut self, x: usize, y: usize, color: Rgb, coverage: f64) {
        if coverage <= 0.0 {
            return;
        }
        let i = (y * self.width as usize + x) * 3;
        let a = coverage.min(1.0);
        for (k, &c) in color.iter().enumerate() {
            let old = f64::from(self.rgb[i + k]);
            self.rgb[i + k] = (old + (f64::from(c) - old) * a).round() as u8;
        }
    }

    /// Even-odd fill with `POLYGON_SAMPLES`² samples per pixel.
    fn fill_polygon(&mut self, pts: &[[f64; 2]], color: Rgb) {
        if pts.len() < 3 {
            return;
        }
        let (w, h) = (self.width as usize, self.height as usize);
        let min_y = pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        let max_y = pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        let row0 = min_y.floor().max(0.0) as usize;
        let row1 = (max_y.ceil().max(0.0) as usize).min(h);
        let n = POLYGON_SAMPLES as f64;
        let mut coverage = vec![0u32; w];
        let mut xs = Vec::with_capacity(pts.len());
        for row in row0..row1 {
            coverage.iter_mut().for_each(|c| *c = 0);
            let (mut lo, mut hi) = (w, 0);
            for sub in 0..POLYGON_SAMPLES {
                let y = row as f64 + (sub as f64 + 0.5) / n;
                xs.clear();
                for (i, a) in pts.iter().enumerate() {
                    let b = pts[(i + 1) % pts.len()];
                    if (a[1] <= y) != (b[1] <= y) {
                        xs.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
                    }
                }
                xs.sort_by(f64::total_cmp);
                for span in xs.chunks_exact(2) {
                    // Sample columns k (x = (k + 0.5) / n) with span[0] <= x < span[1].
                    let k0 = (span[0] * n - 0.5).ceil().max(0.0) as usize;
                    let k1 =
                        ((span[1] * n - 0.5).ceil().max(0.0) as usize).min(w * POLYGON_SAMPLES);
                    for k in k0..k1 {
                        coverage[k / POLYGON_SAMPLES] += 1;
                    }
                    if k0 < k1 {
                        lo = lo.min(k0 / POLYGON_SAMPLES);
                        hi = hi.max((k1 - 1) / POLYGON_SAMPLES + 1);
                    }
                }
            }
            for (x, &c) in coverage.iter().enumerate().take(hi).skip(lo) {
                self.blend(x, row, color, f64::from(c) / (n * n));
            }
        }
    }

    /// The points within `r` of the segment `a`-`b` (a circle when `a == b`).
    fn fill_capsule(&mut self, a: [f64; 2], b: [f64; 2], r: f64, color: Rgb) {
        let (w, h) = (self.width as f64, self.height as f64);
        let x0 = (a[0].min(b[0]) - r - 1.0).floor().clamp(0.0, w) as usize;
        let x1 = (a[0].max(b[0]) + r + 1.0).ceil().clamp(0.0, w) as usize;
        let y0 = (a[1].min(b[1]) - r - 1.0).floor().clamp(0.0, h) as usize;
        let y1 = (a[1].max(b[1]) + r + 1.0).ceil().clamp(0.0, h) as usize;
        let ab = [b[0] - a[0], b[1] - a[1]];
        let len2 = ab[0] * ab[0] + ab[1] * ab[1];
        for y in y0..y1 {
            for x in x0..x1 {
                let p = [x as f64 + 0.5 - a[0], y as f64 + 0.5 - a[1]];
                let t = if len2 > 0.0 {
                    ((p[0] * ab[0] + p[1] * ab[1]) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d = (p[0] - t * ab[0]).hypot(p[1] - t * ab[1]);
                self.blend(x, y, color, (r - d + 0.5).clamp(0.0, 1.0));
            }
        }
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
        let f = Frame::render(&scene(vec![]), 200);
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
        );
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
        );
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
        );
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
        let f = Frame::render(&s, 64);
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
        g.push(&Frame::render(&scene(vec![]), 64)).unwrap();
        let wrong = Frame::render(&s, 32);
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
    fn unwritable_path_names_the_file() {
        let f = Frame::render(&scene(vec![]), 8);
        let err = f
            .write_png(Path::new("/nonexistent-dir/x.png"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent-dir/x.png"), "{err}");
    }
}
