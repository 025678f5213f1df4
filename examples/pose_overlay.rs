//! Runs the bundled BlazePose backend on one image and writes an overlay PNG.
//!
//! `cargo run --example pose_overlay -- IMAGE.jpg OUT.png`
//!
//! Prints the subject's BODY-25 keypoints as JSON on stdout.

use anyhow::{bail, Context, Result};
use manipulens::pose::{BlazePose, Joint, PoseModel, RgbImage};
use opencv::core::{Mat, Point, Scalar, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .init();
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        bail!("usage: pose_overlay IMAGE OUT.png");
    }
    let bgr = imgcodecs::imread(&args[1], imgcodecs::IMREAD_COLOR)?;
    if bgr.empty() {
        bail!("cannot read {}", args[1]);
    }
    let mut rgb = Mat::default();
    imgproc::cvt_color_def(&bgr, &mut rgb, imgproc::COLOR_BGR2RGB)?;
    let (w, h) = (rgb.cols() as u32, rgb.rows() as u32);
    let mut model = BlazePose::bundled().context("loading BlazePose")?;
    let persons = model.estimate(RgbImage::new(w, h, rgb.data_bytes()?)?)?;
    println!("{}", serde_json::to_string_pretty(&persons)?);

    let mut out = bgr.clone();
    let bones = [
        (Joint::RShoulder, Joint::RElbow),
        (Joint::RElbow, Joint::RWrist),
        (Joint::LShoulder, Joint::LElbow),
        (Joint::LElbow, Joint::LWrist),
        (Joint::RShoulder, Joint::LShoulder),
        (Joint::Neck, Joint::MidHip),
        (Joint::RHip, Joint::LHip),
    ];
    for p in &persons {
        for (a, b) in bones {
            if let (Some(pa), Some(pb)) = (p.body.position(a), p.body.position(b)) {
                let pt = |q: [f32; 2]| Point::new(q[0].round() as i32, q[1].round() as i32);
                imgproc::line(
                    &mut out,
                    pt(pa),
                    pt(pb),
                    Scalar::new(0.0, 255.0, 255.0, 0.0),
                    1,
                    imgproc::LINE_AA,
                    0,
                )?;
            }
        }
        for (j, k) in Joint::ALL.iter().zip(&p.body.keypoints) {
            if let Some(q) = k.position() {
                // Right side red, left side blue, centre green (BGR).
                let n = j.name();
                let colour = if n.starts_with('R') {
                    Scalar::new(0.0, 0.0, 255.0, 0.0)
                } else if n.starts_with('L') {
                    Scalar::new(255.0, 0.0, 0.0, 0.0)
                } else {
                    Scalar::new(0.0, 255.0, 0.0, 0.0)
                };
                let c = Point::new(q[0].round() as i32, q[1].round() as i32);
                imgproc::circle(&mut out, c, 3, colour, -1, imgproc::LINE_AA, 0)?;
            }
        }
    }
    imgcodecs::imwrite(&args[2], &out, &Vector::new())?;
    Ok(())
}
