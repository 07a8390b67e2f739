//! Line plots as SVG text, with `plotters`' SVG backend (text as SVG `<text>`, no fonts needed).

use plotters::prelude::*;

/// Most points drawn per line (every k-th sample beyond): the SVG stays small.
const MAX_POINTS: usize = 1500;

/// One line of a plot.
pub(super) struct Line {
    pub name: String,
    pub color: RGBColor,
    pub width: u32,
    pub points: Vec<(f64, f64)>,
}

/// A plot: its title, y-axis label, lines and horizontal guides (value, colour).
pub(super) struct Plot<'a> {
    pub title: &'a str,
    pub y_label: &'a str,
    pub lines: Vec<Line>,
    pub guides: Vec<(f64, RGBColor)>,
}

impl Plot<'_> {
    /// The plot as an `<svg>` element of `width` × `height` pixels.
    pub(super) fn svg(&self, width: u32, height: u32) -> crate::error::Result<String> {
        let xs = self.lines.iter().flat_map(|l| l.points.iter().map(|p| p.0));
        let (x0, x1) = span(xs).unwrap_or((0.0, 1.0));
        let ys = self
            .lines
            .iter()
            .flat_map(|l| l.points.iter().map(|p| p.1))
            .chain(self.guides.iter().map(|g| g.0));
        let (y0, y1) = span(ys).unwrap_or((-1.0, 1.0));
        let pad = 0.08 * (y1 - y0).max(1e-6);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };

        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_error)?;
            let mut chart = ChartBuilder::on(&root)
                .caption(self.title, ("sans-serif", 15))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(48)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .x_desc("flight time, s")
                .y_desc(self.y_label)
                .light_line_style(RGBColor(240, 240, 240))
                .draw()
                .map_err(plot_error)?;
            for &(y, color) in &self.guides {
                chart
                    .draw_series(LineSeries::new([(x0, y), (x1, y)], color.stroke_width(1)))
                    .map_err(plot_error)?;
            }
            for line in &self.lines {
                let color = line.color;
                chart
                    .draw_series(LineSeries::new(
                        thin(&line.points),
                        color.stroke_width(line.width),
                    ))
                    .map_err(plot_error)?
                    .label(line.name.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
                    });
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(180, 180, 180))
                .draw()
                .map_err(plot_error)?;
            root.present().map_err(plot_error)?;
        }
        Ok(out)
    }
}

fn plot_error(e: impl std::fmt::Display) -> crate::TwinError {
    crate::TwinError::Plot(e.to_string())
}

/// (min, max) of the finite values, if any.
fn span(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// At most [`MAX_POINTS`] of the points, evenly spaced, the last one kept.
fn thin(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let step = points.len().div_ceil(MAX_POINTS).max(1);
    let mut out: Vec<(f64, f64)> = points.iter().step_by(step).copied().collect();
    if let (Some(&last), Some(&kept)) = (points.last(), out.last())
        && last != kept
    {
        out.push(last);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plot_is_an_svg_with_its_lines_and_legend() {
        let plot = Plot {
            title: "uav1 pitch",
            y_label: "°",
            lines: vec![Line {
                name: "measured".into(),
                color: RGBColor(31, 119, 180),
                width: 2,
                points: (0..5000)
                    .map(|k| (f64::from(k) / 100.0, f64::from(k % 7)))
                    .collect(),
            }],
            guides: vec![(1.5, RGBColor(230, 60, 60))],
        };
        let svg = match plot.svg(600, 200) {
            Ok(svg) => svg,
            Err(e) => panic!("{e}"),
        };
        assert!(svg.starts_with("<svg"), "{}", &svg[..80.min(svg.len())]);
        assert!(svg.contains("measured") && svg.contains("uav1 pitch"));
        assert!(
            svg.matches("<polyline").count() >= 2,
            "the line and the guide"
        );
    }

    #[test]
    fn thinning_keeps_the_ends() {
        let points: Vec<(f64, f64)> = (0..4001).map(|k| (f64::from(k), 0.0)).collect();
        let thinned = thin(&points);
        assert!(thinned.len() <= MAX_POINTS + 1);
        assert_eq!(thinned.first(), points.first());
        assert_eq!(thinned.last(), points.last());
    }
}
