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
use crate::EvalError;
use crate::estimators::EstimatorKind;
use crate::plots::{Figure, GAUSSIAN_PREFERENCE, estimator_hex, position_ellipse};
use crate::results::{ComparisonResult, RunRecord};
use diptych_geometry::Se2;
use nalgebra::Vector2;
use serde::Serialize;

/// Most particles drawn per frame.
const MAX_PARTICLES: usize = 200;

fn round(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn point(p: &Vector2<f64>) -> [f64; 2] {
    [round(p.x), round(p.y)]
}

fn pose(p: &Se2) -> [f64; 3] {
    [round(p.x()), round(p.y()), round(p.theta())]
}

#[derive(Serialize)]
struct Frame {
    step: usize,
    time: f64,
    truth: Option<[f64; 3]>,
    gaussian: Option<[f64; 3]>,
    ellipse: Option<Vec<[f64; 2]>>,
    particles: Vec<[f64; 2]>,
}

#[derive(Serialize)]
struct SliderData {
    left_name: String,
    left_color: String,
    right_name: String,
    right_color: String,
    landmarks: Vec<[f64; 2]>,
    frames: Vec<Frame>,
}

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
            }
        })
        .collect();
    SliderData {
        left_name: gaussian.map_or_else(|| "none".into(), |g| g.estimator.to_string()),
        left_color: gaussian.map_or_else(|| "#444444".into(), |g| estimator_hex(g.estimator)),
        right_name: particles.map_or_else(|| "none".into(), |p| p.estimator.to_string()),
        right_color: particles.map_or_else(|| "#444444".into(), |p| estimator_hex(p.estimator)),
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
    let data = serde_json::to_string(&slider_data(result))?.replace("</", "<\\/");
    let mut body = String::from("<h2>Summary</h2>\n<pre id=\"summary\">");
    body.push_str(&escape(&result.summary_table()));
    body.push_str(
        "</pre>\n<p>Per-run values: <code>metrics.csv</code>, <code>metrics.json</code>.</p>\n",
    );
    body.push_str(
        "<h2>Step by step</h2>\n<div id=\"slider-box\"><input type=\"range\" id=\"step\" min=\"0\" max=\"0\" value=\"0\"> <span id=\"step-label\"></span></div>\n<div class=\"panels\"><figure><canvas id=\"left\" width=\"480\" height=\"420\"></canvas><figcaption id=\"left-caption\"></figcaption></figure><figure><canvas id=\"right\" width=\"480\" height=\"420\"></canvas><figcaption id=\"right-caption\"></figcaption></figure></div>\n",
    );
    body.push_str("<h2>Figures</h2>\n");
    for f in figures {
        body.push_str(&format!(
            "<figure class=\"plot\" id=\"fig-{}\">{}<figcaption>{}</figcaption></figure>\n",
            f.name,
            inline_svg(&f.svg),
            escape(&f.caption)
        ));
    }
    body.push_str(&format!(
        "<script type=\"application/json\" id=\"slider-data\">{data}</script>\n<script>{SCRIPT}</script>\n"
    ));
    Ok(page(
        &format!("diptych compare: {}", result.source),
        "data-selftest=\"pending\"",
        &body,
    ))
}

const SCRIPT: &str = r#"
(function () {
  'use strict';
  var data = JSON.parse(document.getElementById('slider-data').textContent);
  var frames = data.frames;
  var slider = document.getElementById('step');
  var label = document.getElementById('step-label');
  var canvases = [document.getElementById('left'), document.getElementById('right')];
  document.getElementById('left-caption').textContent = data.left_name + ': pose estimate and 95% position ellipse';
  document.getElementById('right-caption').textContent = data.right_name + ': particles';
  slider.max = String(Math.max(frames.length - 1, 0));
  var pts = data.landmarks.slice();
  frames.forEach(function (f) {
    if (f.truth) { pts.push(f.truth); }
    if (f.gaussian) { pts.push(f.gaussian); }
    f.particles.forEach(function (p) { pts.push(p); });
  });
  var lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
  pts.forEach(function (p) {
    lo[0] = Math.min(lo[0], p[0]); lo[1] = Math.min(lo[1], p[1]);
    hi[0] = Math.max(hi[0], p[0]); hi[1] = Math.max(hi[1], p[1]);
  });
  if (!isFinite(lo[0])) { lo = [-1, -1]; hi = [1, 1]; }
  function view(c) {
    var pad = 15;
    var s = Math.min((c.width - 2 * pad) / Math.max(hi[0] - lo[0], 1), (c.height - 2 * pad) / Math.max(hi[1] - lo[1], 1));
    return function (p) { return [pad + (p[0] - lo[0]) * s, c.height - pad - (p[1] - lo[1]) * s]; };
  }
  function path(ctx, tf, points, color, width) {
    if (points.length < 2) { return; }
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.beginPath();
    points.forEach(function (p, i) { var q = tf(p); if (i === 0) { ctx.moveTo(q[0], q[1]); } else { ctx.lineTo(q[0], q[1]); } });
    ctx.stroke();
  }
  function background(ctx, tf, i) {
    ctx.fillStyle = '#fff'; ctx.fillRect(0, 0, ctx.canvas.width, ctx.canvas.height);
    ctx.strokeStyle = '#999'; ctx.lineWidth = 1;
    data.landmarks.forEach(function (l) {
      var q = tf(l); ctx.beginPath();
      ctx.moveTo(q[0] - 3, q[1] - 3); ctx.lineTo(q[0] + 3, q[1] + 3); ctx.moveTo(q[0] - 3, q[1] + 3); ctx.lineTo(q[0] + 3, q[1] - 3);
      ctx.stroke();
    });
    var truth = frames.slice(0, i + 1).map(function (f) { return f.truth; }).filter(Boolean);
    path(ctx, tf, truth, '#000', 1.5);
    var t = frames[i].truth;
    if (t) { var q = tf(t); ctx.fillStyle = '#000'; ctx.beginPath(); ctx.arc(q[0], q[1], 4, 0, 2 * Math.PI); ctx.fill(); }
  }
  function draw(i) {
    var f = frames[i];
    if (!f) { return; }
    var left = canvases[0].getContext('2d'), right = canvases[1].getContext('2d');
    var tl = view(canvases[0]), tr = view(canvases[1]);
    background(left, tl, i);
    var est = frames.slice(0, i + 1).map(function (g) { return g.gaussian; }).filter(Boolean);
    path(left, tl, est, data.left_color, 2);
    if (f.ellipse) { path(left, tl, f.ellipse, data.left_color, 1.5); }
    if (f.gaussian) { var q = tl(f.gaussian); left.fillStyle = data.left_color; left.fillRect(q[0] - 3, q[1] - 3, 6, 6); }
    background(right, tr, i);
    right.fillStyle = data.right_color;
    f.particles.forEach(function (p) { var q = tr(p); right.fillRect(q[0] - 1.5, q[1] - 1.5, 3, 3); });
    label.textContent = 'step ' + f.step + ' (t = ' + f.time + ' s)';
    document.body.setAttribute('data-drawn-step', String(f.step));
  }
  slider.addEventListener('input', function () { draw(Number(slider.value)); });
  draw(0);
  if (new URLSearchParams(window.location.search).get('selftest') === '1') {
    var verdict;
    try {
      if (frames.length < 2) { throw new Error('fewer than two frames'); }
      var before = canvases.map(function (c) { return c.toDataURL(); }).join('');
      var stepBefore = document.body.getAttribute('data-drawn-step');
      slider.value = String(frames.length - 1);
      slider.dispatchEvent(new Event('input'));
      var after = canvases.map(function (c) { return c.toDataURL(); }).join('');
      var stepAfter = document.body.getAttribute('data-drawn-step');
      if (stepAfter === stepBefore) { throw new Error('the drawn step did not change'); }
      if (after === before) { throw new Error('the drawing did not change'); }
      verdict = 'pass';
    } catch (e) {
      verdict = 'fail: ' + e.message;
    }
    document.body.setAttribute('data-selftest', verdict);
  }
})();
"#;
