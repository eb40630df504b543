//! PNG plots: line plots (stress–strain curves) and maps of an element field in the X–Z
//! plane (averaged through the Y thickness), drawn with plotters' bitmap backend.
//!
//! Text uses the DejaVu Sans font embedded in the binary (`assets/fonts`, free licence in
//! `LICENSE-DejaVu.txt`), registered once as plotters' `sans-serif`, so no system fonts
//! are needed. Each PNG is drawn to a temporary file beside the target and renamed, so a
//! failed plot leaves any previous one intact.

mod charts;
mod map;

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use thiserror::Error;

/// DejaVu Sans (Bitstream Vera licence, see `assets/fonts/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// The family name the font is registered under; plotters' default for text.
pub(super) const FAMILY: &str = "sans-serif";

/// Errors drawing a plot; each names the file.
#[derive(Debug, Error)]
pub enum PlotError {
    #[error("{path}: cannot draw the plot: {message}")]
    Draw { path: String, message: String },
    #[error("{path}: nothing to plot: {message}")]
    Invalid { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// One curve of a line plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// Line colours, in order (Tableau 10).
pub(super) const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A 1000 × 700 line plot of `series` with labelled axes, a grid and, for more than one
/// series, a legend. Ranges cover all finite points with a margin; empty or constant data
/// get a unit or relative range instead.
pub use charts::{
    Band, CLUSTER_NAMES, Labelled, cluster_colour, cluster_projection, line_plot,
    line_plot_with_band, scatter_plot, stress_strain_plot,
};
pub use map::field_map_xz;

/// The values' range widened by 5 % on each side; see [`padded_range_exact`] for empty and
/// constant data.
pub(super) fn padded_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let r = padded_range_exact(values);
    let pad = 0.05 * (r.end - r.start);
    r.start - pad..r.end + pad
}

/// The values' min..max; `0..1` when there are none, and a range around the value (±5 % of
/// it, or ±1 for zero) when they are all equal.
pub(super) fn padded_range_exact(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo <= hi) {
        return 0.0..1.0;
    }
    if hi - lo > 1e-12 * lo.abs().max(hi.abs()) && (hi - lo).is_finite() {
        return lo..hi;
    }
    let half = if lo == 0.0 { 1.0 } else { 0.05 * lo.abs() };
    lo - half..hi + half
}

/// Draws with `draw` on a `size` bitmap written to a temporary file beside `path`, then
/// renames it to `path`.
pub(super) fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<(), DrawError>,
) -> Result<(), PlotError> {
    let name = path.display().to_string();
    let draw_error = |e: DrawError| PlotError::Draw {
        path: name.clone(),
        message: e.0,
    };
    register_embedded_font().map_err(&draw_error)?;
    let tmp = temporary_path(path);
    if let Some(dir) = tmp.parent() {
        std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
            path: name.clone(),
            source,
        })?;
    }
    let result = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(text)?;
        draw(&root)?;
        root.present().map_err(text)
    })();
    let result = result.map_err(&draw_error).and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|source| PlotError::Io {
            path: name.clone(),
            source,
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `dir/.name.<pid>.tmp.png`: the encoder picks the format from the extension.
fn temporary_path(path: &Path) -> PathBuf {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "plot".into());
    dir.join(format!(".{name}.{}.tmp.png", std::process::id()))
}

/// Registers the embedded font as `sans-serif` (once per process).
fn register_embedded_font() -> Result<(), DrawError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(DrawError(
            "the embedded DejaVu Sans font could not be loaded".into(),
        ))
    }
}

/// The 2-D chart of the line and scatter plots: caption, labelled axes and grid.
pub(super) fn axes<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    (x_label, y_label): (&str, &str),
    x_range: &Range<f64>,
    y_range: &Range<f64>,
) -> Result<
    ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    DrawError,
> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FAMILY, 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(x_range.clone(), y_range.clone())
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 20))
        .draw()
        .map_err(text)?;
    Ok(chart)
}

/// The legend box of the line, scatter and projection plots.
pub(super) fn legend<'a, 'b: 'a>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    font_size: u32,
    position: SeriesLabelPosition,
) -> Result<(), DrawError> {
    chart
        .configure_series_labels()
        .label_font((FAMILY, font_size))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(text)
}

/// A drawing backend's error, as its text (plotters' errors are generic over the backend).
#[derive(Debug)]
pub(super) struct DrawError(String);

impl std::fmt::Display for DrawError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Any displayable drawing error as a [`DrawError`].
pub(super) fn text(e: impl std::fmt::Display) -> DrawError {
    DrawError(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::charts::marker_of;
    use super::map::{convex_hull, inside_convex, pixel_span, viridis};
    use super::*;
    use nalgebra::Vector3;

    fn png_size(path: &Path) -> u64 {
        let bytes = std::fs::read(path).expect("png exists");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
        bytes.len() as u64
    }

    #[test]
    fn scatter_plots_tell_apart_up_to_thirty_points() {
        let markers: std::collections::HashSet<_> = (0..30).map(marker_of).collect();
        assert_eq!(markers.len(), 30);
        let dir = tempfile::tempdir().expect("temp dir");
        let points: Vec<Labelled> = (0..25)
            .map(|i| Labelled {
                label: format!("variant {i}"),
                x: 10.0 + i as f64,
                y: (i as f64 * 0.7).sin().abs() * 5.0,
            })
            .collect();
        let path = dir.path().join("pareto.png");
        scatter_plot(
            &path,
            "25 variants",
            "wall (s)",
            "error (%)",
            &points,
            Some(("floor", 1.0)),
        )
        .expect("plot");
        assert!(png_size(&path) > 10_000);
    }

    #[test]
    fn line_plots_including_degenerate_ones() {
        let dir = tempfile::tempdir().expect("temp dir");
        let a = Series {
            label: "sin".into(),
            points: (0..100)
                .map(|i| (i as f64 * 0.01, (i as f64 * 0.1).sin()))
                .collect(),
        };
        let b = Series {
            label: "cos".into(),
            points: (0..100)
                .map(|i| (i as f64 * 0.01, (i as f64 * 0.1).cos()))
                .collect(),
        };
        let path = dir.path().join("two.png");
        line_plot(&path, "two curves", "strain", "stress (MPa)", &[a, b]).expect("plot");
        assert!(png_size(&path) > 10_000);
        let flat = Series {
            label: "flat".into(),
            points: vec![(1.0, 2.0); 5],
        };
        let zero = Series {
            label: "zero".into(),
            points: vec![(0.0, 0.0), (0.0, f64::NAN)],
        };
        let empty = Series {
            label: "empty".into(),
            points: vec![],
        };
        for (i, s) in [vec![flat], vec![zero], vec![empty], vec![]]
            .iter()
            .enumerate()
        {
            let path = dir.path().join(format!("degenerate{i}.png"));
            line_plot(&path, "degenerate", "x", "y", s).expect("degenerate plot");
            assert!(png_size(&path) > 1_000);
        }
    }

    #[test]
    fn field_map_of_a_notched_bar() {
        let dir = tempfile::tempdir().expect("temp dir");
        let mesh = crate::fe::generate::NotchedBar::paper(20, 1, 8)
            .mesh()
            .expect("mesh");
        let values: Vec<f64> = (0..mesh.element_count())
            .map(|e| {
                let c = mesh.tets[e]
                    .iter()
                    .map(|&n| mesh.nodes[n as usize])
                    .sum::<Vector3<f64>>()
                    / 4.0;
                c.x * 1e3 + c.z * 1e3
            })
            .collect();
        let path = dir.path().join("maps").join("map.png");
        field_map_xz(
            &path,
            "x + z",
            "x + z (mm)",
            &mesh.nodes,
            &mesh.tets,
            &values,
            None,
        )
        .expect("map");
        assert!(png_size(&path) > 20_000);
        let constant = vec![0.5; mesh.element_count()];
        let path = dir.path().join("constant.png");
        field_map_xz(
            &path,
            "constant",
            "c",
            &mesh.nodes,
            &mesh.tets,
            &constant,
            Some((0.0, 1.0)),
        )
        .expect("map");
        assert!(png_size(&path) > 5_000);
        // Bad input is an error naming the file, not a panic.
        let err = field_map_xz(&path, "t", "c", &mesh.nodes, &mesh.tets, &values[1..], None)
            .expect_err("length mismatch");
        assert!(err.to_string().contains("constant.png"));
    }

    #[test]
    fn hull_and_raster_helpers() {
        let hull = convex_hull([(0.0, 0.0), (1.0, 0.0), (0.2, 0.2), (0.0, 1.0)]);
        assert_eq!(hull.len(), 3);
        assert!(inside_convex(&hull, (0.2, 0.2)));
        assert!(!inside_convex(&hull, (0.8, 0.8)));
        assert_eq!(
            convex_hull([(0.0, 0.0), (1.0, 1.0), (2.0, 2.0), (1.0, 1.0)]).len(),
            2
        );
        assert_eq!(pixel_span(0.2, 2.7, 10), 0..3);
        assert_eq!(pixel_span(-5.0, -1.0, 10), 0..0);
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), RGBColor(68, 1, 84));
        assert_eq!(padded_range_exact([3.0, 3.0].into_iter()), 2.85..3.15);
    }
}
