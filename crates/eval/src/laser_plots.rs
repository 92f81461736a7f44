//! Figures of a laser comparison ([`LaserComparison`]), drawn with plotters
//! as SVG and PNG like the landmark comparison's ([`crate::plots`]):
//!
//! - `trajectories`: every estimator's final trajectory (and the truth, on
//!   a simulated world);
//! - `pose_graph`: the pose graph's final nodes with its loop-closure
//!   edges, kept, down-weighted and retracted;
//! - `loop_closure`: just before and just after the pose graph's largest
//!   loop closure, grid FastSLAM's particle paths beside the pose graph's
//!   nodes and its node's 95% marginal position ellipse;
//! - `relations`: each estimator's relations error (mean and sample
//!   standard deviation), translation and rotation;
//! - `time_per_scan`: each step-by-step estimator's processing time of
//!   every scan.
//!
//! Axes are the stream's world frame in metres; times in milliseconds.

use crate::EstimatorKind;
use crate::EvalError;
use crate::bitmap::BitmapCanvas;
use crate::laser_compare::{LaserComparison, LaserEstimator};
use crate::laser_views::ParticlePaths;
use crate::plots::encode_png;
use crate::plots::{
    Chart, DrawResult, Figure, draw_legend, ellipse_points, equal_ranges, estimator_color,
    legend_line, map_chart, positive_range, register_embedded_font, render, text,
};
use diptych_core::Stream;
use diptych_geometry::Se2;
use nalgebra::Vector2;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::ops::Range;

/// Colour of a laser estimator: the landmark palette's where the estimator
/// is of the same kind (the pose graph's batch solution as the batch
/// smoother, its online estimate as iSAM2, grid FastSLAM as FastSLAM 2.0).
pub fn laser_color(estimator: LaserEstimator) -> RGBColor {
    match estimator {
        LaserEstimator::Odometry => RGBColor(127, 127, 127),
        LaserEstimator::ScanMatching => RGBColor(140, 86, 75),
        LaserEstimator::GridFastSlam => estimator_color(EstimatorKind::FastSlam2),
        LaserEstimator::PoseGraphOnline => estimator_color(EstimatorKind::Isam2),
        LaserEstimator::PoseGraph => estimator_color(EstimatorKind::Batch),
    }
}

/// `#rrggbb` of [`laser_color`].
pub fn laser_hex(estimator: LaserEstimator) -> String {
    let RGBColor(r, g, b) = laser_color(estimator);
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// Closure edge colours: kept, down-weighted (below the pose graph's
/// `min_weight`), retracted.
const KEPT: RGBColor = RGBColor(44, 160, 44);
const DOWNWEIGHTED: RGBColor = RGBColor(255, 127, 14);
const RETRACTED: RGBColor = RGBColor(214, 39, 40);

/// Every figure the comparison has data for; `stream` is the stream it ran
/// on (for the true poses and which steps carry scans).
pub fn laser_figures(result: &LaserComparison, stream: &Stream) -> Result<Vec<Figure>, EvalError> {
    if !register_embedded_font() {
        return Err(EvalError::Plot {
            figure: "font".into(),
            message: "the embedded font could not be loaded".into(),
        });
    }
    let mut out = vec![
        render!(
            "trajectories",
            format!(
                "{}: every estimator's final trajectory{}",
                result.source,
                if stream.truth.is_some() {
                    " over the truth"
                } else {
                    ""
                }
            ),
            (900, 700),
            |a| draw_trajectories(a, result, stream)
        ),
        render!(
            "pose_graph",
            format!(
                "The pose graph's {} nodes and {} loop closures ({} retracted): green kept, orange down-weighted below {}, red retracted",
                result.graph_nodes.len(),
                result.closures.len(),
                result.closures.iter().filter(|c| c.retracted).count(),
                result.config.graph.min_weight
            ),
            (900, 700),
            |a| draw_pose_graph(a, result)
        ),
    ];
    if let Some(view) = &result.largest_closure
        && let Some(particles) = &view.particles
    {
        out.push(render!(
            "loop_closure",
            format!(
                "The largest loop closure (step {}, node {}, moved {:.3} m): grid FastSLAM's particle paths (steps {} and {}) beside the pose graph's nodes and its node's 95% marginal position ellipse, just before and just after",
                view.step,
                view.node,
                view.correction_m,
                particles[0].step,
                particles[1].step
            ),
            (1100, 520),
            |a| draw_loop_closure(a, result, stream)
        ));
    }
    if result.entries.iter().any(|e| e.relations.is_some()) {
        out.push(render!(
            "relations",
            "Relations error per estimator: mean and one sample standard deviation".into(),
            (1000, 420),
            |a| draw_relations(a, result)
        ));
    }
    if result.entries.iter().any(|e| !e.step_time_s.is_empty()) {
        out.push(render!(
            "time_per_scan",
            "Processing time of each scan (the steps since the previous scan included), mean over bins of scans".into(),
            (900, 420),
            |a| draw_time_per_scan(a, result, stream)
        ));
    }
    Ok(out)
}

fn true_path(stream: &Stream) -> Vec<Vector2<f64>> {
    stream.truth.as_ref().map_or_else(Vec::new, |t| {
        t.poses.iter().flatten().map(|p| p.translation).collect()
    })
}

fn path_element(points: &[Vector2<f64>], style: ShapeStyle) -> PathElement<(f64, f64)> {
    PathElement::new(points.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>(), style)
}

fn draw_trajectories<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &LaserComparison,
    stream: &Stream,
) -> DrawResult {
    let truth = true_path(stream);
    let mut all = truth.clone();
    for e in &result.entries {
        all.extend(e.trajectory.iter().map(|p| p.translation));
    }
    let mut chart = map_chart(
        area,
        &format!("Trajectories: {}", result.source),
        &all,
        (820.0, 620.0),
    )?;
    if !truth.is_empty() {
        chart
            .draw_series([path_element(&truth, BLACK.stroke_width(2))])
            .map_err(text)?
            .label("truth")
            .legend(legend_line(BLACK.stroke_width(2)));
    }
    for e in &result.entries {
        let color = laser_color(e.estimator);
        let points: Vec<Vector2<f64>> = e.trajectory.iter().map(|p| p.translation).collect();
        chart
            .draw_series([path_element(&points, color.stroke_width(1))])
            .map_err(text)?
            .label(e.estimator.name())
            .legend(legend_line(color.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

fn draw_pose_graph<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &LaserComparison,
) -> DrawResult {
    let nodes: Vec<Vector2<f64>> = result.graph_nodes.iter().map(|p| p.translation).collect();
    let mut chart = map_chart(
        area,
        &format!("Pose graph: {}", result.source),
        &nodes,
        (820.0, 620.0),
    )?;
    let color = laser_color(LaserEstimator::PoseGraph);
    chart
        .draw_series([path_element(&nodes, color.stroke_width(1))])
        .map_err(text)?
        .label("nodes (final solution)")
        .legend(legend_line(color.stroke_width(2)));
    let min_weight = result.config.graph.min_weight;
    for (label, edge_color, pick) in [
        ("kept closures", KEPT, 0),
        ("down-weighted closures", DOWNWEIGHTED, 1),
        ("retracted closures", RETRACTED, 2),
    ] {
        let edges: Vec<PathElement<(f64, f64)>> = result
            .closures
            .iter()
            .filter(|c| {
                let kind = if c.retracted {
                    2
                } else if c.weight < min_weight {
                    1
                } else {
                    0
                };
                kind == pick
            })
            .filter_map(|c| {
                let (a, b) = (nodes.get(c.anchor)?, nodes.get(c.node)?);
                Some(path_element(&[*a, *b], edge_color.mix(0.8).stroke_width(1)))
            })
            .collect();
        if edges.is_empty() {
            continue;
        }
        chart
            .draw_series(edges)
            .map_err(text)?
            .label(label)
            .legend(legend_line(edge_color.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

/// The polylines of `path` inside `x` and `y`: a path leaving the view is
/// cut where it leaves, so nothing is drawn outside the plot.
fn clipped(path: &[Vector2<f64>], x: &Range<f64>, y: &Range<f64>) -> Vec<Vec<Vector2<f64>>> {
    let inside = |p: &Vector2<f64>| x.contains(&p.x) && y.contains(&p.y);
    let mut out: Vec<Vec<Vector2<f64>>> = Vec::new();
    let mut current = Vec::new();
    for p in path {
        if inside(p) {
            current.push(*p);
        } else if !current.is_empty() {
            out.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

/// Half the side of the loop-closure panels' view around the node, m:
/// the last stretch of the drive and the ellipse, not the whole map.
const CLOSURE_VIEW_HALF_SIDE: f64 = 6.0;

fn draw_loop_closure<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &LaserComparison,
    stream: &Stream,
) -> DrawResult {
    let view = result.largest_closure.as_ref().ok_or("no loop closure")?;
    let particles = view.particles.as_ref().ok_or("no particles around it")?;
    let panels = area.split_evenly((1, 2));
    let sides = [
        (
            "just before",
            &view.graph_before,
            view.belief_before,
            &particles[0],
        ),
        (
            "just after",
            &view.graph_after,
            view.belief_after,
            &particles[1],
        ),
    ];
    let ellipse_of = |belief: &diptych_laser_graph::NodeBelief| {
        belief
            .covariance
            .and_then(|c| ellipse_points(&belief.pose, &c, 72))
            .unwrap_or_default()
    };
    // One view for both panels: around the node before the closure, wide
    // enough for both ellipses and the node after it.
    let centre = view.belief_before.pose.translation;
    let reach = ellipse_of(&view.belief_before)
        .iter()
        .chain(&ellipse_of(&view.belief_after))
        .chain([&view.belief_after.pose.translation])
        .map(|p| (p - centre).abs().max() * 1.2)
        .fold(CLOSURE_VIEW_HALF_SIDE, f64::max);
    let corners = [
        centre - Vector2::repeat(reach),
        centre + Vector2::repeat(reach),
    ];
    let (xr, yr) = equal_ranges(&corners, 500.0, 430.0);
    for (panel, (label, graph, belief, cloud)) in panels.iter().zip(sides) {
        let ellipse = ellipse_of(&belief);
        let mut chart = map_chart(
            panel,
            &format!("{label} the loop closure (step {})", view.step),
            &corners,
            (500.0, 430.0),
        )?;
        let truth = stream
            .truth
            .as_ref()
            .and_then(|t| t.poses.get(view.step + 1).copied().flatten());
        let color = laser_color(LaserEstimator::PoseGraphOnline);
        let nodes: Vec<Vector2<f64>> = graph.iter().map(|p| p.translation).collect();
        let pieces: Vec<PathElement<(f64, f64)>> = clipped(&nodes, &xr, &yr)
            .iter()
            .map(|piece| path_element(piece, color.stroke_width(3)))
            .collect();
        chart
            .draw_series(pieces)
            .map_err(text)?
            .label("pose graph nodes (iSAM2)")
            .legend(legend_line(color.stroke_width(3)));
        draw_particle_paths(&mut chart, cloud, &xr, &yr)?;
        if !ellipse.is_empty() {
            chart
                .draw_series([path_element(&ellipse, BLACK.stroke_width(2))])
                .map_err(text)?
                .label(format!("node {} 95% ellipse", view.node))
                .legend(legend_line(BLACK.stroke_width(2)));
        }
        let at = belief.pose.translation;
        chart
            .draw_series([Cross::new((at.x, at.y), 6, BLACK.stroke_width(2))])
            .map_err(text)?;
        if let Some(t) = truth {
            chart
                .draw_series([TriangleMarker::new((t.x(), t.y()), 7, BLACK.filled())])
                .map_err(text)?
                .label("true pose")
                .legend(|(x, y)| TriangleMarker::new((x + 10, y), 5, BLACK.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(text)?;
    }
    Ok(())
}

fn draw_particle_paths<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    cloud: &ParticlePaths,
    xr: &Range<f64>,
    yr: &Range<f64>,
) -> DrawResult {
    let color = laser_color(LaserEstimator::GridFastSlam);
    let pieces: Vec<PathElement<(f64, f64)>> = cloud
        .paths
        .iter()
        .flat_map(|path| {
            let points: Vec<Vector2<f64>> = path.iter().map(|p| p.translation).collect();
            clipped(&points, xr, yr)
        })
        .map(|piece| path_element(&piece, color.mix(0.5).stroke_width(1)))
        .collect();
    chart
        .draw_series(pieces)
        .map_err(text)?
        .label(format!(
            "grid FastSLAM: {} particle paths",
            cloud.paths.len()
        ))
        .legend(legend_line(color.stroke_width(2)));
    let ends: Vec<Se2> = cloud
        .paths
        .iter()
        .filter_map(|p| p.last().copied())
        .collect();
    chart
        .draw_series(
            ends.iter()
                .filter(|p| xr.contains(&p.x()) && yr.contains(&p.y()))
                .map(|p| Circle::new((p.x(), p.y()), 3, color.filled())),
        )
        .map_err(text)?;
    Ok(())
}

fn draw_relations<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &LaserComparison,
) -> DrawResult {
    let panels = area.split_evenly((1, 2));
    type Get = fn(&crate::RelationsScore) -> crate::MeanStd;
    let quantities: [(&str, Get); 2] = [
        ("translation (m)", |r| r.abs_translation_m),
        ("rotation (deg)", |r| r.abs_rotation_deg),
    ];
    let scored: Vec<_> = result
        .entries
        .iter()
        .filter_map(|e| e.relations.as_ref().map(|r| (e.estimator, r)))
        .collect();
    for (panel, (label, get)) in panels.iter().zip(quantities) {
        let top = scored
            .iter()
            .map(|(_, r)| get(r).mean + get(r).std)
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
            .max(1e-9);
        let n = scored.len() as f64;
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("Relations error, {label}"), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(10)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..n - 0.5, 0.0..top * 1.3)
            .map_err(text)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(label)
            .draw()
            .map_err(text)?;
        for (i, (estimator, r)) in scored.iter().enumerate() {
            let x = i as f64;
            let v = get(r);
            let color = laser_color(*estimator);
            chart
                .draw_series([Rectangle::new(
                    [(x - 0.35, 0.0), (x + 0.35, v.mean)],
                    color.filled(),
                )])
                .map_err(text)?;
            chart
                .draw_series([PathElement::new(
                    vec![(x, v.mean), (x, v.mean + v.std)],
                    BLACK.stroke_width(1),
                )])
                .map_err(text)?;
            let style = ("sans-serif", 12).into_font().color(&BLACK);
            chart
                .draw_series([
                    Text::new(
                        estimator.name().to_string(),
                        (x - 0.45, top * 1.25),
                        style.clone(),
                    ),
                    Text::new(format!("{:.4}", v.mean), (x - 0.3, top * 1.17), style),
                ])
                .map_err(text)?;
        }
    }
    Ok(())
}

/// Bins of the time-per-scan figure.
const TIME_BINS: usize = 100;

fn draw_time_per_scan<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    result: &LaserComparison,
    stream: &Stream,
) -> DrawResult {
    let series: Vec<(LaserEstimator, Vec<(f64, f64)>)> = result
        .entries
        .iter()
        .filter(|e| !e.step_time_s.is_empty())
        .map(|e| (e.estimator, binned_scan_times(&e.step_time_s, stream)))
        .collect();
    let scans = result.scans.max(1) as f64;
    let values = series.iter().flat_map(|(_, s)| s.iter().map(|(_, v)| *v));
    let mut chart = ChartBuilder::on(area)
        .caption("Time per scan", ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..scans, positive_range(values).log_scale())
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc("scan")
        .y_desc("time (ms)")
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()
        .map_err(text)?;
    for (estimator, points) in series {
        let color = laser_color(estimator);
        chart
            .draw_series(LineSeries::new(
                points.into_iter().filter(|(_, v)| *v > 0.0),
                color.stroke_width(1),
            ))
            .map_err(text)?
            .label(estimator.name())
            .legend(legend_line(color.stroke_width(2)));
    }
    draw_legend(&mut chart)
}

/// Each scan's time (its step's and those since the previous scan's), ms,
/// averaged over about [`TIME_BINS`] bins of consecutive scans: `(scan
/// index at the bin's middle, mean ms)`.
fn binned_scan_times(step_time_s: &[f64], stream: &Stream) -> Vec<(f64, f64)> {
    let mut per_scan = Vec::new();
    let mut pending = 0.0;
    for (step, t) in stream.steps.iter().zip(step_time_s) {
        pending += t;
        if step.scan.is_some() {
            per_scan.push(1e3 * pending);
            pending = 0.0;
        }
    }
    let width = per_scan.len().div_ceil(TIME_BINS).max(1);
    per_scan
        .chunks(width)
        .enumerate()
        .map(|(b, chunk)| {
            (
                (b * width) as f64 + 0.5 * chunk.len() as f64,
                chunk.iter().sum::<f64>() / chunk.len() as f64,
            )
        })
        .collect()
}
