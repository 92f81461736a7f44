//! `report.html`: one self-contained page (no network) with the summary
//! table, the figures as inline SVG and a step slider that draws, on two
//! canvases from inline JSON, the Gaussian estimator's pose and 95% ellipse
//! (iSAM2, else EKF-SLAM, else the batch smoother's path) beside FastSLAM's
//! particles at the chosen step.
//!
//! Opened with `?selftest=1`, the page moves its own slider, checks that
//! the drawing changed, and writes `data-selftest="pass"` (or
//! `fail: <reason>`) on `<body>`; the browser check of the crate reads it.

use super::page::{escape, page};
use super::slider::{Frame, SliderData, point, pose, round, slider_html};
use crate::EvalError;
use crate::estimators::EstimatorKind;
use crate::plots::{Figure, GAUSSIAN_PREFERENCE, estimator_hex, position_ellipse};
use crate::results::{ComparisonResult, RunRecord};

/// Most particles drawn per frame.
const MAX_PARTICLES: usize = 200;

/// The steps shown by the slider: those with particles when a particle
/// filter ran, else about `slider_frames` evenly spaced steps.
fn frame_steps(result: &ComparisonResult, particles: Option<&RunRecord>) -> Vec<usize> {
    match particles {
        Some(r) if !r.particle_frames.is_empty() => {
            r.particle_frames.iter().map(|f| f.step).collect()
        }
        _ => {
            let stride = result
                .steps
                .div_ceil(result.config.slider_frames.max(1))
                .max(1);
            let mut steps: Vec<usize> = (0..=result.steps).step_by(stride).collect();
            if steps.last() != Some(&result.steps) {
                steps.push(result.steps);
            }
            steps
        }
    }
}

fn slider_data(result: &ComparisonResult) -> SliderData {
    let particles = [EstimatorKind::FastSlam2, EstimatorKind::FastSlam1]
        .into_iter()
        .find_map(|k| result.record(k, 0));
    let gaussian = GAUSSIAN_PREFERENCE
        .into_iter()
        .chain([EstimatorKind::Batch])
        .find_map(|k| result.record(k, 0));
    let truth_at = |k: usize| {
        result
            .truth
            .as_ref()
            .and_then(|t| t.poses.get(k).copied().flatten())
    };
    let frames = frame_steps(result, particles)
        .into_iter()
        .map(|k| {
            let online = gaussian.and_then(|g| g.online.get(k));
            let gaussian_pose = online
                .map(|s| s.pose)
                .or_else(|| gaussian.and_then(|g| g.trajectory.get(k).copied()));
            let cloud = particles
                .and_then(|r| r.particle_frames.iter().find(|f| f.step == k))
                .map(|f| {
                    let stride = f.particles.len().div_ceil(MAX_PARTICLES).max(1);
                    f.particles
                        .iter()
                        .step_by(stride)
                        .map(|p| point(&p.pose.translation))
                        .collect()
                })
                .unwrap_or_default();
            Frame {
                step: k,
                time: round(result.pose_times.get(k).copied().unwrap_or(k as f64)),
                truth: truth_at(k).map(|p| pose(&p)),
                gaussian: gaussian_pose.map(|p| pose(&p)),
                ellipse: online
                    .and_then(|s| position_ellipse(s, 36))
                    .map(|e| e.iter().map(point).collect()),
                particles: cloud,
                left_path: Vec::new(),
                right_path: Vec::new(),
            }
        })
        .collect();
    SliderData {
        left_name: gaussian.map_or_else(|| "none".into(), |g| g.estimator.to_string()),
        left_color: gaussian.map_or_else(|| "#444444".into(), |g| estimator_hex(g.estimator)),
        right_name: particles.map_or_else(|| "none".into(), |p| p.estimator.to_string()),
        right_color: particles.map_or_else(|| "#444444".into(), |p| estimator_hex(p.estimator)),
        left_caption: "pose estimate and 95% position ellipse".into(),
        right_caption: "particles".into(),
        landmarks: result
            .truth
            .as_ref()
            .map_or_else(Vec::new, |t| t.landmarks.values().map(point).collect()),
        frames,
    }
}

/// Strips an XML declaration so the SVG can be inlined.
fn inline_svg(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

/// The whole page.
pub fn report_html(result: &ComparisonResult, figures: &[Figure]) -> Result<String, EvalError> {
    let mut body = String::from("<h2>Summary</h2>\n<pre id=\"summary\">");
    body.push_str(&escape(&result.summary_table()));
    body.push_str(
        "</pre>\n<p>Per-run values: <code>metrics.csv</code>, <code>metrics.json</code>.</p>\n",
    );
    body.push_str(&slider_html(&slider_data(result))?);
    body.push_str("<h2>Figures</h2>\n");
    for f in figures {
        body.push_str(&format!(
            "<figure class=\"plot\" id=\"fig-{}\">{}<figcaption>{}</figcaption></figure>\n",
            f.name,
            inline_svg(&f.svg),
            escape(&f.caption)
        ));
    }
    Ok(page(
        &format!("diptych compare: {}", result.source),
        "data-selftest=\"pending\"",
        &body,
    ))
}
