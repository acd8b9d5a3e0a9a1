//! Shared by the paper's actuator figures (13-20) and shift figures (21, 22) (dct-paper),
//! and the summary of `dct-sim sweep`.
//!
//! PNG figures with plotters' bitmap backend. Text needs a TrueType font, loaded once at run
//! time from [`FONT_PATH`] (Debian package fonts-dejavu-core); without it no PNG is written.

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// The font file the figures use.
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

static FONT: OnceLock<std::result::Result<(), String>> = OnceLock::new();

/// Register the font with plotters (once per process).
pub fn ensure_font() -> Result<()> {
    FONT.get_or_init(|| {
        let bytes = std::fs::read(FONT_PATH).map_err(|e| format!("{FONT_PATH}: {e}"))?;
        let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, leaked)
            .map_err(|_| format!("{FONT_PATH}: not a usable TrueType font"))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

/// One line of a panel.
pub struct Series {
    /// legend label
    pub label: String,
    /// (x, y) points
    pub points: Vec<(f64, f64)>,
}

/// One panel (subplot) of a figure.
pub struct Panel {
    /// y axis label
    pub y_label: String,
    /// lines
    pub series: Vec<Series>,
}

const COLORS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
];

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    let m = 0.05 * (hi - lo);
    (lo - m, hi + m)
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A panel's axes over the ranges `xs` and `ys`, with their labels.
fn axes<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    xs: (f64, f64),
    ys: (f64, f64),
    x_label: &str,
    y_label: &str,
) -> Result<Chart<'a, 'b>> {
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
        .map_err(|e| anyhow!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow!("{e:?}"))?;
    Ok(chart)
}

/// Draw stacked panels sharing the x axis into a PNG.
pub fn panels_png(path: &Path, title: &str, x_label: &str, panels: &[Panel]) -> Result<()> {
    ensure_font()?;
    let h = 60 + 220 * panels.len() as u32;
    let root = BitMapBackend::new(path, (900, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| anyhow!("{e:?}"))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let xs = range(
            panel
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.0)),
        );
        let ys = range(
            panel
                .series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1)),
        );
        let mut chart = axes(area, xs, ys, x_label, &panel.y_label)?;
        for (k, s) in panel.series.iter().enumerate() {
            let c = COLORS[k % COLORS.len()];
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
                .map_err(|e| anyhow!("{e:?}"))?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        if panel.series.len() > 1 || !panel.series.iter().all(|s| s.label.is_empty()) {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(|e| anyhow!("{e:?}"))?;
        }
    }
    root.present()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// One panel of points: (x, y), drawn as dots (a sweep's runs, in no order).
pub struct Scatter {
    /// y axis label
    pub y_label: String,
    /// the points
    pub points: Vec<(f64, f64)>,
}

/// Draw stacked scatter panels sharing the x axis into a PNG.
pub fn scatter_png(path: &Path, title: &str, x_label: &str, panels: &[Scatter]) -> Result<()> {
    ensure_font()?;
    let h = 60 + 220 * panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (900, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e:?}"))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| anyhow!("{e:?}"))?;
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let xs = range(panel.points.iter().map(|p| p.0));
        let ys = range(panel.points.iter().map(|p| p.1));
        let mut chart = axes(area, xs, ys, x_label, &panel.y_label)?;
        let c = COLORS[0];
        chart
            .draw_series(
                panel
                    .points
                    .iter()
                    .filter(|p| p.0.is_finite() && p.1.is_finite())
                    .map(|&p| Circle::new(p, 3, c.filled())),
            )
            .map_err(|e| anyhow!("{e:?}"))?;
    }
    root.present()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
