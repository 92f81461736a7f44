//! Figures of a comparison, drawn with plotters as SVG and PNG.
//!
//! Text in PNGs is rendered with an embedded font (DejaVu Sans Mono, see
//! `assets/LICENSE-DejaVu.txt`), so no system font or package is needed;
//! [`crate::bitmap`] lays it out.
//! Every figure uses run 0 of each estimator unless it says otherwise.

use crate::EvalError;
use crate::bitmap::BitmapCanvas;
use crate::estimators::EstimatorKind;
use crate::results::{ComparisonResult, OnlineState, ParticleFrame, RunRecord};
use diptych_geometry::Se2;
use nalgebra::{Matrix2, Matrix3, Vector2};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters_backend::BackendCoord;
use std::ops::Range;
use std::sync::OnceLock;

/// One figure in both formats.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// File stem (`trajectories`, `error_over_time`, ...).
    pub name: &'static str,
    /// One-line caption.
    pub caption: String,
    /// The SVG document.
    pub svg: String,
    /// The PNG file.
    pub png: Vec<u8>,
}

/// Registers the embedded font once as plotters' `sans-serif`; whether it
/// could be.
pub fn register_embedded_font() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, crate::bitmap::FONT).is_ok()
    })
}

/// Colour of an estimator in every figure and in the HTML report.
pub fn estimator_color(kind: EstimatorKind) -> RGBColor {
    match kind {
        EstimatorKind::Batch => RGBColor(31, 119, 180),
        EstimatorKind::Isam2 => RGBColor(148, 103, 189),
        EstimatorKind::FastSlam1 => RGBColor(255, 127, 14),
        EstimatorKind::FastSlam2 => RGBColor(214, 39, 40),
        EstimatorKind::Ekf => RGBColor(44, 160, 44),
    }
}

/// `#rrggbb` of [`estimator_color`].
pub fn estimator_hex(kind: EstimatorKind) -> String {
    let RGBColor(r, g, b) = estimator_color(kind);
    format!("#{r:02x}{g:02x}{b:02x}")
}

pub(crate) type DrawResult = Result<(), String>;

/// A chart of the world frame in metres.
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws the series labels of `chart` (the legend) in every figure's style.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> DrawResult {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(text)
}

/// A legend entry's marker: a 20-pixel line in `style`.
pub(crate) fn legend_line(style: ShapeStyle) -> impl Fn(BackendCoord) -> PathElement<BackendCoord> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style)
}

pub(crate) fn text(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Draws a figure with `$draw(&area)` into an SVG string and a PNG.
macro_rules! render {
    ($name:expr, $caption:expr, $size:expr, $draw:expr) => {{
        let (w, h): (u32, u32) = $size;
        let fail = |message: String| EvalError::Plot {
            figure: $name.to_string(),
            message,
        };
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(text(e)))?;
            $draw(&root).map_err(fail)?;
            root.present().map_err(|e| fail(text(e)))?;
        }
        let mut pixels = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitmapCanvas::with_buffer(&mut pixels, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| fail(text(e)))?;
            $draw(&root).map_err(fail)?;
            root.present().map_err(|e| fail(text(e)))?;
        }
        let png = encode_png(&pixels, w, h).map_err(fail)?;
        Figure {
            name: $name,
            caption: $caption,
            svg,
            png,
        }
    }};
}
pub(crate) use render;

/// An 8-bit RGB image as a PNG file.
pub fn encode_png(pixels: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(text)?;
        writer.write_image_data(pixels).map_err(text)?;
        writer.finish().map_err(text)?;
    }
    Ok(out)
}

/// Every figure the result has data for.
pub fn figures(result: &ComparisonResult) -> Result<Vec<Figure>, EvalError> {
    if !register_embedded_font() {
        return Err(EvalError::Plot {
            figure: "font".into(),
            message: "the embedded font could not be loaded".into(),
        });
    }
    let mut out = vec![render!(
        "trajectories",
        format!(
            "{}: final trajectories (run 0) over the truth and the true landmarks",
            result.source
        ),
        (900, 700),
        |a| draw_trajectories(a, result)
    )];
    if has_errors(result) {
        out.push(render!(
            "error_over_time",
            "Position error of the online estimate against the true pose, mean over runs".into(),
            (900, 450),
            |a| draw_error_over_time(a, result)
        ));
    }
    if !result.nees.is_empty() {
        out.push(render!(
            "nees",
            format!(
                "Pose NEES averaged over {} runs with its {:.0}% chi-square band",
                result.config.runs,
                100.0 * result.config.nees_confidence
            ),
            (900, 450),
            |a| draw_nees(a, result)
        ));
    }
    if result.runs.iter().any(|r| r.estimator.is_online()) {
        out.push(render!(
            "step_time",
            "Wall-clock time per step (run 0)".into(),
            (900, 450),
            |a| draw_step_time(a, result)
        ));
    }
    if let Some(view) = LoopClosureView::of(result) {
        out.push(render!(
            "loop_closure",
            format!(
                "{} particles just before and at the loop closure (step {}), with the {} 95% position ellipse",
                view.particles.estimator, view.step, view.ellipse_name()
            ),
            (1000, 480),
            |a| draw_loop_closure(a, result, &view)
        ));
    }
    Ok(out)
}

fn has_errors(result: &ComparisonResult) -> bool {
    result
        .runs
        .iter()
        .any(|r| r.position_errors.iter().any(Option::is_some))
}

fn run0(result: &ComparisonResult) -> impl Iterator<Item = &RunRecord> {
    result.runs.iter().filter(|r| r.run == 0)
}

/// x and y ranges holding `points`, padded, with equal metres per pixel on
/// a `width x height` plot.
pub(crate) fn equal_ranges(
    points: &[Vector2<f64>],
    width: f64,
    height: f64,
) -> (Range<f64>, Range<f64>) {
    let finite = points.iter().filter(|p| p.iter().all(|v| v.is_finite()));
    let (mut lo, mut hi) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    for p in finite {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    if !(lo.x.is_finite() && hi.x.is_finite()) {
        return (-1.0..1.0, -1.0..1.0);
    }
    let centre = (lo + hi) / 2.0;
    let span = (hi - lo).map(|s| s.max(1.0)) * 1.1;
    let scale = (span.x / width).max(span.y / height);
    let (hx, hy) = (scale * width / 2.0, scale * height / 2.0);
    (centre.x - hx..centre.x + hx, centre.y - hy..centre.y + hy)
}

/// A chart of the world frame over `points` (equal metres per pixel on a
/// `size` plot), its mesh and axis labels drawn.
pub(crate) fn map_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    points: &[Vector2<f64>],
    size: (f64, f64),
) -> Result<Chart<'a, DB>, String> {
    let (xr, yr) = equal_ranges(points, size.0, size.1);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(xr, yr)
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .light_line_style(WHITE)
        .draw()
        .map_err(text)?;
    Ok(chart)
}

fn true_positions(result: &ComparisonResult) -> Vec<Vector2<f64>> {
    result.truth.as_ref().map_or_else(Vec::new, |t| {
        t.poses.iter().flatten().map(|p| p.translation).collect()
    })
}

fn draw_trajectories<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &ComparisonResult,
) -> DrawResult {
    let truth_path = true_positions(result);
    let gps: Vec<Vector2<f64>> = result
        .truth
        .as_ref()
        .map_or_else(Vec::new, |t| t.positions.iter().map(|(_, p)| *p).collect());
    let landmarks: Vec<Vector2<f64>> = result
        .truth
        .as_ref()
        .map_or_else(Vec::new, |t| t.landmarks.values().copied().collect());
    let mut all: Vec<Vector2<f64>> = truth_path
        .iter()
        .chain(&gps)
        .chain(&landmarks)
        .copied()
        .collect();
    for r in run0(result) {
        all.extend(r.trajectory.iter().map(|p| p.translation));
    }
    let mut chart = map_chart(
        area,
        &format!("Trajectories: {}", result.source),
        &all,
        (820.0, 620.0),
    )?;
    if !landmarks.is_empty() {
        chart
            .draw_series(
                landmarks
                    .iter()
                    .map(|p| Cross::new((p.x, p.y), 4, BLACK.mix(0.6))),
            )
            .map_err(text)?
            .label("true landmarks")
            .legend(|(x, y)| Cross::new((x + 10, y), 4, BLACK.mix(0.6)));
    }
    if !gps.is_empty() {
        chart
            .draw_series(
                gps.iter()
                    .map(|p| Circle::new((p.x, p.y), 2, RGBColor(120, 120, 120).filled())),
            )
            .map_err(text)?
            .label("GPS")
            .legend(|(x, y)| Circle::new((x + 10, y), 2, RGBColor(120, 120, 120).filled()));
    }
    if !truth_path.is_empty() {
        chart
            .draw_series(LineSeries::new(
                truth_path.iter().map(|p| (p.x, p.y)),
                BLACK.stroke_width(2),
            ))
            .map_err(text)?
            .label("truth")
            .legend(legend_line(BLACK.stroke_width(2)));
    }
    for r in run0(result) {
        let color = estimator_color(r.estimator);
        chart
            .draw_series(LineSeries::new(
                r.trajectory.iter().map(|p| (p.x(), p.y())),
                color.stroke_width(2),
            ))
            .map_err(text)?
            .label(r.estimator.name())
            .legend(legend_line(color.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

/// Mean over runs of a per-pose series.
fn mean_series(
    records: &[&RunRecord],
    get: impl Fn(&RunRecord) -> &[Option<f64>],
) -> Vec<Option<f64>> {
    let n = records.iter().map(|r| get(r).len()).max().unwrap_or(0);
    (0..n)
        .map(|k| {
            let v: Vec<f64> = records
                .iter()
                .filter_map(|r| get(r).get(k).copied().flatten())
                .collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect()
}

fn elapsed(result: &ComparisonResult, k: usize) -> f64 {
    let t0 = result.pose_times.first().copied().unwrap_or(0.0);
    result.pose_times.get(k).map_or(k as f64, |t| t - t0)
}

fn time_range(result: &ComparisonResult) -> Range<f64> {
    0.0..elapsed(result, result.pose_times.len().saturating_sub(1)).max(1e-9)
}

pub(crate) fn positive_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo.is_finite() {
        lo / 1.5..hi * 1.5
    } else {
        0.1..10.0
    }
}

fn draw_error_over_time<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &ComparisonResult,
) -> DrawResult {
    let series: Vec<(EstimatorKind, Vec<Option<f64>>)> = result
        .estimators()
        .into_iter()
        .map(|k| {
            let records: Vec<&RunRecord> = result.records_of(k).collect();
            (k, mean_series(&records, |r| &r.position_errors))
        })
        .collect();
    let top = series
        .iter()
        .flat_map(|(_, s)| s.iter().flatten())
        .fold(0.0f64, |a, b| a.max(*b))
        .max(1e-3)
        * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption("Position error over time", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(time_range(result), 0.0..top)
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("error (m)")
        .draw()
        .map_err(text)?;
    for (kind, s) in &series {
        let color = estimator_color(*kind);
        let points: Vec<(f64, f64)> = s
            .iter()
            .enumerate()
            .filter_map(|(k, v)| v.map(|v| (elapsed(result, k), v)))
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(text)?
            .label(kind.name())
            .legend(legend_line(color.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

fn draw_nees<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &ComparisonResult,
) -> DrawResult {
    let band = result.nees[0].band;
    let values = result
        .nees
        .iter()
        .flat_map(|n| n.average.iter().flatten().copied())
        .chain([band.lower, band.upper]);
    let mut chart = ChartBuilder::on(area)
        .caption("Pose NEES (3 dof)", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(time_range(result), positive_range(values).log_scale())
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("mean NEES")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(text)?;
    let (t0, t1) = (0.0, time_range(result).end);
    for bound in [band.lower, band.upper] {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(t0, bound), (t1, bound)],
                6,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(text)?;
    }
    for n in &result.nees {
        let color = estimator_color(n.estimator);
        let points: Vec<(f64, f64)> = n
            .average
            .iter()
            .enumerate()
            .filter_map(|(k, v)| v.filter(|v| *v > 0.0).map(|v| (elapsed(result, k), v)))
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(text)?
            .label(n.estimator.name())
            .legend(legend_line(color.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

fn draw_step_time<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &ComparisonResult,
) -> DrawResult {
    let online: Vec<&RunRecord> = run0(result).filter(|r| r.estimator.is_online()).collect();
    let values = online
        .iter()
        .flat_map(|r| r.step_seconds.iter().map(|s| s * 1e3));
    let steps = result.steps.max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption("Time per step", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..steps, positive_range(values).log_scale())
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc("time (ms)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(text)?;
    for r in online {
        let color = estimator_color(r.estimator);
        let points: Vec<(f64, f64)> = r
            .step_seconds
            .iter()
            .enumerate()
            .filter(|(_, s)| **s > 0.0)
            .map(|(k, s)| ((k + 1) as f64, s * 1e3))
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(1)))
            .map_err(text)?
            .label(r.estimator.name())
            .legend(legend_line(color.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

/// The chi-square(2) 0.95 quantile: the squared Mahalanobis radius of a
/// 95% ellipse of a 2-D Gaussian.
const CHI2_2_95: f64 = 5.991_464_547_107_979;

/// Points of the 95% ellipse of the position of `state`: the `[x, y]` block
/// of the right-tangent covariance is in the body frame, so it is rotated
/// into the world by the heading of `mean`.
pub fn position_ellipse(state: &OnlineState, points: usize) -> Option<Vec<Vector2<f64>>> {
    ellipse_points(&state.mean, &state.covariance?, points)
}

/// Points of the 95% ellipse of the position of a pose `mean` with
/// covariance `c` over its right tangent `[x, y, theta]` (see
/// [`position_ellipse`]); `None` for a covariance that is not positive
/// semi-definite.
pub fn ellipse_points(mean: &Se2, c: &Matrix3<f64>, points: usize) -> Option<Vec<Vector2<f64>>> {
    let block = Matrix2::new(c[(0, 0)], c[(0, 1)], c[(1, 0)], c[(1, 1)]);
    let rotation = mean.rotation.0.to_rotation_matrix().into_inner();
    let world = rotation * block * rotation.transpose();
    let eigen = nalgebra::SymmetricEigen::new(world);
    if eigen.eigenvalues.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return None;
    }
    let axes = eigen.eigenvectors
        * Matrix2::from_diagonal(&eigen.eigenvalues.map(|v| (v * CHI2_2_95).sqrt()));
    Some(
        (0..=points)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / points as f64;
                mean.translation + axes * Vector2::new(a.cos(), a.sin())
            })
            .collect(),
    )
}

/// The estimators whose pose and 95% ellipse are drawn beside FastSLAM's
/// particles (loop-closure figure, the report's slider), first choice first.
pub const GAUSSIAN_PREFERENCE: [EstimatorKind; 2] = [EstimatorKind::Isam2, EstimatorKind::Ekf];

/// What the loop-closure figure shows.
pub struct LoopClosureView<'a> {
    /// The step closing the loop.
    pub step: usize,
    /// The particle filter whose particles are drawn.
    pub particles: &'a RunRecord,
    /// The estimator whose ellipse is drawn beside them, if any.
    pub ellipse: Option<&'a RunRecord>,
}

impl<'a> LoopClosureView<'a> {
    /// The view of run 0, preferring FastSLAM 2.0 and, for the ellipse,
    /// iSAM2 over EKF-SLAM ([`GAUSSIAN_PREFERENCE`]); `None`
    /// without a loop closure or without particle frames at it.
    pub fn of(result: &'a ComparisonResult) -> Option<Self> {
        let step = result.loop_closure?.step;
        let particles = [EstimatorKind::FastSlam2, EstimatorKind::FastSlam1]
            .into_iter()
            .filter_map(|k| result.record(k, 0))
            .find(|r| frame_at(r, step).is_some() && frame_at(r, step - 1).is_some())?;
        let ellipse = GAUSSIAN_PREFERENCE
            .into_iter()
            .filter_map(|k| result.record(k, 0))
            .find(|r| r.online.iter().any(|s| s.covariance.is_some()));
        Some(Self {
            step,
            particles,
            ellipse,
        })
    }

    fn ellipse_name(&self) -> &'static str {
        self.ellipse.map_or("(no)", |r| r.estimator.name())
    }
}

fn frame_at(record: &RunRecord, step: usize) -> Option<&ParticleFrame> {
    record.particle_frames.iter().find(|f| f.step == step)
}

fn true_pose(result: &ComparisonResult, k: usize) -> Option<Se2> {
    result.truth.as_ref()?.poses.get(k).copied().flatten()
}

fn draw_loop_closure<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &ComparisonResult,
    view: &LoopClosureView<'_>,
) -> DrawResult {
    let panels = area.split_evenly((1, 2));
    for (panel, (k, label)) in panels
        .iter()
        .zip([(view.step - 1, "before"), (view.step, "at")])
    {
        let frame = frame_at(view.particles, k).ok_or("missing particle frame")?;
        let state = view.ellipse.and_then(|r| r.online.get(k));
        let ellipse = state
            .and_then(|s| position_ellipse(s, 72))
            .unwrap_or_default();
        let truth = true_pose(result, k);
        let mut points: Vec<Vector2<f64>> =
            frame.particles.iter().map(|p| p.pose.translation).collect();
        points.extend(ellipse.iter().copied());
        points.extend(truth.map(|t| t.translation));
        let mut chart = map_chart(
            panel,
            &format!("step {k} ({label} the loop closure)"),
            &points,
            (420.0, 380.0),
        )?;
        let pf = estimator_color(view.particles.estimator);
        chart
            .draw_series(
                frame
                    .particles
                    .iter()
                    .map(|p| Circle::new((p.pose.x(), p.pose.y()), 2, pf.mix(0.6).filled())),
            )
            .map_err(text)?
            .label(format!("{} particles", view.particles.estimator))
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, pf.filled()));
        if let (Some(record), Some(state)) = (view.ellipse, state) {
            let color = estimator_color(record.estimator);
            chart
                .draw_series(LineSeries::new(
                    ellipse.iter().map(|p| (p.x, p.y)),
                    color.stroke_width(2),
                ))
                .map_err(text)?
                .label(format!("{} 95% ellipse", record.estimator))
                .legend(legend_line(color.stroke_width(2)));
            chart
                .draw_series([Cross::new(
                    (state.mean.x(), state.mean.y()),
                    6,
                    color.stroke_width(2),
                )])
                .map_err(text)?;
        }
        if let Some(t) = truth {
            chart
                .draw_series([TriangleMarker::new((t.x(), t.y()), 7, BLACK.filled())])
                .map_err(text)?
                .label("true pose")
                .legend(|(x, y)| TriangleMarker::new((x + 10, y), 5, BLACK.filled()));
        }
        draw_legend(&mut chart)?;
    }
    Ok(())
}
