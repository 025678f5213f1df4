//! `manipulens pose <image|folder>…`: any backend on still images, writing OpenPose's JSON
//! format and an overlay picture per image.
//!
//! Each input is an image file or a folder, whose images (`.jpg`, `.jpeg`, `.png`, `.bmp`,
//! case-insensitive) are taken in natural name order. Every image is an independent frame: the
//! backend is [`PoseModel::reset`] before each, so no tracking state leaks between photos. For
//! an image `<stem>.<ext>` the outputs are `<out_dir>/<stem>_keypoints.json` (OpenPose
//! `--write_json` layout, see [`super::openpose_json`]) and `<out_dir>/<stem>_pose.png` (the
//! image with each person's BODY-25 skeleton drawn on it, one colour per person). Two inputs
//! with the same stem are an error rather than a silent overwrite.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use opencv::core::{Mat, Point, Scalar, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

use super::body25::Person;
use super::openpose_decode::PAIRS;
use super::openpose_json::{self, natural_cmp, JsonPerson};
use super::{PoseError, PoseModel, RgbImage};

/// Image file extensions taken from a folder.
pub const IMAGE_EXTENSIONS: [&str; 4] = ["jpg", "jpeg", "png", "bmp"];

/// What was written for one image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageResult {
    /// The input image.
    pub image: PathBuf,
    /// The keypoints JSON written.
    pub json: PathBuf,
    /// The overlay PNG written.
    pub overlay: PathBuf,
    /// The persons found.
    pub persons: Vec<Person>,
}

fn is_image(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| IMAGE_EXTENSIONS.iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// Expands `inputs` (files and folders) into the list of images, in order.
pub fn collect_images(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, PoseError> {
    let mut images = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(|source| PoseError::Io {
                    path: input.clone(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && is_image(p))
                .collect();
            found.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
            if found.is_empty() {
                tracing::warn!(dir = %input.display(), "no images in folder");
            }
            images.extend(found);
        } else if input.is_file() {
            images.push(input.clone());
        } else {
            return Err(PoseError::Io {
                path: input.clone(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
            });
        }
    }
    Ok(images)
}

/// Runs `backend` on every image of `inputs` and writes the JSON and overlay of each into
/// `out_dir` (created if needed). See the module docs.
pub fn run_on_images(
    inputs: &[PathBuf],
    backend: &mut dyn PoseModel,
    out_dir: &Path,
) -> Result<Vec<ImageResult>, PoseError> {
    let images = collect_images(inputs)?;
    std::fs::create_dir_all(out_dir).map_err(|source| PoseError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut stems = HashSet::new();
    let mut results = Vec::with_capacity(images.len());
    for image in images {
        let stem = image
            .file_stem()
            .and_then(|s| s.to_str())
            .ok_or_else(|| PoseError::ImageRead(image.clone()))?
            .to_string();
        if !stems.insert(stem.clone()) {
            return Err(PoseError::Json {
                path: image.clone(),
                message: format!(
                    "another input image is also named {stem:?}; outputs would collide"
                ),
            });
        }
        let bgr = imgcodecs::imread(&image, imgcodecs::IMREAD_COLOR)?;
        if bgr.empty() {
            return Err(PoseError::ImageRead(image));
        }
        let mut rgb = Mat::default();
        imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB)?;
        let (w, h) = (rgb.cols() as u32, rgb.rows() as u32);
        let frame = RgbImage::new(w, h, rgb.data_bytes()?)?;
        backend.reset();
        let persons = backend.estimate(frame)?;
        tracing::info!(image = %image.display(), backend = backend.name(),
            people = persons.len(), "pose estimated");

        let json = out_dir.join(openpose_json::file_name(&stem));
        let people: Vec<JsonPerson> = persons.iter().map(JsonPerson::from).collect();
        openpose_json::write_frame(&json, &people)?;

        let mut canvas = bgr.clone();
        draw_skeletons(&mut canvas, &persons)?;
        let overlay = out_dir.join(format!("{stem}_pose.png"));
        if !imgcodecs::imwrite(&overlay, &canvas, &Vector::new())? {
            return Err(PoseError::Io {
                path: overlay,
                source: std::io::Error::other("OpenCV could not write the PNG"),
            });
        }
        results.push(ImageResult {
            image,
            json,
            overlay,
            persons,
        });
    }
    Ok(results)
}

/// Distinct BGR colours for persons, cycled.
const PERSON_COLOURS: [(f64, f64, f64); 6] = [
    (0.0, 0.0, 255.0),
    (0.0, 200.0, 0.0),
    (255.0, 0.0, 0.0),
    (0.0, 200.0, 255.0),
    (255.0, 0.0, 255.0),
    (255.0, 255.0, 0.0),
];

/// Draws each person's BODY-25 limbs ([`PAIRS`] between present keypoints) and keypoints on a
/// BGR image, one colour per person.
pub fn draw_skeletons(canvas: &mut Mat, persons: &[Person]) -> Result<(), PoseError> {
    let thickness = ((canvas.cols().max(canvas.rows()) as f64 / 300.0).round() as i32).max(1);
    let pt = |p: [f32; 2]| Point::new(p[0].round() as i32, p[1].round() as i32);
    for (i, person) in persons.iter().enumerate() {
        let (b, g, r) = PERSON_COLOURS[i % PERSON_COLOURS.len()];
        let colour = Scalar::new(b, g, r, 0.0);
        for &(a, c) in PAIRS.iter() {
            let (Some(pa), Some(pc)) = (
                person.body.keypoints[a].position(),
                person.body.keypoints[c].position(),
            ) else {
                continue;
            };
            imgproc::line(
                canvas,
                pt(pa),
                pt(pc),
                colour,
                thickness,
                imgproc::LINE_AA,
                0,
            )?;
        }
        for k in person.body.keypoints.iter().filter_map(|k| k.position()) {
            imgproc::circle(
                canvas,
                pt(k),
                thickness + 2,
                colour,
                -1,
                imgproc::LINE_AA,
                0,
            )?;
        }
    }
    Ok(())
}
