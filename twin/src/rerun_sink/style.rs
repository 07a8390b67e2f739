//! The Rerun output's static part and styles: coordinates, the config, the drones' shapes,
//! every series' name, colour and width, and the colours (one per drone, used everywhere: 3D,
//! plots, events).

use nalgebra::Vector3;
use quadtwin_blueprints::paths;
use rerun::{
    Boxes3D, Color, LineStrips3D, Points3D, RecordingStream, SeriesLines, SeriesPoints,
    TextDocument, ViewCoordinates,
};

use super::EDGE_ERROR_RED_M;
use super::batch::{EVERY, MEASURED, SinkLayout};
use crate::engine::output::TwinSetup;

/// The twin's predicted angle: light grey and thicker than the measured one, so that where the
/// two part stands out against any drone colour.
pub(crate) fn predicted_color() -> Color {
    Color::from_rgb(215, 215, 215)
}
/// Widths of measured, predicted and desired lines.
pub(crate) const MEASURED_WIDTH: f32 = 1.5;
pub(crate) const PREDICTED_WIDTH: f32 = 3.0;
pub(crate) const DESIRED_WIDTH: f32 = 0.75;
/// The size of the points of a deviation bar (see `events`), ui points.
const DEVIATION_BAR_SIZE: f32 = 5.0;
/// Everything static: coordinates, the config, the drones' shapes and every series' style.
pub(super) fn log_static(
    rec: &RecordingStream,
    layout: &SinkLayout,
    setup: &TwinSetup,
) -> crate::error::Result<()> {
    rec.log_static(paths::WORLD, &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    rec.log_static(
        paths::CONFIG,
        &TextDocument::new(config_markdown(setup)).with_media_type(rerun::MediaType::markdown()),
    )?;
    rec.log_static(
        "world/reference",
        &Points3D::update_fields()
            .with_colors([Color::from_rgb(255, 255, 255)])
            .with_radii([0.03_f32])
            .with_labels(["reference"]),
    )?;
    rec.log_static(
        "world/edges",
        &LineStrips3D::update_fields().with_radii([0.008_f32]),
    )?;
    for (i, (name, &color)) in layout.drones.iter().zip(&layout.drone_colors).enumerate() {
        log_drone_static(rec, name, color, setup.leaders.contains(&i))?;
    }
    if !layout.edge_names.is_empty() {
        rec.log_static(
            paths::FORMATION_DISTANCE,
            &SeriesLines::new()
                .with_names(layout.edge_names.iter().map(|e| e.replace('_', "–")))
                .with_colors((0..layout.edge_names.len()).map(drone_color))
                .with_widths(vec![1.5_f32; layout.edge_names.len()]),
        )?;
    }
    rec.log_static(
        paths::OVERVIEW_NOT_JUDGED,
        &SeriesPoints::new()
            .with_names(["not judged"])
            .with_colors([Color::from_rgb(140, 140, 140)])
            .with_markers([rerun::components::MarkerShape::Square])
            .with_marker_sizes([DEVIATION_BAR_SIZE]),
    )?;
    rec.log_static(
        paths::OVERVIEW_THRESHOLD,
        &SeriesLines::new()
            .with_names(["threshold"])
            .with_colors([threshold_color()])
            .with_widths([2.0_f32]),
    )?;
    Ok(())
}

/// The threshold lines' colour.
fn threshold_color() -> Color {
    Color::from_rgb(230, 60, 60)
}

/// A drone's shape in 3D, its series' styles and its deviation bars' style.
fn log_drone_static(
    rec: &RecordingStream,
    name: &str,
    color: Color,
    leader: bool,
) -> crate::error::Result<()> {
    // X configuration: two 0.30 m diagonals, and a nose along body +x.
    let half_diagonal = 0.15 / std::f32::consts::SQRT_2;
    let arms = [
        vec![
            [-half_diagonal, -half_diagonal, 0.0],
            [half_diagonal, half_diagonal, 0.0],
        ],
        vec![
            [-half_diagonal, half_diagonal, 0.0],
            [half_diagonal, -half_diagonal, 0.0],
        ],
        vec![[0.0_f32, 0.0, 0.0], [0.18, 0.0, 0.0]],
    ];
    let label = if leader {
        format!("{name} (leader)")
    } else {
        name.to_owned()
    };
    rec.log_static(
        format!("world/drones/{name}/body"),
        &Boxes3D::from_half_sizes([[0.05_f32, 0.05, 0.02]])
            .with_colors([color])
            .with_labels([label]),
    )?;
    rec.log_static(
        format!("world/drones/{name}/arms"),
        &LineStrips3D::new(arms)
            .with_colors([color, color, Color::from_rgb(255, 80, 80)])
            .with_radii([0.006_f32]),
    )?;
    rec.log_static(
        paths::trail(name),
        &Points3D::update_fields()
            .with_colors([color])
            .with_radii([0.008_f32]),
    )?;
    rec.log_static(
        format!("world/desired/{name}"),
        &Points3D::update_fields()
            .with_colors([shade(color, 0.55)])
            .with_radii([0.025_f32]),
    )?;
    for group in EVERY.iter().chain(&MEASURED) {
        rec.log_static(group.path(name), &group.style(name, color))?;
    }
    rec.log_static(
        format!("{}/threshold", paths::plot(name, "residual")),
        &SeriesLines::new()
            .with_names(["+threshold", "−threshold"])
            .with_colors([threshold_color(), threshold_color()])
            .with_widths([1.5_f32, 1.5]),
    )?;
    rec.log_static(
        paths::deviation_state(name),
        &SeriesPoints::new()
            .with_names([name])
            .with_colors([color])
            .with_markers([rerun::components::MarkerShape::Square])
            .with_marker_sizes([DEVIATION_BAR_SIZE]),
    )?;
    Ok(())
}

fn config_markdown(setup: &TwinSetup) -> String {
    format!(
        "# Configuration\n\n```toml\n{}\n```\n\n# Formation\n\n```text\n{}\n```\n",
        setup.config_toml.trim_end(),
        setup.formation_report.trim_end()
    )
}

pub(crate) fn series_style(name: String, color: Color) -> SeriesLines {
    SeriesLines::new()
        .with_names([name])
        .with_colors([color])
        .with_widths([1.5_f32])
}

/// A colour per drone (or edge), by index: Tableau 10.
pub(crate) fn drone_color(index: usize) -> Color {
    const PALETTE: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = PALETTE[index % PALETTE.len()];
    Color::from_rgb(r, g, b)
}

/// Lighter (factor > 1, towards white) or darker (factor < 1) version of a colour.
pub(crate) fn shade(color: Color, factor: f32) -> Color {
    let [r, g, b, _] = color.0.to_array();
    let f = |c: u8| -> u8 {
        let c = f32::from(c);
        let v = if factor >= 1.0 {
            c + (255.0 - c) * (factor - 1.0).min(1.0)
        } else {
            c * factor.max(0.0)
        };
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // clamped to 0..=255
        let v = v.round().clamp(0.0, 255.0) as u8;
        v
    };
    Color::from_rgb(f(r), f(g), f(b))
}

/// Green at 0, yellow at half of [`EDGE_ERROR_RED_M`], red from it on.
pub(super) fn edge_color(error_m: f64) -> Color {
    let t = (error_m / EDGE_ERROR_RED_M).clamp(0.0, 1.0);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)] // within 0..=230
    let (r, g) = if t < 0.5 {
        ((230.0 * 2.0 * t).round() as u8, 200)
    } else {
        (230, (200.0 * 2.0 * (1.0 - t)).round() as u8)
    };
    Color::from_rgb(r, g, 40)
}

#[allow(clippy::cast_possible_truncation)] // f32 is what Rerun stores
pub(super) fn f32x3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Rerun's timelines are i64 ns: saturate past year 2262.
pub(crate) fn to_i64_ns(ns: u64) -> i64 {
    i64::try_from(ns).unwrap_or(i64::MAX)
}

#[allow(clippy::cast_possible_truncation)] // flight times are far below 292 years
pub(crate) fn secs_to_ns(t_s: f64) -> i64 {
    (t_s * 1e9).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_colours_go_green_yellow_red() {
        assert_eq!(edge_color(0.0), Color::from_rgb(0, 200, 40));
        assert_eq!(
            edge_color(EDGE_ERROR_RED_M / 2.0),
            Color::from_rgb(230, 200, 40)
        );
        assert_eq!(edge_color(EDGE_ERROR_RED_M), Color::from_rgb(230, 0, 40));
        assert_eq!(edge_color(1.0), Color::from_rgb(230, 0, 40));
    }
}
