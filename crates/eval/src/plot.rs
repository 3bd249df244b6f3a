//! Pictures, in PNG and SVG from the same drawing code (plotters' bitmap and SVG backends; text
//! in DejaVu Sans, embedded, so no system font is needed):
//!
//! * [`trajectory_figure`]: estimate over reference in the x–y plane, equal scale on both axes,
//!   with a thin line from each reference pose to its associated estimate pose (the paper's
//!   Fig. 10);
//! * [`error_figure`]: an error over time with its RMSE (the paper's Fig. 9);
//! * [`occupancy_figure`]: an occupancy grid (free white, occupied black, unknown grey), with an
//!   optional trajectory on top.
//!
//! Every figure carries the [`PixelMap`] from data to pixel coordinates of its plotting area, so
//! that a test (or a caller placing annotations) can find where a point was drawn.

use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::EvalError;

/// The colour of the reference.
pub const REFERENCE_RGB: [u8; 3] = [60, 60, 60];
/// The colour of the estimate.
pub const ESTIMATE_RGB: [u8; 3] = [31, 119, 180];
/// The colour of the error lines and of the error curve.
pub const ERROR_RGB: [u8; 3] = [214, 39, 40];
/// The background colour.
pub const BACKGROUND_RGB: [u8; 3] = [255, 255, 255];

const fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// Registers the embedded font once.
fn font() -> Result<(), EvalError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(EvalError::Plot("the embedded DejaVu Sans font did not load".into()))
    }
}

fn plot_err<E: std::error::Error>(e: E) -> EvalError {
    EvalError::Plot(e.to_string())
}

/// The affine map from data coordinates to pixel coordinates of a figure's plotting area.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelMap {
    /// Data x at the left and right edges.
    pub x_range: (f64, f64),
    /// Data y at the bottom and top edges.
    pub y_range: (f64, f64),
    /// Pixel column of `x_range.0` and `x_range.1`.
    pub px_x: (f64, f64),
    /// Pixel row of `y_range.0` and `y_range.1`.
    pub px_y: (f64, f64),
}

impl PixelMap {
    /// The pixel `(column, row)` where the data point `(x, y)` is drawn (rounded).
    pub fn to_pixel(&self, x: f64, y: f64) -> (i64, i64) {
        let fx = (x - self.x_range.0) / (self.x_range.1 - self.x_range.0);
        let fy = (y - self.y_range.0) / (self.y_range.1 - self.y_range.0);
        (
            (self.px_x.0 + fx * (self.px_x.1 - self.px_x.0)).round() as i64,
            (self.px_y.0 + fy * (self.px_y.1 - self.px_y.0)).round() as i64,
        )
    }
}

/// A figure as PNG bytes and SVG text, with its data-to-pixel map.
#[derive(Clone, Debug)]
pub struct Figure {
    /// PNG (8-bit RGB).
    pub png: Vec<u8>,
    /// SVG.
    pub svg: String,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Where data points land (for both encodings).
    pub map: PixelMap,
}

impl Figure {
    /// Writes `STEM.png` and `STEM.svg`.
    pub fn write(&self, stem: &std::path::Path) -> Result<(), EvalError> {
        let io = |e: std::io::Error| EvalError::Plot(format!("{}: {e}", stem.display()));
        std::fs::write(stem.with_extension("png"), &self.png).map_err(io)?;
        std::fs::write(stem.with_extension("svg"), &self.svg).map_err(io)
    }
}

/// A decoded 8-bit RGB image.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Row-major RGB bytes.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// The colour at `(column, row)`, or `None` outside the image.
    pub fn pixel(&self, x: i64, y: i64) -> Option<[u8; 3]> {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return None;
        }
        let k = 3 * (y as usize * self.width as usize + x as usize);
        Some([self.data[k], self.data[k + 1], self.data[k + 2]])
    }
}

/// Encodes row-major RGB bytes as PNG.
pub fn encode_png(width: u32, height: u32, rgb_bytes: &[u8]) -> Result<Vec<u8>, EvalError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(plot_err)?;
    writer.write_image_data(rgb_bytes).map_err(plot_err)?;
    writer.finish().map_err(plot_err)?;
    Ok(out)
}

/// Decodes a PNG into 8-bit RGB (grey and alpha are expanded or dropped).
pub fn decode_png(bytes: &[u8]) -> Result<RgbImage, EvalError> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(plot_err)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| EvalError::Plot("PNG too large to decode".into()))?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(plot_err)?;
    let (w, h) = (info.width, info.height);
    let channels = info.color_type.samples();
    let mut data = Vec::with_capacity(w as usize * h as usize * 3);
    for row in buf[..info.buffer_size()].chunks(info.line_size) {
        for px in row.chunks(channels).take(w as usize) {
            match channels {
                1 | 2 => data.extend([px[0]; 3]),
                _ => data.extend(&px[..3]),
            }
        }
    }
    Ok(RgbImage { width: w, height: h, data })
}

/// Labels and size of a figure.
#[derive(Clone, Debug, PartialEq)]
pub struct FigureOptions {
    /// Title above the plot.
    pub title: String,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

impl Default for FigureOptions {
    fn default() -> Self {
        Self { title: String::new(), width: 800, height: 700 }
    }
}

const MARGIN: u32 = 15;
const X_LABELS: u32 = 45;
const Y_LABELS: u32 = 65;

/// The size of the plotting area of a chart laid out as every figure here is, measured by
/// laying one out (the caption's height depends on the font).
fn plotting_area_px(options: &FigureOptions) -> Result<(f64, f64), EvalError> {
    font()?;
    let (w, h) = (options.width.clamp(200, 10_000), options.height.clamp(200, 10_000));
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
    let chart = ChartBuilder::on(&root)
        .caption(&options.title, ("sans-serif", 20))
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(|e| EvalError::Plot(e.to_string()))?;
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    Ok((f64::from(pw.max(1)), f64::from(ph.max(1))))
}

/// Data ranges that hold every point with a margin and give both axes the same scale on a
/// plotting area of `px_w × px_h` pixels.
fn equal_aspect_ranges(points: &[(f64, f64)], px_w: f64, px_h: f64) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let span = ((x1 - x0) / px_w).max((y1 - y0) / px_h).max(1e-9) * 1.1;
    let (hw, hh) = (span * px_w / 2.0, span * px_h / 2.0);
    ((cx - hw, cx + hw), (cy - hh, cy + hh))
}

fn chart_map<DB: DrawingBackend>(
    chart: &ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    xr: (f64, f64),
    yr: (f64, f64),
) -> PixelMap {
    let a = chart.backend_coord(&(xr.0, yr.0));
    let b = chart.backend_coord(&(xr.1, yr.1));
    PixelMap {
        x_range: xr,
        y_range: yr,
        px_x: (f64::from(a.0), f64::from(b.0)),
        px_y: (f64::from(a.1), f64::from(b.1)),
    }
}

fn check_finite(what: &'static str, points: &[(f64, f64)]) -> Result<(), EvalError> {
    match points.iter().position(|p| !(p.0.is_finite() && p.1.is_finite())) {
        Some(index) => Err(EvalError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Estimate over reference in the x–y plane, with error lines between associated poses
/// (`reference[i]` ↔ `estimate[i]` for `i < min(len)`, when `error_lines`). Errors on empty or
/// non-finite input.
pub fn trajectory_figure(
    reference: &[(f64, f64)],
    estimate: &[(f64, f64)],
    error_lines: bool,
    options: &FigureOptions,
) -> Result<Figure, EvalError> {
    check_finite("reference positions", reference)?;
    check_finite("estimate positions", estimate)?;
    if reference.is_empty() && estimate.is_empty() {
        return Err(EvalError::TooFewPoses { what: "trajectory figure", required: 1, found: 0 });
    }
    let (px_w, px_h) = plotting_area_px(options)?;
    let all: Vec<(f64, f64)> = reference.iter().chain(estimate).copied().collect();
    let (xr, yr) = equal_aspect_ranges(&all, px_w, px_h);
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        reference: &[(f64, f64)],
        estimate: &[(f64, f64)],
        error_lines: bool,
        title: &str,
        xr: (f64, f64),
        yr: (f64, f64),
    ) -> Result<PixelMap, EvalError> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| EvalError::Plot(e.to_string());
        root.fill(&rgb(BACKGROUND_RGB)).map_err(e)?;
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(e)?;
        if error_lines {
            chart
                .draw_series(
                    reference.iter().zip(estimate).map(|(a, b)| {
                        PathElement::new(vec![*a, *b], rgb(ERROR_RGB).stroke_width(1))
                    }),
                )
                .map_err(e)?
                .label("error")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], rgb(ERROR_RGB)));
        }
        chart
            .draw_series(LineSeries::new(
                reference.iter().copied(),
                rgb(REFERENCE_RGB).stroke_width(2),
            ))
            .map_err(e)?
            .label("reference")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], rgb(REFERENCE_RGB).stroke_width(2))
            });
        chart
            .draw_series(LineSeries::new(
                estimate.iter().copied(),
                rgb(ESTIMATE_RGB).stroke_width(2),
            ))
            .map_err(e)?
            .label("estimate")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], rgb(ESTIMATE_RGB).stroke_width(2))
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        Ok(chart_map(&chart, xr, yr))
    }
    render_with(options, |root: Root<'_, '_>| match root {
        Root::Bitmap(r) => draw(r, reference, estimate, error_lines, &options.title, xr, yr),
        Root::Svg(r) => draw(r, reference, estimate, error_lines, &options.title, xr, yr),
    })
}

/// Either drawing area (closures cannot be generic over the backend).
enum Root<'r, 'b> {
    Bitmap(&'r DrawingArea<BitMapBackend<'b>, Shift>),
    Svg(&'r DrawingArea<SVGBackend<'b>, Shift>),
}

fn render_with<F>(options: &FigureOptions, draw: F) -> Result<Figure, EvalError>
where
    F: for<'r, 'b> Fn(Root<'r, 'b>) -> Result<PixelMap, EvalError>,
{
    font()?;
    let (w, h) = (options.width, options.height);
    if !(200..=10_000).contains(&w) || !(200..=10_000).contains(&h) {
        return Err(EvalError::InvalidOption {
            what: "figure size",
            value: format!("{w}×{h}"),
            expected: "200 to 10000 pixels each way",
        });
    }
    let mut buf = vec![0u8; w as usize * h as usize * 3];
    let map = {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let map = draw(Root::Bitmap(&root))?;
        root.present().map_err(plot_err)?;
        map
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        draw(Root::Svg(&root))?;
        root.present().map_err(plot_err)?;
    }
    Ok(Figure { png: encode_png(w, h, &buf)?, svg, width: w, height: h, map })
}

/// An error over time (`t_s` seconds from the start) with its RMSE as a dashed line.
pub fn error_figure(
    t_s: &[f64],
    errors: &[f64],
    y_label: &str,
    options: &FigureOptions,
) -> Result<Figure, EvalError> {
    if t_s.len() != errors.len() {
        return Err(EvalError::LengthMismatch {
            what: "times and errors",
            left: t_s.len(),
            right: errors.len(),
        });
    }
    let points: Vec<(f64, f64)> = t_s.iter().copied().zip(errors.iter().copied()).collect();
    check_finite("errors over time", &points)?;
    if points.is_empty() {
        return Err(EvalError::TooFewPoses { what: "error figure", required: 1, found: 0 });
    }
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let (t0, t1) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let ymax = points.iter().fold(0.0f64, |a, p| a.max(p.1));
    let pad = ((t1 - t0) * 0.02).max(1e-9);
    let xr = (t0 - pad, t1 + pad);
    let yr = (0.0f64.min(points.iter().fold(0.0f64, |a, p| a.min(p.1))), (ymax * 1.1).max(1e-12));
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        points: &[(f64, f64)],
        rmse: f64,
        y_label: &str,
        title: &str,
        xr: (f64, f64),
        yr: (f64, f64),
    ) -> Result<PixelMap, EvalError> {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| EvalError::Plot(e.to_string());
        root.fill(&rgb(BACKGROUND_RGB)).map_err(e)?;
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(y_label)
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(e)?;
        chart
            .draw_series(LineSeries::new(points.iter().copied(), rgb(ERROR_RGB).stroke_width(2)))
            .map_err(e)?
            .label("error")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], rgb(ERROR_RGB).stroke_width(2))
            });
        chart
            .draw_series(DashedLineSeries::new(
                vec![(xr.0, rmse), (xr.1, rmse)],
                8,
                6,
                rgb(ESTIMATE_RGB).stroke_width(1),
            ))
            .map_err(e)?
            .label(format!("rmse {rmse:.4}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], rgb(ESTIMATE_RGB)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        Ok(chart_map(&chart, xr, yr))
    }
    render_with(options, |root: Root<'_, '_>| match root {
        Root::Bitmap(r) => draw(r, &points, rmse, y_label, &options.title, xr, yr),
        Root::Svg(r) => draw(r, &points, rmse, y_label, &options.title, xr, yr),
    })
}

/// A 2-D occupancy grid: `cells[row * width + col]` is the occupancy probability of the cell
/// whose lower-left corner is `origin + (col, row) · resolution` (row 0 at the bottom, south);
/// a value outside `[0, 1]` or NaN means unknown.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell size, m.
    pub resolution_m: f64,
    /// World position of the lower-left corner of cell (0, 0), m.
    pub origin_m: (f64, f64),
    /// Occupancy probabilities, row-major from the bottom row.
    pub cells: Vec<f64>,
}

/// The grey of an occupancy probability: free 255, occupied 0, unknown 205 (ROS map_server's).
fn occupancy_grey(p: f64) -> u8 {
    if (0.0..=1.0).contains(&p) { (255.0 * (1.0 - p)).round() as u8 } else { 205 }
}

/// The occupancy grid as a picture, one cell per `pixels_per_cell²` pixels, north up, with an
/// optional trajectory (world x–y, m) drawn on top in the estimate colour. The SVG embeds the
/// PNG and draws the trajectory as a vector path.
pub fn occupancy_figure(
    grid: &OccupancyGrid,
    trajectory: &[(f64, f64)],
    pixels_per_cell: u32,
) -> Result<Figure, EvalError> {
    if grid.width == 0 || grid.height == 0 || grid.cells.len() != grid.width * grid.height {
        return Err(EvalError::LengthMismatch {
            what: "occupancy cells against width × height",
            left: grid.cells.len(),
            right: grid.width * grid.height,
        });
    }
    if !(grid.resolution_m.is_finite() && grid.resolution_m > 0.0) {
        return Err(EvalError::InvalidOption {
            what: "occupancy resolution (m)",
            value: grid.resolution_m.to_string(),
            expected: "positive and finite",
        });
    }
    check_finite("trajectory positions", trajectory)?;
    let k = pixels_per_cell.max(1) as usize;
    let (w, h) = (grid.width * k, grid.height * k);
    if w > 20_000 || h > 20_000 {
        return Err(EvalError::InvalidOption {
            what: "occupancy picture size",
            value: format!("{w}×{h}"),
            expected: "at most 20000 pixels each way (use fewer pixels per cell)",
        });
    }
    let mut buf = occupancy_only(grid, k);
    let x0 = grid.origin_m.0;
    let y0 = grid.origin_m.1;
    let map = PixelMap {
        x_range: (x0, x0 + grid.width as f64 * grid.resolution_m),
        y_range: (y0, y0 + grid.height as f64 * grid.resolution_m),
        px_x: (0.0, w as f64),
        px_y: (h as f64, 0.0),
    };
    let (wu, hu) = (w as u32, h as u32);
    let path: Vec<(i32, i32)> = trajectory
        .iter()
        .map(|&(x, y)| {
            let (px, py) = map.to_pixel(x, y);
            (px as i32, py as i32)
        })
        .collect();
    {
        let root = BitMapBackend::with_buffer(&mut buf, (wu, hu)).into_drawing_area();
        if path.len() > 1 {
            root.draw(&PathElement::new(path.clone(), rgb(ESTIMATE_RGB).stroke_width(2)))
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    let png = encode_png(wu, hu, &buf)?;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" xmlns:xlink=\"http://www.w3.org/1999/xlink\" \
         width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n<image width=\"{w}\" height=\"{h}\" \
         xlink:href=\"data:image/png;base64,{}\"/>\n",
        base64(&encode_png(wu, hu, &occupancy_only(grid, k))?)
    );
    if path.len() > 1 {
        let pts: Vec<String> = path.iter().map(|(x, y)| format!("{x},{y}")).collect();
        svg.push_str(&format!(
            "<polyline fill=\"none\" stroke=\"rgb({},{},{})\" stroke-width=\"2\" points=\"{}\"/>\n",
            ESTIMATE_RGB[0],
            ESTIMATE_RGB[1],
            ESTIMATE_RGB[2],
            pts.join(" ")
        ));
    }
    svg.push_str("</svg>\n");
    Ok(Figure { png, svg, width: wu, height: hu, map })
}

/// The grid alone as RGB bytes.
fn occupancy_only(grid: &OccupancyGrid, k: usize) -> Vec<u8> {
    let (w, h) = (grid.width * k, grid.height * k);
    let mut buf = vec![0u8; w * h * 3];
    for row in 0..h {
        let cell_row = grid.height - 1 - row / k;
        for col in 0..w {
            let g = occupancy_grey(grid.cells[cell_row * grid.width + col / k]);
            buf[3 * (row * w + col)..3 * (row * w + col) + 3].copy_from_slice(&[g, g, g]);
        }
    }
    buf
}

/// Standard base64 with padding.
fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(T[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_matches_the_rfc_examples() {
        for (input, expected) in
            [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foobar", "Zm9vYmFy")]
        {
            assert_eq!(super::base64(input.as_bytes()), expected);
        }
    }
}
