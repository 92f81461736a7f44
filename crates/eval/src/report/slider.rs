//! The step slider of a report: two canvases drawn from inline JSON, the
//! Gaussian (or pose-graph) estimator on the left, the particle filter on
//! the right, at the step the slider chooses.
//!
//! Each frame holds the left estimator's pose and 95% position ellipse and
//! the particles' positions; a frame may also hold a whole path for either
//! side (the pose graph's nodes as estimated at that step, the best
//! particle's path), drawn instead of the path of the poses of the frames so
//! far. Coordinates are the world frame's, m, rounded to the millimetre.
//!
//! Opened with `?selftest=1`, the page moves its own slider, checks that
//! the drawing changed, and writes `data-selftest="pass"` (or
//! `fail: <reason>`) on `<body>`; the browser check of the crate reads it.

use crate::EvalError;
use diptych_geometry::Se2;
use nalgebra::Vector2;
use serde::Serialize;

pub(crate) fn round(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

pub(crate) fn point(p: &Vector2<f64>) -> [f64; 2] {
    [round(p.x), round(p.y)]
}

pub(crate) fn pose(p: &Se2) -> [f64; 3] {
    [round(p.x()), round(p.y()), round(p.theta())]
}

/// One position of the slider.
#[derive(Serialize)]
pub(crate) struct Frame {
    /// The trajectory pose index shown (0: the initial pose).
    pub step: usize,
    /// Its time, s.
    pub time: f64,
    /// The true pose, on a simulated world.
    pub truth: Option<[f64; 3]>,
    /// The left estimator's pose.
    pub gaussian: Option<[f64; 3]>,
    /// Its 95% position ellipse.
    pub ellipse: Option<Vec<[f64; 2]>>,
    /// The particles' positions.
    pub particles: Vec<[f64; 2]>,
    /// The left estimator's whole path as estimated at this step (empty:
    /// the path of the frames' poses so far is drawn).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub left_path: Vec<[f64; 2]>,
    /// The right side's path at this step (empty: none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub right_path: Vec<[f64; 2]>,
}

/// The slider's data.
#[derive(Serialize)]
pub(crate) struct SliderData {
    /// The left estimator's name and `#rrggbb` colour.
    pub left_name: String,
    pub left_color: String,
    /// The right one's.
    pub right_name: String,
    pub right_color: String,
    /// What the left caption says is drawn.
    pub left_caption: String,
    /// What the right caption says is drawn.
    pub right_caption: String,
    /// True landmarks, drawn as crosses on both sides.
    pub landmarks: Vec<[f64; 2]>,
    /// The frames, in step order.
    pub frames: Vec<Frame>,
}

/// The slider's section of the page: its heading, the range input, the two
/// canvases, the data and the script.
pub(crate) fn slider_html(data: &SliderData) -> Result<String, EvalError> {
    let json = serde_json::to_string(data)?.replace("</", "<\\/");
    Ok(format!(
        "<h2>Step by step</h2>\n<div id=\"slider-box\"><input type=\"range\" id=\"step\" min=\"0\" max=\"0\" value=\"0\"> <span id=\"step-label\"></span></div>\n<div class=\"panels\"><figure><canvas id=\"left\" width=\"480\" height=\"420\"></canvas><figcaption id=\"left-caption\"></figcaption></figure><figure><canvas id=\"right\" width=\"480\" height=\"420\"></canvas><figcaption id=\"right-caption\"></figcaption></figure></div>\n<script type=\"application/json\" id=\"slider-data\">{json}</script>\n<script>{SCRIPT}</script>\n"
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
  document.getElementById('left-caption').textContent = data.left_name + ': ' + data.left_caption;
  document.getElementById('right-caption').textContent = data.right_name + ': ' + data.right_caption;
  slider.max = String(Math.max(frames.length - 1, 0));
  var pts = data.landmarks.slice();
  frames.forEach(function (f) {
    if (f.truth) { pts.push(f.truth); }
    if (f.gaussian) { pts.push(f.gaussian); }
    f.particles.forEach(function (p) { pts.push(p); });
    (f.left_path || []).forEach(function (p) { pts.push(p); });
    (f.right_path || []).forEach(function (p) { pts.push(p); });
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
    var est = f.left_path || frames.slice(0, i + 1).map(function (g) { return g.gaussian; }).filter(Boolean);
    path(left, tl, est, data.left_color, 2);
    if (f.ellipse) { path(left, tl, f.ellipse, data.left_color, 1.5); }
    if (f.gaussian) { var q = tl(f.gaussian); left.fillStyle = data.left_color; left.fillRect(q[0] - 3, q[1] - 3, 6, 6); }
    background(right, tr, i);
    if (f.right_path) { path(right, tr, f.right_path, data.right_color, 1.5); }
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
