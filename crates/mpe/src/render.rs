//! Headless rendering of MPE worlds to RGBA frames, PNG images and animated GIFs.
//!
//! The view follows mpe2's `SimpleEnv.draw()`: a white canvas, a camera range equal
//! to the largest absolute coordinate of any entity, every entity drawn in world order
//! as a filled circle of colour `color * 200` with a one-pixel black border. Circles
//! are anti-aliased.

use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// Scale from an entity's size to its on-screen radius in pixels, as in mpe2.
const SIZE_TO_PIXELS: f64 = 350.0;

/// mpe2's frame size in pixels, at which a radius is exactly `size · 350`.
const MPE2_FRAME: f64 = 700.0;

/// Fraction of the half-width used by the view, keeping entities off the border.
const VIEW_MARGIN: f64 = 0.9;

/// One entity to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// World position `[x, y]` (MPE's `state.p_pos`).
    pub pos: [f64; 2],
    /// World radius (MPE's `entity.size`).
    pub radius: f64,
    /// RGB colour with components in `[0, 1]` (MPE's `entity.color`).
    pub color: [f64; 3],
    /// Whether the entity is an agent rather than a landmark; both are drawn alike.
    pub is_agent: bool,
}

/// Canvas size and view settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Canvas width in pixels.
    pub width: u32,
    /// Canvas height in pixels.
    pub height: u32,
    /// Scale radii by `0.9 * original_cam_range / cam_range` (mpe2's zoom effect).
    pub dynamic_rescaling: bool,
    /// Camera range of the episode's first state, used by dynamic rescaling
    /// (mpe2 records it at reset); `None` uses the current frame's range.
    pub original_cam_range: Option<f64>,
}

impl Default for RenderOptions {
    /// 700×700 without dynamic rescaling, mpe2's defaults.
    fn default() -> Self {
        Self {
            width: 700,
            height: 700,
            dynamic_rescaling: false,
            original_cam_range: None,
        }
    }
}

/// An RGBA8 image, rows top to bottom, four bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    width: u32,
    height: u32,
    pixels: Vec<u8>,
}

/// Failure to write or encode an image file.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The file could not be created or written.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: io::Error,
    },
    /// The encoder rejected the image.
    #[error("cannot encode {}: {message}", path.display())]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// A frame's size differs from the animation's size.
    #[error(
        "cannot write {}: frame is {got_width}x{got_height}, expected {width}x{height}",
        path.display()
    )]
    SizeMismatch {
        /// The file being written.
        path: PathBuf,
        /// Width of the animation.
        width: u32,
        /// Height of the animation.
        height: u32,
        /// Width of the offending frame.
        got_width: u32,
        /// Height of the offending frame.
        got_height: u32,
    },
    /// The image is empty or too large for the format.
    #[error("cannot write {}: unsupported size {width}x{height}", path.display())]
    UnsupportedSize {
        /// The file being written.
        path: PathBuf,
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// An animation was requested with no frames.
    #[error("cannot write {}: no frames", path.display())]
    NoFrames {
        /// The file being written.
        path: PathBuf,
    },
}

impl Frame {
    /// Builds a frame from RGBA8 pixels; `None` unless `pixels.len() == width * height * 4`.
    pub fn from_rgba(width: u32, height: u32, pixels: Vec<u8>) -> Option<Self> {
        let expected = (width as usize)
            .checked_mul(height as usize)?
            .checked_mul(4)?;
        (pixels.len() == expected).then_some(Self {
            width,
            height,
            pixels,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// RGBA8 pixel data, row-major from the top-left corner.
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }

    /// Consumes the frame, returning its RGBA8 pixel data.
    pub fn into_pixels(self) -> Vec<u8> {
        self.pixels
    }

    /// The RGBA value at column `x`, row `y`, or `None` outside the frame.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 4;
        Some([
            self.pixels[i],
            self.pixels[i + 1],
            self.pixels[i + 2],
            self.pixels[i + 3],
        ])
    }

    /// RGB8 data of shape `(height, width, 3)`, like mpe2's `rgb_array` render mode.
    pub fn to_rgb(&self) -> Vec<u8> {
        self.pixels
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect()
    }

    /// Writes the frame as an RGBA PNG file.
    pub fn save_png(&self, path: &Path) -> Result<(), RenderError> {
        if self.width == 0 || self.height == 0 {
            return Err(RenderError::UnsupportedSize {
                path: path.to_path_buf(),
                width: self.width,
                height: self.height,
            });
        }
        let mut out = Vec::new();
        let mut encoder = png::Encoder::new(&mut out, self.width, self.height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let png_error = |e: png::EncodingError| match e {
            png::EncodingError::IoError(e) => io_error(path, e),
            other => RenderError::Encode {
                path: path.to_path_buf(),
                message: other.to_string(),
            },
        };
        let mut writer = encoder.write_header().map_err(png_error)?;
        writer.write_image_data(&self.pixels).map_err(png_error)?;
        writer.finish().map_err(png_error)?;
        // Whole or not at all: through a temporary file and a rename.
        durable::write(path, &out).map_err(|e| io_error(path, e.source))
    }
}

fn io_error(path: &Path, source: io::Error) -> RenderError {
    RenderError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// mpe2's camera range: the largest absolute coordinate over all positions, or 1
/// when that is zero, not finite, or there are no circles.
pub fn cam_range(circles: &[Circle]) -> f64 {
    let range = circles
        .iter()
        .flat_map(|c| c.pos)
        .map(f64::abs)
        .fold(0.0, f64::max);
    sanitize_range(range)
}

fn sanitize_range(range: f64) -> f64 {
    if range.is_finite() && range > 0.0 {
        range
    } else {
        1.0
    }
}

/// Screen coordinates of a world position, exactly as mpe2 computes them
/// (including Python's floor division by 2 before the 0.9 margin).
fn to_screen(pos: [f64; 2], cam_range: f64, width: u32, height: u32) -> (f64, f64) {
    let x =
        (pos[0] / cam_range * f64::from(width) / 2.0).floor() * VIEW_MARGIN + f64::from(width / 2);
    let y = (-pos[1] / cam_range * f64::from(height) / 2.0).floor() * VIEW_MARGIN
        + f64::from(height / 2);
    (x, y)
}

/// MPE's fill colour `color * 200`, truncated to integers as pygame does.
fn fill_rgb(color: [f64; 3]) -> [u8; 3] {
    color.map(|c| {
        let v = c * 200.0;
        if v.is_nan() {
            0
        } else {
            v.clamp(0.0, 255.0) as u8
        }
    })
}

/// Draws one frame of the given entities, in the given order, as mpe2's `draw()` does.
///
/// A zero width or height yields an empty frame.
pub fn render_frame(circles: &[Circle], opts: &RenderOptions) -> Frame {
    let (width, height) = (opts.width, opts.height);
    let Some(mut pixmap) = Pixmap::new(width, height) else {
        return Frame {
            width,
            height,
            pixels: Vec::new(),
        };
    };
    pixmap.fill(tiny_skia::Color::WHITE);

    let range = cam_range(circles);
    let scaling = if opts.dynamic_rescaling {
        let original = opts.original_cam_range.map_or(range, sanitize_range);
        VIEW_MARGIN * original / range
    } else {
        1.0
    };

    // mpe2 draws on 700 px; other frame sizes keep its proportions.
    let frame_scale = width.min(height) as f64 / MPE2_FRAME;

    let mut fill = Paint {
        anti_alias: true,
        ..Paint::default()
    };
    let mut border = Paint {
        anti_alias: true,
        ..Paint::default()
    };
    border.set_color_rgba8(0, 0, 0, 255);
    let stroke = Stroke {
        width: 1.0,
        ..Stroke::default()
    };

    for circle in circles {
        let (x, y) = to_screen(circle.pos, range, width, height);
        let radius = circle.radius * SIZE_TO_PIXELS * scaling * frame_scale;
        if !(x.is_finite() && y.is_finite() && radius.is_finite() && radius > 0.0) {
            continue;
        }
        let (x, y, radius) = (x as f32, y as f32, radius as f32);
        let [r, g, b] = fill_rgb(circle.color);
        fill.set_color_rgba8(r, g, b, 255);
        if let Some(disc) = PathBuilder::from_circle(x, y, radius) {
            pixmap.fill_path(&disc, &fill, FillRule::Winding, Transform::identity(), None);
        }
        // pygame's one-pixel border lies just inside the circle's edge.
        if let Some(ring) = PathBuilder::from_circle(x, y, (radius - 0.5).max(0.5)) {
            pixmap.stroke_path(&ring, &border, &stroke, Transform::identity(), None);
        }
    }

    // Every pixel is opaque, so premultiplied and straight RGBA coincide.
    Frame {
        width,
        height,
        pixels: pixmap.take(),
    }
}

/// NeuQuant sampling factor for frames with more than 256 colours (1 best, 30 fastest).
const GIF_QUANT_SPEED: i32 = 10;

/// Streams frames into an animated GIF that loops forever.
pub struct GifRecorder {
    /// Writes into `path`'s temporary file; `None` once finished.
    encoder: Option<gif::Encoder<BufWriter<File>>>,
    path: PathBuf,
    width: u16,
    height: u16,
    delay: u16,
}

impl GifRecorder {
    /// Creates the file at `path` for frames of `width`×`height` shown at `fps`
    /// frames per second (GIF delays are whole hundredths of a second; 0 counts as 1).
    pub fn new(
        path: impl AsRef<Path>,
        width: u32,
        height: u32,
        fps: u32,
    ) -> Result<Self, RenderError> {
        let path = path.as_ref().to_path_buf();
        let size = u16::try_from(width)
            .ok()
            .zip(u16::try_from(height).ok())
            .filter(|&(w, h)| w > 0 && h > 0);
        let Some((w, h)) = size else {
            return Err(RenderError::UnsupportedSize {
                path,
                width,
                height,
            });
        };
        // Frames stream into a temporary file, renamed over `path` by `finish`.
        let tmp = durable::temporary(&path);
        let file = File::create(&tmp).map_err(|e| io_error(&path, e))?;
        let mut encoder =
            gif::Encoder::new(BufWriter::new(file), w, h, &[]).map_err(|e| gif_error(&path, e))?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| gif_error(&path, e))?;
        let delay = (100.0 / f64::from(fps.max(1))).round().clamp(1.0, 65535.0) as u16;
        Ok(Self {
            encoder: Some(encoder),
            path,
            width: w,
            height: h,
            delay,
        })
    }

    /// Appends one frame, which must match the recorder's size.
    pub fn push(&mut self, frame: &Frame) -> Result<(), RenderError> {
        if frame.width != u32::from(self.width) || frame.height != u32::from(self.height) {
            return Err(RenderError::SizeMismatch {
                path: self.path.clone(),
                width: u32::from(self.width),
                height: u32::from(self.height),
                got_width: frame.width,
                got_height: frame.height,
            });
        }
        let mut rgba = frame.pixels.clone();
        let mut gif_frame =
            gif::Frame::from_rgba_speed(self.width, self.height, &mut rgba, GIF_QUANT_SPEED);
        gif_frame.delay = self.delay;
        self.encoder
            .as_mut()
            .expect("push comes before finish")
            .write_frame(&gif_frame)
            .map_err(|e| gif_error(&self.path, e))
    }

    /// Writes the trailer, flushes the file to disk and puts it under its name.
    pub fn finish(mut self) -> Result<(), RenderError> {
        let path = self.path.clone();
        let encoder = self.encoder.take().expect("a recorder is finished once");
        let out = encoder.into_inner().map_err(|e| gif_error(&path, e))?;
        let file = out
            .into_inner()
            .map_err(|e| io_error(&path, e.into_error()))?;
        file.sync_all().map_err(|e| io_error(&path, e))?;
        durable::rename(&durable::temporary(&path), &path).map_err(|e| io_error(&path, e.source))
    }
}

impl Drop for GifRecorder {
    /// A recorder dropped unfinished (an error, a signal) leaves no half GIF behind.
    fn drop(&mut self) {
        if self.encoder.take().is_some() {
            let _ = std::fs::remove_file(durable::temporary(&self.path));
        }
    }
}

fn gif_error(path: &Path, e: gif::EncodingError) -> RenderError {
    match e {
        gif::EncodingError::Io(e) => io_error(path, e),
        other => RenderError::Encode {
            path: path.to_path_buf(),
            message: other.to_string(),
        },
    }
}

/// Writes `frames` (all of one size) as a looping animated GIF at `fps` frames per second.
pub fn save_gif(frames: &[Frame], path: &Path, fps: u32) -> Result<(), RenderError> {
    let Some(first) = frames.first() else {
        return Err(RenderError::NoFrames {
            path: path.to_path_buf(),
        });
    };
    let mut recorder = GifRecorder::new(path, first.width, first.height, fps)?;
    for frame in frames {
        recorder.push(frame)?;
    }
    recorder.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::BufReader;

    fn scene(shift: f64) -> Vec<Circle> {
        vec![
            Circle {
                pos: [0.5 + shift, 0.5],
                radius: 0.05,
                color: [0.35, 0.35, 0.85],
                is_agent: true,
            },
            Circle {
                pos: [-0.5, -0.25],
                radius: 0.05,
                color: [0.85, 0.35, 0.35],
                is_agent: true,
            },
            Circle {
                pos: [0.0, -1.0],
                radius: 0.05,
                color: [0.25, 0.75, 0.25],
                is_agent: false,
            },
        ]
    }

    fn temp_path(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("mpe-render-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    fn close(a: [u8; 3], b: [u8; 3], tol: u8) -> bool {
        a.iter().zip(b).all(|(&x, y)| x.abs_diff(y) <= tol)
    }

    fn rgb_at(frame: &Frame, x: f64, y: f64) -> [u8; 3] {
        let p = frame.pixel(x.floor() as u32, y.floor() as u32).unwrap();
        [p[0], p[1], p[2]]
    }

    #[test]
    fn default_options_match_mpe2() {
        let opts = RenderOptions::default();
        assert_eq!(
            (opts.width, opts.height, opts.dynamic_rescaling),
            (700, 700, false)
        );
    }

    #[test]
    fn screen_mapping_follows_mpe2() {
        // cam_range 1: x = floor(0.5 * 700 / 2) * 0.9 + 350 = 175 * 0.9 + 350.
        assert_eq!(to_screen([0.5, 0.5], 1.0, 700, 700), (507.5, 192.5));
        assert_eq!(to_screen([0.0, 0.0], 1.0, 700, 700), (350.0, 350.0));
        assert_eq!(cam_range(&scene(0.0)), 1.0);
        assert_eq!(cam_range(&[]), 1.0);
    }

    #[test]
    fn circles_appear_in_their_colours_at_their_centres() {
        let circles = scene(0.0);
        let frame = render_frame(&circles, &RenderOptions::default());
        assert_eq!((frame.width(), frame.height()), (700, 700));
        assert_eq!(frame.pixels().len(), 700 * 700 * 4);
        assert!(frame
            .pixels()
            .chunks_exact(4)
            .any(|p| p[..3] != [255, 255, 255]));
        assert_eq!(rgb_at(&frame, 5.0, 5.0), [255, 255, 255]);
        for c in &circles {
            let (x, y) = to_screen(c.pos, 1.0, 700, 700);
            assert_eq!(rgb_at(&frame, x, y), fill_rgb(c.color), "centre of {c:?}");
            // Radius 0.05 * 350 = 17.5 px: the border is dark, just outside is white.
            let darkest = (15..=18)
                .map(|dx| rgb_at(&frame, x + f64::from(dx), y))
                .min_by_key(|p| p.iter().map(|&v| u32::from(v)).sum::<u32>())
                .unwrap();
            assert!(darkest.iter().all(|&v| v < 100), "border {darkest:?}");
            assert_eq!(rgb_at(&frame, x + 20.0, y), [255, 255, 255]);
        }
        assert_eq!(fill_rgb([0.35, 0.35, 0.85]), [70, 70, 170]);
    }

    #[test]
    fn later_circles_are_drawn_on_top() {
        let mut circles = scene(0.0);
        circles[1].pos = circles[0].pos;
        let frame = render_frame(&circles, &RenderOptions::default());
        let (x, y) = to_screen(circles[0].pos, 1.0, 700, 700);
        assert_eq!(rgb_at(&frame, x, y), fill_rgb(circles[1].color));
    }

    #[test]
    fn moved_circles_change_the_frame() {
        let opts = RenderOptions::default();
        let a = render_frame(&scene(0.0), &opts);
        let b = render_frame(&scene(0.2), &opts);
        assert_ne!(a, b);
        assert_eq!(a, render_frame(&scene(0.0), &opts));
    }

    #[test]
    fn degenerate_scenes_do_not_divide_by_zero() {
        let opts = RenderOptions {
            dynamic_rescaling: true,
            original_cam_range: Some(0.0),
            ..RenderOptions::default()
        };
        let empty = render_frame(&[], &opts);
        assert!(empty
            .pixels()
            .chunks_exact(4)
            .all(|p| p == [255, 255, 255, 255]));

        let at_origin = Circle {
            pos: [0.0, 0.0],
            radius: 0.1,
            color: [0.5, 0.5, 0.5],
            is_agent: true,
        };
        let frame = render_frame(&[at_origin], &opts);
        assert_eq!(rgb_at(&frame, 350.0, 350.0), [100, 100, 100]);

        let none = render_frame(&[], &RenderOptions { width: 0, ..opts });
        assert!(none.pixels().is_empty());
    }

    #[test]
    fn dynamic_rescaling_scales_radii() {
        let circle = Circle {
            pos: [1.0, 0.0],
            radius: 0.05,
            color: [0.0, 0.0, 0.0],
            is_agent: true,
        };
        let opts = RenderOptions {
            dynamic_rescaling: true,
            original_cam_range: Some(2.0),
            ..RenderOptions::default()
        };
        // Scaling 0.9 * 2 / 1 = 1.8: radius 31.5 px instead of 17.5 px.
        let frame = render_frame(&[circle], &opts);
        let (x, y) = to_screen(circle.pos, 1.0, 700, 700);
        assert_eq!(rgb_at(&frame, x - 25.0, y), [0, 0, 0]);
        let plain = render_frame(&[circle], &RenderOptions::default());
        assert_eq!(rgb_at(&plain, x - 25.0, y), [255, 255, 255]);
    }

    #[test]
    fn png_round_trips() {
        let frame = render_frame(&scene(0.0), &RenderOptions::default());
        let path = temp_path("frame.png");
        frame.save_png(&path).unwrap();
        let file = BufReader::new(File::open(&path).unwrap());
        let mut reader = png::Decoder::new(file).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (700, 700));
        assert_eq!(info.color_type, png::ColorType::Rgba);
        assert_eq!(&buf[..info.buffer_size()], frame.pixels());
    }

    #[test]
    fn gif_round_trips_with_recognisable_colours() {
        let opts = RenderOptions::default();
        let frames: Vec<Frame> = (0..5)
            .map(|i| render_frame(&scene(0.05 * f64::from(i)), &opts))
            .collect();
        let path = temp_path("episode.gif");
        save_gif(&frames, &path, 10).unwrap();

        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options.read_info(File::open(&path).unwrap()).unwrap();
        assert_eq!((decoder.width(), decoder.height()), (700, 700));
        let mut count = 0;
        while let Some(decoded) = decoder.read_next_frame().unwrap() {
            assert_eq!((decoded.width, decoded.height), (700, 700));
            assert_eq!(decoded.delay, 10);
            let decoded = Frame::from_rgba(700, 700, decoded.buffer.to_vec()).unwrap();
            for c in scene(0.05 * f64::from(count)) {
                let (x, y) = to_screen(c.pos, 1.0, 700, 700);
                let got = rgb_at(&decoded, x, y);
                assert!(close(got, fill_rgb(c.color), 12), "{got:?} for {c:?}");
            }
            assert!(close(rgb_at(&decoded, 5.0, 5.0), [255, 255, 255], 12));
            count += 1;
        }
        assert_eq!(count, 5);
    }

    #[test]
    fn gif_recorder_rejects_mismatched_frames() {
        let path = temp_path("mismatch.gif");
        let mut recorder = GifRecorder::new(&path, 70, 70, 25).unwrap();
        let small = RenderOptions {
            width: 70,
            height: 70,
            ..RenderOptions::default()
        };
        recorder.push(&render_frame(&scene(0.0), &small)).unwrap();
        let err = recorder
            .push(&render_frame(&scene(0.0), &RenderOptions::default()))
            .unwrap_err();
        assert!(matches!(err, RenderError::SizeMismatch { .. }));
        recorder.finish().unwrap();
        assert!(save_gif(&[], &path, 10).is_err());
    }

    #[test]
    fn unwritable_paths_give_errors_naming_them() {
        let frame = render_frame(&scene(0.0), &RenderOptions::default());
        let missing_dir = temp_path("no-such-dir").join("frame.png");
        let err = frame.save_png(&missing_dir).unwrap_err();
        assert!(matches!(err, RenderError::Io { .. }));
        let message = err.to_string();
        assert!(message.starts_with("cannot write "), "{message}");
        assert!(
            message.contains(&missing_dir.display().to_string()),
            "{message}"
        );

        let gif_path = temp_path("no-such-dir").join("episode.gif");
        let err = save_gif(&[frame], &gif_path, 10).unwrap_err();
        assert!(
            err.to_string().contains(&gif_path.display().to_string()),
            "{err}"
        );

        // A directory cannot be opened as a file, even by root.
        let dir = temp_path("");
        let err = Frame::save_png(&render_frame(&[], &RenderOptions::default()), &dir).unwrap_err();
        assert!(
            err.to_string().contains(&dir.display().to_string()),
            "{err}"
        );
    }
}
