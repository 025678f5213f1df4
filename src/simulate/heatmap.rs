//! PNG heatmaps of a [`DeviationGrid`] in the style of the paper's Fig. "maxDeviation":
//! `max |Δr|` left, `max |Δl|` right, one shared colour scale (viridis), axes in degrees.
//!
//! Drawn with OpenCV (already a dependency for images) so no font or plotting stack is needed;
//! Hershey fonts have no degree sign, hence "deg".

use std::path::Path;

use opencv::core::{Mat, Point, Rect, Scalar, Vector, CV_8UC1, CV_8UC3};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

use super::planar::DeviationGrid;

const FONT: i32 = imgproc::FONT_HERSHEY_SIMPLEX;
const LEFT: i32 = 90;
const TOP: i32 = 90;
const GAP: i32 = 100;
const BAR_GAP: i32 = 40;
const BAR_W: i32 = 22;
const RIGHT: i32 = 90;
const BOTTOM: i32 = 70;

fn black() -> Scalar {
    Scalar::new(0.0, 0.0, 0.0, 0.0)
}

/// Writes the two-panel heatmap of `grid` to `path` (PNG).
pub fn write_heatmap(grid: &DeviationGrid, directions: usize, path: &Path) -> opencv::Result<()> {
    let n = grid.offsets_deg.len() as i32;
    let cell = (420 / n).max(2);
    let panel = cell * n;
    let width = LEFT + panel + GAP + panel + BAR_GAP + BAR_W + RIGHT;
    let height = TOP + panel + BOTTOM;
    let mut canvas = Mat::new_rows_cols_with_default(height, width, CV_8UC3, Scalar::all(255.0))?;
    let vmax = grid
        .max_abs_dr
        .iter()
        .chain(&grid.max_abs_dl)
        .fold(0.0_f64, |a, &b| a.max(b));
    let scale = if vmax > 0.0 { vmax } else { 1.0 };

    let lefts = [LEFT, LEFT + panel + GAP];
    let titles = [
        "max |dr| [m]  (ellipsoid r)",
        "max |dl| [m]  (pseudo-ellipsoid l)",
    ];
    for ((values, &x0), title) in [&grid.max_abs_dr, &grid.max_abs_dl]
        .iter()
        .zip(&lefts)
        .zip(titles)
    {
        let mut gray = Mat::new_rows_cols_with_default(panel, panel, CV_8UC1, Scalar::all(0.0))?;
        for y in 0..panel {
            let i2 = (n - 1 - y / cell) as usize;
            for x in 0..panel {
                let i1 = (x / cell) as usize;
                let v = values[i1 * n as usize + i2] / scale;
                *gray.at_2d_mut::<u8>(y, x)? = (255.0 * v).round().clamp(0.0, 255.0) as u8;
            }
        }
        let mut colour = Mat::default();
        imgproc::apply_color_map(&gray, &mut colour, imgproc::COLORMAP_VIRIDIS)?;
        let mut roi = canvas.roi_mut(Rect::new(x0, TOP, panel, panel))?;
        colour.copy_to(&mut roi)?;
        imgproc::rectangle(
            &mut canvas,
            Rect::new(x0, TOP, panel, panel),
            black(),
            1,
            imgproc::LINE_8,
            0,
        )?;
        text(&mut canvas, title, x0, TOP - 12, 0.5)?;
        axes(&mut canvas, grid, x0, cell, n)?;
    }

    // Shared colour bar.
    let bx = LEFT + 2 * panel + GAP + BAR_GAP;
    let mut bar_gray = Mat::new_rows_cols_with_default(panel, BAR_W, CV_8UC1, Scalar::all(0.0))?;
    for y in 0..panel {
        let v = 255.0 * (1.0 - y as f64 / (panel - 1).max(1) as f64);
        for x in 0..BAR_W {
            *bar_gray.at_2d_mut::<u8>(y, x)? = v.round() as u8;
        }
    }
    let mut bar = Mat::default();
    imgproc::apply_color_map(&bar_gray, &mut bar, imgproc::COLORMAP_VIRIDIS)?;
    let mut roi = canvas.roi_mut(Rect::new(bx, TOP, BAR_W, panel))?;
    bar.copy_to(&mut roi)?;
    imgproc::rectangle(
        &mut canvas,
        Rect::new(bx, TOP, BAR_W, panel),
        black(),
        1,
        imgproc::LINE_8,
        0,
    )?;
    for k in 0..=4 {
        let frac = k as f64 / 4.0;
        let y = TOP + ((1.0 - frac) * (panel - 1) as f64).round() as i32;
        tick(
            &mut canvas,
            Point::new(bx + BAR_W, y),
            Point::new(bx + BAR_W + 5, y),
        )?;
        text(
            &mut canvas,
            &format_metres(frac * vmax),
            bx + BAR_W + 8,
            y + 5,
            0.42,
        )?;
    }
    text(&mut canvas, "[m]", bx - 2, TOP - 12, 0.45)?;

    let heading = format!(
        "planar 2-DoF arm, true q = ({}, {}) deg, {} directions: max deviation over directions",
        grid.q_true_deg.0, grid.q_true_deg.1, directions
    );
    text(&mut canvas, &heading, LEFT - 80, 24, 0.55)?;

    if imgcodecs::imwrite(path, &canvas, &Vector::new())? {
        Ok(())
    } else {
        Err(opencv::Error::new(
            opencv::core::StsError,
            format!("OpenCV could not write {}", path.display()),
        ))
    }
}

/// Ticks and labels of one panel: q1 estimate along x, q2 estimate upwards along y.
fn axes(canvas: &mut Mat, grid: &DeviationGrid, x0: i32, cell: i32, n: i32) -> opencv::Result<()> {
    let panel = cell * n;
    let ticks = [0, n / 2, n - 1];
    for &i in &ticks {
        let off = grid.offsets_deg[i as usize];
        let cx = x0 + i * cell + cell / 2;
        tick(
            canvas,
            Point::new(cx, TOP + panel),
            Point::new(cx, TOP + panel + 5),
        )?;
        let label = format_deg(grid.q_true_deg.0 + off);
        text(
            canvas,
            &label,
            cx - 4 * label.len() as i32,
            TOP + panel + 20,
            0.42,
        )?;
        let cy = TOP + (n - 1 - i) * cell + cell / 2;
        tick(canvas, Point::new(x0 - 5, cy), Point::new(x0, cy))?;
        let label = format_deg(grid.q_true_deg.1 + off);
        text(
            canvas,
            &label,
            x0 - 10 - 8 * label.len() as i32,
            cy + 5,
            0.42,
        )?;
    }
    text(
        canvas,
        "q1 estimate [deg]",
        x0 + panel / 2 - 70,
        TOP + panel + 45,
        0.5,
    )?;
    text(canvas, "q2 estimate [deg]", x0 - 85, TOP - 42, 0.45)
}

fn tick(canvas: &mut Mat, a: Point, b: Point) -> opencv::Result<()> {
    imgproc::line(canvas, a, b, black(), 1, imgproc::LINE_8, 0)
}

fn text(canvas: &mut Mat, s: &str, x: i32, y: i32, size: f64) -> opencv::Result<()> {
    imgproc::put_text(
        canvas,
        s,
        Point::new(x, y),
        FONT,
        size,
        black(),
        1,
        imgproc::LINE_AA,
        false,
    )
}

fn format_deg(v: f64) -> String {
    let s = format!("{v:.1}");
    s.strip_suffix(".0").map(str::to_string).unwrap_or(s)
}

fn format_metres(v: f64) -> String {
    if v == 0.0 || (1e-3..1e3).contains(&v.abs()) {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}
