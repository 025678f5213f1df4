//! The report's figures as SVG strings (plotters' SVG backend: text stays `<text>`, no fonts
//! or network needed to view them).
//!
//! Long sessions are drawn decimated to the pixel grid: per pixel column the minimum and the
//! maximum are kept, so a one-frame jump still shows. Lines break where frames were not
//! assessed.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::stats::{DirectionStats, Series};
use super::ReportError;

/// Colour of the ellipsoid radius r (classical metric) in every figure.
pub const R_COLOUR: RGBColor = RGBColor(230, 97, 0);
/// Colour of the pseudo-ellipsoid radius l (robust metric) in every figure.
pub const L_COLOUR: RGBColor = RGBColor(60, 90, 200);
/// Colours of q1…q4.
const Q_COLOURS: [RGBColor; 4] = [
    RGBColor(0, 140, 100),
    RGBColor(200, 40, 120),
    RGBColor(110, 110, 110),
    RGBColor(150, 100, 20),
];
const FONT: &str = "sans-serif";

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn plot_err(e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot(e.to_string())
}

/// Connected pieces of a series (split where frames are missing), decimated to about
/// `columns` min/max pairs over `[t0, t1]`.
pub fn segments(series: &Series, t0: f64, t1: f64, columns: usize) -> Vec<Vec<(f64, f64)>> {
    let mut pieces: Vec<&[(f64, u64, f64)]> = Vec::new();
    let mut start = 0;
    for i in 1..=series.len() {
        if i == series.len() || series[i].1 != series[i - 1].1 + 1 {
            if i > start {
                pieces.push(&series[start..i]);
            }
            start = i;
        }
    }
    let width = ((t1 - t0) / columns.max(1) as f64).max(1e-12);
    pieces
        .into_iter()
        .map(|p| {
            let span_columns = (p[p.len() - 1].0 - p[0].0) / width;
            if (p.len() as f64) <= 2.0 * span_columns + 4.0 {
                return p.iter().map(|x| (x.0, x.2)).collect();
            }
            let mut out = Vec::new();
            let mut i = 0;
            while i < p.len() {
                let bin = ((p[i].0 - t0) / width).floor();
                let mut j = i;
                let (mut lo, mut hi) = (i, i);
                while j < p.len() && ((p[j].0 - t0) / width).floor() == bin {
                    if p[j].2 < p[lo].2 {
                        lo = j;
                    }
                    if p[j].2 > p[hi].2 {
                        hi = j;
                    }
                    j += 1;
                }
                let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
                out.push((p[a].0, p[a].2));
                if b != a {
                    out.push((p[b].0, p[b].2));
                }
                i = j;
            }
            out
        })
        .collect()
}

/// A named line of a time-series panel.
pub struct Line<'a> {
    /// Legend text.
    pub label: &'a str,
    /// Colour.
    pub colour: RGBColor,
    /// Data.
    pub series: &'a Series,
    /// A standard deviation per frame, drawn as a band of ±1σ around the line.
    pub band: Option<&'a Series>,
}

/// Ranges covering the lines (with a little headroom); `y_cap` clips the y range from above.
fn ranges(lines: &[Line<'_>], y_floor: Option<f64>, y_cap: Option<f64>) -> (f64, f64, f64, f64) {
    let all = lines.iter().flat_map(|l| l.series.iter());
    let (mut t0, mut t1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in all {
        t0 = t0.min(p.0);
        t1 = t1.max(p.0);
        y0 = y0.min(p.2);
        y1 = y1.max(p.2);
    }
    if t0 > t1 {
        return (0.0, 1.0, 0.0, 1.0);
    }
    if let Some(c) = y_cap {
        y1 = y1.min(c);
    }
    if let Some(f) = y_floor {
        y0 = y0.min(f);
    }
    if t1 - t0 < 1e-9 {
        t1 = t0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.06).max(1e-6);
    (
        t0,
        t1,
        y0 - if y_floor.is_some() { 0.0 } else { pad },
        y1 + pad,
    )
}

/// Axis tick text: up to 4 decimals, no trailing zeros.
fn tick(v: f64) -> String {
    let r = (v * 1e4).round() / 1e4;
    format!("{}", if r == 0.0 { 0.0 } else { r })
}

/// Draws one time-series panel into `area`.
fn time_panel(
    area: &Area<'_>,
    title: &str,
    y_desc: &str,
    lines: &[Line<'_>],
    y_floor: Option<f64>,
    y_cap: Option<f64>,
) -> Result<(), ReportError> {
    let (t0, t1, y0, y1) = ranges(lines, y_floor, y_cap);
    // Title and legend in a strip above the plot, so the legend never hides data.
    let (strip, plot) = area.split_vertically(24);
    strip
        .draw(&Text::new(title.to_string(), (64, 5), (FONT, 14)))
        .map_err(plot_err)?;
    let mut x = strip.dim_in_pixel().0 as i32 - 16;
    for line in lines.iter().rev() {
        let w = 6 * line.label.chars().count() as i32 + 8;
        x -= w;
        strip
            .draw(&Text::new(line.label.to_string(), (x, 6), (FONT, 12)))
            .map_err(plot_err)?;
        strip
            .draw(&PathElement::new(
                vec![(x - 24, 12), (x - 6, 12)],
                line.colour.stroke_width(3),
            ))
            .map_err(plot_err)?;
        x -= 36;
    }
    let mut chart = ChartBuilder::on(&plot)
        .margin(4)
        .margin_right(14)
        .x_label_area_size(34)
        .y_label_area_size(62)
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(y_desc)
        .x_labels(8)
        .y_labels(6)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .draw()
        .map_err(plot_err)?;
    let columns = plot.dim_in_pixel().0 as usize;
    // Bands first, under the lines: value ± σ joined by frame, a polygon per unbroken run.
    for line in lines {
        let Some(band) = line.band else { continue };
        let sigma: std::collections::HashMap<u64, f64> =
            band.iter().map(|&(_, f, s)| (f, s)).collect();
        let (mut upper, mut lower): (Series, Series) = (Vec::new(), Vec::new());
        for &(t, f, v) in line.series.iter() {
            if let Some(s) = sigma.get(&f).filter(|s| s.is_finite()) {
                upper.push((t, f, (v + s).clamp(y0, y1)));
                lower.push((t, f, (v - s).clamp(y0, y1)));
            }
        }
        let fill = line.colour.mix(0.18).filled();
        for (up, low) in segments(&upper, t0, t1, columns)
            .into_iter()
            .zip(segments(&lower, t0, t1, columns))
        {
            let polygon: Vec<(f64, f64)> = up.into_iter().chain(low.into_iter().rev()).collect();
            if polygon.len() >= 3 {
                chart
                    .draw_series(std::iter::once(Polygon::new(polygon, fill)))
                    .map_err(plot_err)?;
            }
        }
    }
    let mut any = false;
    for line in lines {
        let colour = line.colour;
        for seg in segments(line.series, t0, t1, columns) {
            let seg: Vec<(f64, f64)> = seg.into_iter().map(|(t, v)| (t, v.min(y1))).collect();
            any = true;
            if seg.len() == 1 {
                chart
                    .draw_series(seg.iter().map(|p| Circle::new(*p, 2, colour.filled())))
                    .map_err(plot_err)?;
            } else {
                chart
                    .draw_series(LineSeries::new(seg, colour.stroke_width(2)))
                    .map_err(plot_err)?;
            }
        }
    }
    if !any {
        plot.draw(&Text::new(
            "no assessed frame",
            (
                plot.dim_in_pixel().0 as i32 / 2 - 50,
                plot.dim_in_pixel().1 as i32 / 2,
            ),
            (FONT, 14),
        ))
        .map_err(plot_err)?;
    }
    Ok(())
}

fn svg(
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<(), ReportError>,
) -> Result<String, ReportError> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        draw(&root)?;
        root.present().map_err(plot_err)?;
    }
    Ok(out)
}

/// Joint angles q1…q4 over time (deg).
pub fn angles(side: &str, q: &[(String, Series)]) -> Result<String, ReportError> {
    let lines: Vec<Line<'_>> = q
        .iter()
        .zip(Q_COLOURS)
        .map(|((name, s), colour)| Line {
            label: name,
            colour,
            series: s,
            band: None,
        })
        .collect();
    svg((1100, 300), |root| {
        time_panel(
            root,
            &format!("{side} arm: joint angles"),
            "angle [deg]",
            &lines,
            None,
            None,
        )
    })
}

/// Per-direction series of one arm.
pub struct DirectionSeries<'a> {
    /// Label and hour text.
    pub title: String,
    /// r (m/rad).
    pub r: &'a Series,
    /// l (m/rad).
    pub l: &'a Series,
    /// δr (deg).
    pub dr: &'a Series,
    /// δl (deg).
    pub dl: &'a Series,
    /// σ of r (m/rad), when the log has it (the dense fit).
    pub sigma_r: Option<&'a Series>,
    /// σ of l (m/rad).
    pub sigma_l: Option<&'a Series>,
    /// Statistics (for the δ axis clip).
    pub stats: &'a DirectionStats,
}

/// Per direction: r and l (left), δr and δl (right) over time.
pub fn radii(dirs: &[DirectionSeries<'_>]) -> Result<String, ReportError> {
    let rows = dirs.len().max(1);
    svg((1100, 210 * rows as u32), |root| {
        let areas = root.split_evenly((rows, 2));
        for (k, d) in dirs.iter().enumerate() {
            time_panel(
                &areas[2 * k],
                &format!("{}: radius", d.title),
                "radius [m/rad]",
                &[
                    Line {
                        label: "r ellipsoid",
                        colour: R_COLOUR,
                        series: d.r,
                        band: d.sigma_r,
                    },
                    Line {
                        label: "l pseudo-ellipsoid",
                        colour: L_COLOUR,
                        series: d.l,
                        band: d.sigma_l,
                    },
                ],
                Some(0.0),
                None,
            )?;
            // δr explodes where r → 0: clip the axis so δl stays readable.
            let cap = match (d.stats.delta_r_deg, d.stats.delta_l_deg) {
                (Some(r), Some(l)) => Some((r.p95 * 1.5).max(l.max * 1.2)),
                _ => None,
            };
            time_panel(
                &areas[2 * k + 1],
                &format!("{}: joint motion δ", d.title),
                "δ [deg]",
                &[
                    Line {
                        label: "δr",
                        colour: R_COLOUR,
                        series: d.dr,
                        band: None,
                    },
                    Line {
                        label: "δl",
                        colour: L_COLOUR,
                        series: d.dl,
                        band: None,
                    },
                ],
                Some(0.0),
                cap,
            )?;
        }
        Ok(())
    })
}

/// Per direction: frame-to-frame change |Δr| and |Δl| over time.
pub fn stability(dirs: &[(String, Series, Series)]) -> Result<String, ReportError> {
    let cols = 2;
    let rows = dirs.len().div_ceil(cols).max(1);
    svg((1100, 200 * rows as u32), |root| {
        let areas = root.split_evenly((rows, cols));
        for ((title, r, l), area) in dirs.iter().zip(areas.iter()) {
            time_panel(
                area,
                &format!("{title}: change per frame"),
                "|Δ| [m/rad]",
                &[
                    Line {
                        label: "|Δr|",
                        colour: R_COLOUR,
                        series: r,
                        band: None,
                    },
                    Line {
                        label: "|Δl|",
                        colour: L_COLOUR,
                        series: l,
                        band: None,
                    },
                ],
                Some(0.0),
                None,
            )?;
        }
        Ok(())
    })
}

/// A "nice" step for about `n` ticks over `[0, max]`.
fn nice_step(max: f64, n: f64) -> f64 {
    let raw = (max / n).max(1e-9);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    }
}

/// Plot coordinates of radius `rho` at clock hour `h` (12 up = forward, 3 right = the
/// subject's right, view from above).
fn clock_xy(h: f64, rho: f64) -> (f64, f64) {
    let a = std::f64::consts::FRAC_PI_2 - h * std::f64::consts::PI / 6.0;
    (rho * a.cos(), rho * a.sin())
}

/// The polar "clock": median r and l per clock direction with interquartile bands.
pub fn clock(side: &str, dirs: &[DirectionStats]) -> Result<String, ReportError> {
    clock_scaled(side, dirs, None)
}

/// The largest radius a clock of `dirs` shows (the upper quartiles), for a shared scale.
pub fn clock_extent(dirs: &[DirectionStats]) -> f64 {
    dirs.iter()
        .filter(|d| d.hour.is_some())
        .flat_map(|d| [d.r.map(|s| s.q3), d.l.map(|s| s.q3)])
        .flatten()
        .fold(0.0f64, f64::max)
}

/// [`clock`] with the radial axis reaching at least `extent` (m/rad), so that several
/// sessions' clocks share one scale.
pub fn clock_scaled(
    side: &str,
    dirs: &[DirectionStats],
    extent: Option<f64>,
) -> Result<String, ReportError> {
    let mut hd: Vec<&DirectionStats> = dirs
        .iter()
        .filter(|d| d.hour.is_some() && d.r.is_some() && d.l.is_some())
        .collect();
    hd.sort_by(|a, b| {
        a.hour
            .partial_cmp(&b.hour)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let rmax = clock_extent(dirs).max(extent.unwrap_or(0.0));
    let rmax = if rmax > 0.0 { rmax } else { 1.0 };
    let step = nice_step(rmax, 4.0);
    let outer = (rmax / step).ceil() * step;
    let lim = outer * 1.22;
    svg((560, 600), |root| {
        let (top, body) = root.split_vertically(50);
        top.draw(&Text::new(
            format!("{side} arm: manipulability per direction (view from above)"),
            (10, 8),
            (FONT, 16),
        ))
        .map_err(plot_err)?;
        top.draw(&Text::new(
            "median and interquartile band; farther out = easier to move the hand that way",
            (10, 30),
            (FONT, 12).into_font().color(&RGBColor(90, 90, 90)),
        ))
        .map_err(plot_err)?;
        let mut chart = ChartBuilder::on(&body)
            .margin(6)
            .build_cartesian_2d(-lim..lim, -lim..lim)
            .map_err(plot_err)?;
        let grey = RGBColor(200, 200, 200);
        let ring = |rho: f64| -> Vec<(f64, f64)> {
            (0..=120).map(|k| clock_xy(k as f64 * 0.1, rho)).collect()
        };
        let mut rho = step;
        while rho <= outer + 1e-12 {
            chart
                .draw_series(std::iter::once(PathElement::new(ring(rho), grey)))
                .map_err(plot_err)?;
            let (x, y) = clock_xy(1.5, rho);
            let unit = if rho + step > outer + 1e-12 {
                " m/rad"
            } else {
                ""
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{}{unit}", tick(rho)),
                    (x, y),
                    (FONT, 11).into_font().color(&RGBColor(110, 110, 110)),
                )))
                .map_err(plot_err)?;
            rho += step;
        }
        for h in 1..=12 {
            let h = h as f64;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, 0.0), clock_xy(h, outer)],
                    grey,
                )))
                .map_err(plot_err)?;
            let (x, y) = clock_xy(h, outer * 1.1);
            let label = match h as i64 {
                12 => "12 forward".to_string(),
                3 => "3 right".to_string(),
                6 => "6 body".to_string(),
                9 => "9 left".to_string(),
                k => k.to_string(),
            };
            let style = (FONT, 13).into_font().into_text_style(&body).pos(
                plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ),
            );
            chart
                .draw_series(std::iter::once(Text::new(label, (x, y), style)))
                .map_err(plot_err)?;
        }
        for (colour, name, pick) in [
            (R_COLOUR, "r (ellipsoid)", 0usize),
            (L_COLOUR, "l (pseudo-ellipsoid)", 1usize),
        ] {
            let get = |d: &DirectionStats| if pick == 0 { d.r } else { d.l };
            let q1: Vec<(f64, f64)> = hd
                .iter()
                .map(|d| clock_xy(d.hour.unwrap_or(0.0), get(d).map_or(0.0, |s| s.q1)))
                .collect();
            let q3: Vec<(f64, f64)> = hd
                .iter()
                .map(|d| clock_xy(d.hour.unwrap_or(0.0), get(d).map_or(0.0, |s| s.q3)))
                .collect();
            let med: Vec<(f64, f64)> = hd
                .iter()
                .map(|d| clock_xy(d.hour.unwrap_or(0.0), get(d).map_or(0.0, |s| s.median)))
                .collect();
            if hd.len() >= 2 {
                let band: Vec<(f64, f64)> = q1.iter().chain(q3.iter().rev()).copied().collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(band, colour.mix(0.18))))
                    .map_err(plot_err)?;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        med.clone(),
                        colour.stroke_width(3),
                    )))
                    .map_err(plot_err)?
                    .label(name)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
                    });
            }
            chart
                .draw_series(med.iter().map(|p| Circle::new(*p, 4, colour.filled())))
                .map_err(plot_err)?;
        }
        if hd.is_empty() {
            body.draw(&Text::new(
                "no assessed frame in a clock direction",
                (150, 270),
                (FONT, 14),
            ))
            .map_err(plot_err)?;
        } else if hd.len() >= 2 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(180, 180, 180))
                .label_font((FONT, 12))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(plot_err)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_spikes_and_breaks_at_gaps() {
        // 10,000 frames, one spike, a gap of missing frames in the middle.
        let s: Series = (0..10_000u64)
            .filter(|k| !(4000..4010).contains(k))
            .map(|k| (k as f64 / 30.0, k, if k == 7777 { 5.0 } else { 1.0 }))
            .collect();
        let segs = segments(&s, 0.0, 10_000.0 / 30.0, 500);
        assert_eq!(segs.len(), 2, "split at the gap");
        let n: usize = segs.iter().map(Vec::len).sum();
        assert!(n <= 2 * 500 + 8, "decimated to the pixel grid: {n}");
        assert!(segs[1].iter().any(|p| p.1 == 5.0), "the spike survives");
    }

    #[test]
    fn radius_bands_are_drawn_where_the_log_has_sigma() {
        let r: Series = (0..50u64).map(|k| (k as f64, k, 0.3)).collect();
        let l: Series = (0..50u64).map(|k| (k as f64, k, 0.2)).collect();
        let sigma: Series = (0..50u64).map(|k| (k as f64, k, 0.01)).collect();
        let stats = DirectionStats {
            label: "h3".into(),
            hour: Some(3.0),
            r: None,
            l: None,
            delta_r_deg: None,
            delta_l_deg: None,
            delta_r_infinite: 0,
            r_change: None,
            l_change: None,
            delta_difference_median_deg: None,
        };
        let dir = DirectionSeries {
            title: "3 o'clock".into(),
            r: &r,
            l: &l,
            dr: &r,
            dl: &l,
            sigma_r: Some(&sigma),
            sigma_l: Some(&sigma),
            stats: &stats,
        };
        let with = radii(std::slice::from_ref(&dir)).unwrap();
        let without = radii(&[DirectionSeries {
            sigma_r: None,
            sigma_l: None,
            ..dir
        }])
        .unwrap();
        assert_eq!(with.matches("<polygon").count(), 2, "one band per radius");
        assert_eq!(without.matches("<polygon").count(), 0);
    }

    #[test]
    fn figures_are_svg_with_text() {
        let s: Series = (0..100u64).map(|k| (k as f64, k, k as f64)).collect();
        let svg = angles("right", &[("q1 abduction".into(), s)]).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("q1 abduction") && svg.contains("time [s]")
        );
    }
}
