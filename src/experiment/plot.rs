//! The noise-sweep figure: mean |δ − ‖Δq‖| against the injected pixel noise, one panel per
//! capture, r and l in the report's colours.

use plotters::prelude::*;

use crate::report::plots::{L_COLOUR, R_COLOUR};

use super::CaptureResult;

const FONT: &str = "sans-serif";

/// The sweep of every capture as one SVG (panels side by side); `titles` names the panels.
pub fn sweep_svg(captures: &[CaptureResult], titles: &[String]) -> Result<String, String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let n = captures.len().max(1) as u32;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (460 * n, 360)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        for (panel, (c, title)) in root
            .split_evenly((1, n as usize))
            .iter()
            .zip(captures.iter().zip(titles))
        {
            let pts = |f: fn(&super::SweepPoint) -> Option<f64>| -> Vec<(f64, f64)> {
                c.sweep
                    .iter()
                    .filter_map(|p| Some((p.pixel_sigma, f(p)?)))
                    .collect()
            };
            let r = pts(|p| p.mae_r_deg);
            let l = pts(|p| p.mae_l_deg);
            let x1 = c
                .sweep
                .iter()
                .map(|p| p.pixel_sigma)
                .fold(0.0, f64::max)
                .max(1.0);
            let y1 = r.iter().chain(&l).map(|p| p.1).fold(0.0, f64::max).max(0.5) * 1.1;
            let mut chart = ChartBuilder::on(panel)
                .caption(title, (FONT, 15))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(52)
                .build_cartesian_2d(0.0..x1, 0.0..y1)
                .map_err(|x| e(&x))?;
            chart
                .configure_mesh()
                .x_desc("pixel noise σ [px]")
                .y_desc("mean |δ − ‖Δq‖| [deg]")
                .label_style((FONT, 12))
                .axis_desc_style((FONT, 13))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|x| e(&x))?;
            for (data, colour, label) in [
                (r, R_COLOUR, "δr = d/r (ellipsoid)"),
                (l, L_COLOUR, "δl = d/l (pseudo-ellipsoid)"),
            ] {
                chart
                    .draw_series(LineSeries::new(data.clone(), colour.stroke_width(2)))
                    .map_err(|x| e(&x))?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
                    });
                chart
                    .draw_series(data.iter().map(|p| Circle::new(*p, 3, colour.filled())))
                    .map_err(|x| e(&x))?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(200, 200, 200))
                .label_font((FONT, 12))
                .draw()
                .map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))?;
    }
    Ok(out)
}
