//! Line charts as SVG or PNG files (chosen by the file's extension), drawn with `plotters` and
//! the DejaVu Sans font compiled in, so a plot looks the same on every machine.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};

/// One named curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points in drawing order; a non-finite point breaks the line.
    pub points: Vec<(f64, f64)>,
    /// Draw markers at the points as well as the line.
    pub markers: bool,
    /// Dashed line (for reference curves: published values, limits).
    pub dashed: bool,
    /// Palette index, to pair curves (default: the series' position).
    pub colour: Option<usize>,
}

impl Series {
    /// A plain line.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            markers: false,
            dashed: false,
            colour: None,
        }
    }
}

/// One chart: axes, labels and curves.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Chart {
    /// Caption above the chart.
    pub title: String,
    /// Label of the x axis, with its unit.
    pub x_label: String,
    /// Label of the y axis, with its unit.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
}

/// The file types a plot can be written as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlotKind {
    /// Scalable vector graphics.
    Svg,
    /// Portable network graphics.
    Png,
}

impl PlotKind {
    /// The kind a path's extension asks for; `option` names the command-line option in the error.
    pub fn of(option: &'static str, path: &Path) -> Result<Self> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("svg") => Ok(Self::Svg),
            Some("png") => Ok(Self::Png),
            _ => Err(Error::Option {
                option,
                reason: format!("'{}': a plot file must end in .svg or .png", path.display()),
            }),
        }
        .and_then(|kind| {
            // Refused before the work, not after: a folder that is not there.
            match path.parent().filter(|d| !d.as_os_str().is_empty()) {
                Some(dir) if !dir.is_dir() => Err(Error::Option {
                    option,
                    reason: format!("{}: no folder {}", path.display(), dir.display()),
                }),
                _ => {
                    // Writable? Asked before the work, so a flight is not lost to a bad path.
                    let existed = path.exists();
                    std::fs::OpenOptions::new()
                        .append(true)
                        .create(true)
                        .open(path)
                        .map_err(|source| Error::Option {
                            option,
                            reason: format!("{}: {source}", path.display()),
                        })?;
                    if !existed {
                        let _ = std::fs::remove_file(path);
                    }
                    Ok(kind)
                }
            }
        })
    }
}

const FONT: &str = "sans-serif";
const SIZE_PX: (u32, u32) = (960, 640);
/// A palette that stays distinct in print and for the colour-blind (Okabe-Ito).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
    RGBColor(240, 228, 66),
];

fn register_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Plot("the built-in font could not be loaded".into()))
    }
}

/// The range the axis shows: the data's span with 4 % air, never empty.
fn span(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return None;
    }
    let pad = if hi > lo {
        0.04 * (hi - lo)
    } else {
        lo.abs().max(1.0) * 0.05
    };
    Some((lo - pad, hi + pad))
}

/// The corner of the plot with the fewest points near it, for the legend.
fn emptiest_corner(chart: &Chart, x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    let mut count = [0usize; 4];
    for &(px, py) in chart.series.iter().flat_map(|s| &s.points) {
        let (u, v) = ((px - x.0) / (x.1 - x.0), (py - y.0) / (y.1 - y.0));
        if !(u.is_finite() && v.is_finite()) {
            continue;
        }
        let near = |cu: f64, cv: f64| (u - cu).abs() < 0.45 && (v - cv).abs() < 0.45;
        for (k, (cu, cv)) in [(0.0, 1.0), (1.0, 1.0), (0.0, 0.0), (1.0, 0.0)]
            .iter()
            .enumerate()
        {
            if near(*cu, *cv) {
                count[k] += 1;
            }
        }
    }
    let corners = [
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::LowerLeft,
        SeriesLabelPosition::LowerRight,
    ];
    let best = (0..4).min_by_key(|&k| count[k]).unwrap_or(3);
    corners[best].clone()
}

fn draw<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, charts: &[Chart]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| Error::Plot(e.to_string());
    area.fill(&WHITE).map_err(err)?;
    let panels = area.split_evenly((charts.len().max(1), 1));
    for (chart, panel) in charts.iter().zip(&panels) {
        let xs = chart
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0));
        let ys = chart
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1));
        // A chart with nothing to draw (no cell that can lift) is still drawn, empty, and says
        // so: the file asked for is always written.
        let (x, y, caption) = match (span(xs), span(ys)) {
            (Some(x), Some(y)) => (x, y, chart.title.clone()),
            _ => (
                (0.0, 1.0),
                (0.0, 1.0),
                format!("{} (no finite points to draw)", chart.title),
            ),
        };
        let mut ctx = ChartBuilder::on(panel)
            .caption(&caption, (FONT, 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(err)?;
        ctx.configure_mesh()
            .x_desc(&chart.x_label)
            .y_desc(&chart.y_label)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        for (i, s) in chart.series.iter().enumerate() {
            let k = s.colour.unwrap_or(i);
            let colour = PALETTE[k % PALETTE.len()];
            // Past the palette, the colours repeat dashed.
            let dashed = s.dashed || (k / PALETTE.len()) % 2 == 1;
            let style = colour.stroke_width(2);
            // Each run of finite points is one polyline.
            let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
            for &p in &s.points {
                if p.0.is_finite() && p.1.is_finite() {
                    if let Some(r) = runs.last_mut() {
                        r.push(p);
                    }
                } else if runs.last().is_some_and(|r| !r.is_empty()) {
                    runs.push(Vec::new());
                }
            }
            let mut first = true;
            for run in runs.into_iter().filter(|r| !r.is_empty()) {
                let drawn = if dashed {
                    ctx.draw_series(DashedLineSeries::new(run.clone(), 8, 5, style))
                        .map_err(err)?
                } else {
                    ctx.draw_series(LineSeries::new(run.clone(), style))
                        .map_err(err)?
                };
                if first {
                    drawn.label(&s.name).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                    });
                    first = false;
                }
                if s.markers {
                    ctx.draw_series(run.iter().map(|&p| Circle::new(p, 4, colour.filled())))
                        .map_err(err)?;
                }
            }
        }
        if chart.series.len() > 1 {
            ctx.configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 14))
                .position(emptiest_corner(chart, x, y))
                .draw()
                .map_err(err)?;
        }
    }
    area.present().map_err(err)?;
    Ok(())
}

/// Writes charts stacked top to bottom into one file, SVG or PNG by its extension.
pub fn write(option: &'static str, path: &Path, charts: &[Chart]) -> Result<()> {
    let kind = PlotKind::of(option, path)?;
    register_font()?;
    let size = (
        SIZE_PX.0,
        SIZE_PX.1 * charts.len().max(1) as u32 / 2 + SIZE_PX.1 / 2,
    );
    let io = |reason: String| Error::Io {
        path: PathBuf::from(path),
        source: std::io::Error::other(reason),
    };
    // The file opened here first, so that a write error is the system's, in words; a drawing
    // that fails after that leaves no file behind.
    std::fs::File::create(path).map_err(|source| Error::Io {
        path: PathBuf::from(path),
        source,
    })?;
    match kind {
        PlotKind::Svg => draw(&SVGBackend::new(path, size).into_drawing_area(), charts),
        PlotKind::Png => draw(&BitMapBackend::new(path, size).into_drawing_area(), charts),
    }
    .inspect_err(|_| {
        let _ = std::fs::remove_file(path);
    })
    .map_err(|e| match e {
        Error::Plot(reason) if reason.contains("os error") || reason.contains("No such") => {
            io(reason)
        }
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Chart {
        Chart {
            title: "Climb".into(),
            x_label: "time, s".into(),
            y_label: "altitude, m".into(),
            series: vec![
                Series::line(
                    "a",
                    (0..50).map(|i| (i as f64, (i as f64).sqrt())).collect(),
                ),
                Series {
                    markers: true,
                    dashed: true,
                    ..Series::line(
                        "b",
                        vec![(0.0, 1.0), (f64::NAN, 2.0), (10.0, 3.0), (20.0, 2.0)],
                    )
                },
            ],
        }
    }

    #[test]
    fn svg_and_png_files_are_what_they_claim() {
        let dir = std::env::temp_dir().join(format!("aloft-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let svg = dir.join("c.svg");
        write("plot", &svg, &[sample(), sample()]).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"));
        assert!(text.contains("Climb") && text.contains("altitude, m"));
        let png = dir.join("c.PNG");
        write("plot", &png, &[sample()]).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_names_are_refused_with_the_reason_and_empty_data_drawn_empty() {
        let e = write("plot", Path::new("x.jpg"), &[sample()]).unwrap_err();
        assert!(e.to_string().contains("must end in .svg or .png"), "{e}");
        let empty = Chart {
            title: "nothing".into(),
            ..Chart::default()
        };
        let path = std::env::temp_dir().join(format!("aloft-empty-{}.svg", std::process::id()));
        write("plot", &path, &[empty]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("no finite points to draw"));
        std::fs::remove_file(&path).unwrap();
        let e = write("plot", Path::new("/nonexistent-dir/x.png"), &[sample()]).unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x.png"), "{e}");
        assert!(!e.to_string().contains("Os {"), "{e}");
    }
}
