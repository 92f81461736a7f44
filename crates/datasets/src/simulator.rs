//! A seeded simulator of planar SLAM streams with full ground truth.
//!
//! A world is a route (a program of constant-speed straights and arcs) and a
//! landmark field placed around it. The robot follows the route; the stream
//! reports what its sensors measured:
//!
//! - Motion: the robot is commanded the route's `(v, omega)`. With
//!   [`ControlKind::Velocity`] every control is the commanded piece with the
//!   measurement noise of the velocity model added (`v + e_v`,
//!   `omega + e_omega`, variances `a1 v^2 + a2 omega^2` and
//!   `a3 v^2 + a4 omega^2`), and the true pose turns by a further `gamma dt`
//!   (variance `a5 v^2 + a6 omega^2`), Probabilistic Robotics' final
//!   rotation. With [`ControlKind::Odometry`] each step carries one measured
//!   increment `delta_true * Exp(n)`, `n ~ N(0, diag(odometry_sigmas^2))`.
//!   This is the usual "measured = true + noise" convention: the true path
//!   is the commanded one (up to `gamma`), the controls are noisy. The
//!   stream's motion model declares the nominal noise; the noise actually
//!   applied has its standard deviations multiplied by
//!   [`SimConfig::noise_scale`] (0 gives exact controls, 2 an estimator
//!   that underestimates its motion noise by a factor 2).
//! - Sensing: every landmark inside the sensor's range and field of view is
//!   detected with probability [`SimConfig::detection_probability`] and
//!   measured with the sensor's noise (standard deviations multiplied by
//!   [`SimConfig::measurement_noise_scale`]). Each step adds a Poisson
//!   number (mean [`SimConfig::clutter_rate`]) of false detections, uniform
//!   in the sensor's footprint (uniform in area). A step's observations are
//!   sorted by bearing, as a scanning sensor reports them, so that their
//!   order says nothing about which are clutter.
//! - Observations carry their true landmark (`landmark: Some(id)`, `None`
//!   for clutter), for estimators run with known association; the same is in
//!   `truth.associations`. Truth also holds every pose and every landmark.
//!
//! Randomness: the landmark field, the motion noise and the sensing each draw
//! from their own [`ChaCha8Rng`] stream of [`SimConfig::seed`], so changing
//! the motion noise does not move the landmarks.

use diptych_core::stream::{GroundTruth, Observation, Sensor, SensorKind, Step, Stream};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::motion::{OdometryControl, OdometryModel, VelocityControl, VelocityModel};
use diptych_models::noise::standard_normal;
use diptych_models::{AnyMotionModel, Control, MeasurementModel, MotionModel};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Why a simulator configuration is rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("simulator configuration: {0}")]
pub struct SimConfigError(pub String);

/// One constant-velocity piece of a route.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s.
    pub omega: f64,
    /// Duration, s.
    pub duration: f64,
}

/// The path the robot is commanded to drive, at the configured speed. Every
/// route is closed: noise-free, the robot ends where and as it started.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Route {
    /// A rectangle with rounded corners driven counter-clockwise, starting
    /// mid-way along its first long side: one long loop closing at the start.
    Loop {
        /// Side along x, m.
        length: f64,
        /// Side along y, m.
        width: f64,
        /// Radius of the rounded corners, m.
        corner_radius: f64,
        /// Times round.
        laps: usize,
    },
    /// A counter-clockwise circle then a clockwise one, tangent at the start.
    FigureEight {
        /// Radius of each circle, m.
        radius: f64,
        /// Times round the eight.
        laps: usize,
    },
    /// Streets of a 2 x 2 block grid: two different closed tours through the
    /// inner streets per lap, so that every street is revisited from both
    /// sides and in both directions.
    Manhattan {
        /// Side of a block, m.
        block: f64,
        /// Radius of the rounded street corners, m.
        corner_radius: f64,
        /// Laps (each lap is both tours).
        laps: usize,
    },
}

/// How the landmarks are placed, within the route's bounding box grown by
/// [`SimWorld::margin`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LandmarkField {
    /// Independent uniform positions.
    Uniform {
        /// Number of landmarks.
        count: usize,
    },
    /// Gaussian clusters around uniform centres.
    Clustered {
        /// Number of clusters.
        clusters: usize,
        /// Landmarks per cluster.
        per_cluster: usize,
        /// Standard deviation of each coordinate about the centre, m.
        spread: f64,
    },
    /// Pairs of landmarks a small distance apart, uniform pair centres and
    /// orientations: seen from afar the two are easily confused.
    ClosePairs {
        /// Number of pairs.
        pairs: usize,
        /// Distance between the two landmarks of a pair, m.
        separation: f64,
    },
}

/// A route with its landmark field.
#[derive(Clone, Debug, PartialEq)]
pub struct SimWorld {
    /// Preset or user name, used in the stream's name.
    pub name: String,
    /// The route.
    pub route: Route,
    /// The landmark field.
    pub landmarks: LandmarkField,
    /// How far beyond the route's bounding box landmarks are placed, m.
    pub margin: f64,
}

/// The world presets: `(name, description)`.
pub const SIM_WORLDS: [(&str, &str); 3] = [
    (
        "loop",
        "one 60 x 30 m rounded-rectangle loop back to the start, 80 uniform landmarks",
    ),
    (
        "figure8",
        "two laps of a figure eight of 12 m circles, 30 close landmark pairs (0.8 m apart)",
    ),
    (
        "manhattan",
        "two laps of two tours of a 2 x 2 grid of 25 m blocks, 20 clusters of 4 landmarks",
    ),
];

impl SimWorld {
    /// A preset by name (see [`SIM_WORLDS`]).
    pub fn from_name(name: &str) -> Option<Self> {
        let (route, landmarks) = match name {
            "loop" => (
                Route::Loop {
                    length: 60.0,
                    width: 30.0,
                    corner_radius: 5.0,
                    laps: 1,
                },
                LandmarkField::Uniform { count: 80 },
            ),
            "figure8" => (
                Route::FigureEight {
                    radius: 12.0,
                    laps: 2,
                },
                LandmarkField::ClosePairs {
                    pairs: 30,
                    separation: 0.8,
                },
            ),
            "manhattan" => (
                Route::Manhattan {
                    block: 25.0,
                    corner_radius: 4.0,
                    laps: 2,
                },
                LandmarkField::Clustered {
                    clusters: 20,
                    per_cluster: 4,
                    spread: 1.5,
                },
            ),
            _ => return None,
        };
        Some(Self {
            name: name.to_string(),
            route,
            landmarks,
            margin: 8.0,
        })
    }
}

/// What the simulated robot reports as controls.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlKind {
    /// [`Control::Velocity`] pieces (several per step where the route
    /// changes within a step).
    Velocity,
    /// One [`Control::Odometry`] increment per step.
    Odometry,
}

/// The simulator's configuration. [`Default`] is the `loop` world with a
/// 1 m/s robot stepping at 2 Hz and a 12 m, +-70 degree range-bearing sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// Seed of every random draw.
    pub seed: u64,
    /// Route and landmarks.
    pub world: SimWorld,
    /// Forward speed along the route, m/s.
    pub speed: f64,
    /// Time between steps, s.
    pub dt: f64,
    /// Kind of reported controls.
    pub control: ControlKind,
    /// Nominal velocity-model noise `alpha1..alpha6` ([`ControlKind::Velocity`]).
    pub alphas: [f64; 6],
    /// Nominal per-step standard deviations of the odometry increment over
    /// `[x, y, theta]` (m, m, rad) ([`ControlKind::Odometry`]).
    pub odometry_sigmas: [f64; 3],
    /// Multiplier of the motion noise standard deviations actually applied.
    pub noise_scale: f64,
    /// The landmark sensor, with its nominal noise.
    pub sensor: Sensor,
    /// Multiplier of the measurement noise standard deviations actually applied.
    pub measurement_noise_scale: f64,
    /// Probability that a landmark in view is detected.
    pub detection_probability: f64,
    /// Mean number of false detections per look (Poisson).
    pub clutter_rate: f64,
    /// The sensor looks at every `sense_every`-th step (1: every step);
    /// the other steps carry controls only and are marked as no look.
    pub sense_every: usize,
    /// Declared covariance of the initial pose over `[x, y, theta]` (the
    /// initial pose itself is exact).
    pub initial_covariance: Matrix3<f64>,
}

impl Default for SimConfig {
    fn default() -> Self {
        let sigma_range: f64 = 0.1;
        let sigma_bearing = 1.0_f64.to_radians();
        Self {
            seed: 0,
            world: SimWorld::from_name("loop").unwrap_or_else(|| unreachable!("preset exists")),
            speed: 1.0,
            dt: 0.5,
            control: ControlKind::Velocity,
            alphas: [0.01, 0.001, 0.001, 0.01, 1e-5, 1e-5],
            odometry_sigmas: [0.02, 0.01, 0.5_f64.to_radians()],
            noise_scale: 1.0,
            sensor: Sensor {
                kind: SensorKind::RangeBearing,
                covariance: Matrix2::new(sigma_range.powi(2), 0.0, 0.0, sigma_bearing.powi(2)),
                min_range: 0.5,
                max_range: 12.0,
                half_fov: 70.0_f64.to_radians(),
                reliable_range: None,
                detection_probability: None,
            },
            measurement_noise_scale: 1.0,
            detection_probability: 0.9,
            clutter_rate: 0.2,
            sense_every: 1,
            initial_covariance: Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-8)),
        }
    }
}

/// Independent random streams of one seed.
const LANDMARK_STREAM: u64 = 1;
const MOTION_STREAM: u64 = 2;
const SENSING_STREAM: u64 = 3;

fn rng_stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// A turn of a quarter circle.
fn arc(speed: f64, radius: f64, angle: f64) -> Segment {
    Segment {
        v: speed,
        omega: angle.signum() * speed / radius,
        duration: angle.abs() * radius / speed,
    }
}

fn straight(speed: f64, length: f64) -> Segment {
    Segment {
        v: speed,
        omega: 0.0,
        duration: length / speed,
    }
}

/// Headings of grid moves, in quarter turns counter-clockwise from +x.
type Quarter = i32;
const EAST: Quarter = 0;
const NORTH: Quarter = 1;
const WEST: Quarter = 2;
const SOUTH: Quarter = 3;

/// Segments of a closed cycle of axis-aligned moves `(heading, length)`,
/// corners rounded with `radius`, starting mid-way along the first move.
fn rounded_cycle(
    moves: &[(Quarter, f64)],
    radius: f64,
    speed: f64,
) -> Result<Vec<Segment>, SimConfigError> {
    let n = moves.len();
    let turn = |i: usize| {
        let (from, to) = (moves[i].0, moves[(i + 1) % n].0);
        (to - from).rem_euclid(4)
    };
    let mut body = Vec::new();
    let mut first_half = None;
    for (i, &(_, street)) in moves.iter().enumerate() {
        let corners = [turn((i + n - 1) % n), turn(i)]
            .iter()
            .filter(|&&t| t != 0)
            .count();
        let length = street - radius * corners as f64;
        if length < 0.0 {
            return Err(SimConfigError(format!(
                "corner radius {radius} is too large for a {street} m street"
            )));
        }
        if i == 0 {
            first_half = Some(straight(speed, length / 2.0));
            body.push(straight(speed, length / 2.0));
        } else {
            body.push(straight(speed, length));
        }
        match turn(i) {
            0 => {}
            1 => body.push(arc(speed, radius, FRAC_PI_2)),
            3 => body.push(arc(speed, radius, -FRAC_PI_2)),
            _ => return Err(SimConfigError("a route may not reverse".into())),
        }
    }
    body.extend(first_half);
    Ok(body)
}

/// One tour of the 2 x 2 block grid: `(first, second)`.
fn manhattan_tours(block: f64) -> [Vec<(Quarter, f64)>; 2] {
    let tour = |headings: &[Quarter]| headings.iter().map(|&h| (h, block)).collect::<Vec<_>>();
    [
        tour(&[EAST, EAST, NORTH, NORTH, WEST, SOUTH, WEST, SOUTH]),
        tour(&[EAST, NORTH, EAST, NORTH, WEST, WEST, SOUTH, SOUTH]),
    ]
}

impl Route {
    /// The route's commanded segments at `speed`, and its starting pose.
    pub fn segments(&self, speed: f64) -> Result<(Se2, Vec<Segment>), SimConfigError> {
        match *self {
            Route::Loop {
                length,
                width,
                corner_radius,
                laps,
            } => {
                let moves = [
                    (EAST, length),
                    (NORTH, width),
                    (WEST, length),
                    (SOUTH, width),
                ];
                let cycle = rounded_cycle(&moves, corner_radius, speed)?;
                let start = Se2::new(length / 2.0, 0.0, 0.0);
                Ok((start, cycle.repeat(laps)))
            }
            Route::FigureEight { radius, laps } => {
                let eight = [arc(speed, radius, TAU), arc(speed, radius, -TAU)];
                Ok((Se2::new(0.0, 0.0, 0.0), eight.repeat(laps)))
            }
            Route::Manhattan {
                block,
                corner_radius,
                laps,
            } => {
                let moves = manhattan_tours(block).concat();
                let cycle = rounded_cycle(&moves, corner_radius, speed)?;
                Ok((Se2::new(block / 2.0, 0.0, 0.0), cycle.repeat(laps)))
            }
        }
    }
}

/// Splits the segments into steps of `dt`: the velocity pieces of each step.
/// The last step may be shorter.
fn pieces_per_step(segments: &[Segment], dt: f64) -> Vec<Vec<VelocityControl>> {
    let mut steps = Vec::new();
    let mut current: Vec<VelocityControl> = Vec::new();
    let mut room = dt;
    const EPS: f64 = 1e-9;
    for s in segments {
        let mut left = s.duration;
        while left > EPS {
            let piece = left.min(room);
            current.push(VelocityControl {
                v: s.v,
                omega: s.omega,
                dt: piece,
            });
            left -= piece;
            room -= piece;
            if room <= EPS {
                steps.push(std::mem::take(&mut current));
                room = dt;
            }
        }
    }
    if !current.is_empty() {
        steps.push(current);
    }
    steps
}

fn check_config(c: &SimConfig) -> Result<(), SimConfigError> {
    if c.sense_every == 0 {
        return Err(SimConfigError("sense_every must be at least 1".into()));
    }
    let positive = [("speed", c.speed), ("dt", c.dt)];
    if let Some((name, _)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        return Err(SimConfigError(format!(
            "{name} must be positive and finite"
        )));
    }
    let non_negative = [
        ("noise_scale", c.noise_scale),
        ("measurement_noise_scale", c.measurement_noise_scale),
        ("clutter_rate", c.clutter_rate),
        ("margin", c.world.margin),
    ];
    if let Some((name, _)) = non_negative
        .iter()
        .find(|(_, v)| !(v.is_finite() && *v >= 0.0))
    {
        return Err(SimConfigError(format!(
            "{name} must be non-negative and finite"
        )));
    }
    if !(0.0..=1.0).contains(&c.detection_probability) {
        return Err(SimConfigError(
            "detection_probability must be in [0, 1]".into(),
        ));
    }
    if c.alphas
        .iter()
        .chain(&c.odometry_sigmas)
        .any(|v| !(v.is_finite() && *v >= 0.0))
    {
        return Err(SimConfigError(
            "motion noise parameters must be non-negative and finite".into(),
        ));
    }
    if c.sensor.noise().is_err() {
        return Err(SimConfigError(
            "sensor covariance must be symmetric positive definite".into(),
        ));
    }
    check_world(&c.world)?;
    if !(c.sensor.min_range >= 0.0
        && c.sensor.max_range > c.sensor.min_range
        && c.sensor.half_fov > 0.0)
    {
        return Err(SimConfigError(
            "sensor needs 0 <= min_range < max_range and half_fov > 0".into(),
        ));
    }
    Ok(())
}

fn check_world(world: &SimWorld) -> Result<(), SimConfigError> {
    let lengths: Vec<f64> = match world.route {
        Route::Loop {
            length,
            width,
            corner_radius,
            ..
        } => vec![length, width, corner_radius],
        Route::FigureEight { radius, .. } => vec![radius],
        Route::Manhattan {
            block,
            corner_radius,
            ..
        } => vec![block, corner_radius],
    };
    if lengths.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(SimConfigError(
            "route dimensions must be positive and finite".into(),
        ));
    }
    let field = match world.landmarks {
        LandmarkField::Uniform { .. } => 0.0,
        LandmarkField::Clustered { spread, .. } => spread,
        LandmarkField::ClosePairs { separation, .. } => separation,
    };
    if !(field.is_finite() && field >= 0.0) {
        return Err(SimConfigError(
            "landmark spread or separation must be non-negative and finite".into(),
        ));
    }
    Ok(())
}

/// Runs the simulator.
pub fn simulate(config: &SimConfig) -> Result<Stream, SimConfigError> {
    check_config(config)?;
    let (start, segments) = config.world.route.segments(config.speed)?;
    let commanded = pieces_per_step(&segments, config.dt);
    let landmarks = place_landmarks(config, &start, &commanded);
    let mut motion_rng = rng_stream(config.seed, MOTION_STREAM);
    let mut sensing_rng = rng_stream(config.seed, SENSING_STREAM);
    let model = |alphas| VelocityModel::new(alphas).map_err(|e| SimConfigError(e.to_string()));
    let models = Models {
        exact: model([0.0; 6])?,
        nominal: model(config.alphas)?,
    };
    let mut pose = start;
    let mut poses = vec![Some(start)];
    let mut steps = Vec::with_capacity(commanded.len());
    let mut associations = Vec::with_capacity(commanded.len());
    let mut time = 0.0;
    for pieces in &commanded {
        let (next, controls) = drive(config, &models, &pose, pieces, &mut motion_rng);
        pose = next;
        time += pieces.iter().map(|p| p.dt).sum::<f64>();
        let looked = steps.len() % config.sense_every == config.sense_every - 1;
        let observations = if looked {
            sense(config, &pose, &landmarks, &mut sensing_rng)?
        } else {
            Vec::new()
        };
        associations.push(observations.iter().map(|o| o.landmark).collect());
        poses.push(Some(pose));
        steps.push(Step {
            time,
            controls,
            observations,
            looked,
            scan: None,
        });
    }
    let motion = match config.control {
        ControlKind::Velocity => AnyMotionModel::Velocity(models.nominal),
        ControlKind::Odometry => AnyMotionModel::Odometry(OdometryModel),
    };
    Ok(Stream {
        name: format!("sim-{}-seed{}", config.world.name, config.seed),
        initial_pose: start,
        initial_covariance: config.initial_covariance,
        initial_time: 0.0,
        motion,
        // The sensor as simulated: its detection probability within range.
        sensor: Some(Sensor {
            detection_probability: Some(config.detection_probability),
            ..config.sensor
        }),
        steps,
        truth: Some(GroundTruth {
            poses,
            landmarks,
            positions: Vec::new(),
            associations,
        }),
    })
}

/// The noise-free velocity model (exact arcs) and the nominal noisy one.
struct Models {
    exact: VelocityModel,
    nominal: VelocityModel,
}

/// Moves the true pose through one step and returns the reported controls.
fn drive(
    config: &SimConfig,
    models: &Models,
    pose: &Se2,
    pieces: &[VelocityControl],
    rng: &mut ChaCha8Rng,
) -> (Se2, Vec<Control>) {
    let s = config.noise_scale;
    match config.control {
        ControlKind::Velocity => {
            let Models { exact, nominal } = models;
            let mut pose = *pose;
            let mut controls = Vec::with_capacity(pieces.len());
            for u in pieces {
                let [var_v, var_omega, var_gamma] = nominal.control_variances(u);
                let gamma = s * var_gamma.sqrt() * standard_normal(rng);
                pose = exact
                    .predict(&pose, u)
                    .compose(&Se2::new(0.0, 0.0, gamma * u.dt));
                controls.push(Control::Velocity(VelocityControl {
                    v: u.v + s * var_v.sqrt() * standard_normal(rng),
                    omega: u.omega + s * var_omega.sqrt() * standard_normal(rng),
                    dt: u.dt,
                }));
            }
            (pose, controls)
        }
        ControlKind::Odometry => {
            let next = pieces
                .iter()
                .fold(*pose, |p, u| models.exact.predict(&p, u));
            let delta = pose.between(&next);
            let [sx, sy, st] = config.odometry_sigmas;
            let noise = Vector3::new(
                sx * standard_normal(rng),
                sy * standard_normal(rng),
                st * standard_normal(rng),
            ) * s;
            let covariance = Matrix3::from_diagonal(&Vector3::new(sx * sx, sy * sy, st * st));
            let measured = delta.retract(&noise);
            (
                next,
                vec![Control::Odometry(OdometryControl {
                    delta: measured,
                    covariance,
                })],
            )
        }
    }
}

/// Bearing of a measurement, for ordering.
fn bearing_of(kind: SensorKind, z: &Vector2<f64>) -> f64 {
    match kind {
        SensorKind::RangeBearing => z.y,
        SensorKind::Position2 => z.y.atan2(z.x),
    }
}

fn sense(
    config: &SimConfig,
    pose: &Se2,
    landmarks: &BTreeMap<u64, Vector2<f64>>,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Observation>, SimConfigError> {
    let sensor = &config.sensor;
    let model_error = |e: diptych_models::NoiseError| SimConfigError(e.to_string());
    let declared = sensor.model().map_err(model_error)?;
    // The noise actually applied: the declared standard deviations times
    // the scale (none at scale 0).
    let scale = config.measurement_noise_scale;
    let applied = (scale > 0.0)
        .then(|| {
            Sensor {
                covariance: sensor.covariance * (scale * scale),
                ..*sensor
            }
            .model()
        })
        .transpose()
        .map_err(model_error)?;
    let mut observations = Vec::new();
    for (&id, l) in landmarks {
        let d = pose.inverse_act(l);
        if !sensor.sees(&d) || rng.random::<f64>() >= config.detection_probability {
            continue;
        }
        let z = match &applied {
            Some(model) => model.sample(pose, l, rng),
            None => declared.predict(pose, l),
        };
        observations.push(Observation {
            z,
            landmark: Some(id),
        });
    }
    for _ in 0..clutter_count(config.clutter_rate, rng) {
        let d = random_in_footprint(sensor, rng);
        observations.push(Observation {
            z: declared.predict(&Se2::identity(), &d),
            landmark: None,
        });
    }
    observations
        .sort_by(|a, b| bearing_of(sensor.kind, &a.z).total_cmp(&bearing_of(sensor.kind, &b.z)));
    Ok(observations)
}

fn clutter_count(rate: f64, rng: &mut ChaCha8Rng) -> usize {
    match Poisson::new(rate) {
        // A Poisson draw is a non-negative whole number held in an f64.
        Ok(poisson) => poisson.sample(rng) as usize,
        Err(_) => 0,
    }
}

/// A point uniform (in area) in the sensor's footprint, body frame.
fn random_in_footprint(sensor: &Sensor, rng: &mut ChaCha8Rng) -> Vector2<f64> {
    let (r0, r1) = (sensor.min_range, sensor.max_range);
    let range = rng.random_range(r0 * r0..r1 * r1).sqrt();
    let half = sensor.half_fov.min(PI);
    let bearing = rng.random_range(-half..half);
    Vector2::new(range * bearing.cos(), range * bearing.sin())
}

/// Bounding box `(min, max)` of the commanded path, grown by `margin`.
fn route_box(
    start: &Se2,
    commanded: &[Vec<VelocityControl>],
    margin: f64,
) -> (Vector2<f64>, Vector2<f64>) {
    let exact =
        VelocityModel::new([0.0; 6]).unwrap_or_else(|_| unreachable!("zero noise is valid"));
    let mut pose = *start;
    let (mut lo, mut hi) = (start.translation, start.translation);
    for u in commanded.iter().flatten() {
        pose = exact.predict(&pose, u);
        lo = lo.inf(&pose.translation);
        hi = hi.sup(&pose.translation);
    }
    let m = Vector2::new(margin, margin);
    (lo - m, hi + m)
}

fn place_landmarks(
    config: &SimConfig,
    start: &Se2,
    commanded: &[Vec<VelocityControl>],
) -> BTreeMap<u64, Vector2<f64>> {
    let (lo, hi) = route_box(start, commanded, config.world.margin);
    let mut rng = rng_stream(config.seed, LANDMARK_STREAM);
    let uniform = |rng: &mut ChaCha8Rng| {
        Vector2::new(
            lo.x + (hi.x - lo.x) * rng.random::<f64>(),
            lo.y + (hi.y - lo.y) * rng.random::<f64>(),
        )
    };
    let points: Vec<Vector2<f64>> = match config.world.landmarks {
        LandmarkField::Uniform { count } => (0..count).map(|_| uniform(&mut rng)).collect(),
        LandmarkField::Clustered {
            clusters,
            per_cluster,
            spread,
        } => {
            let scatter =
                Normal::new(0.0, spread).unwrap_or_else(|_| unreachable!("spread checked finite"));
            (0..clusters)
                .flat_map(|_| {
                    let centre = uniform(&mut rng);
                    (0..per_cluster)
                        .map(|_| {
                            centre
                                + Vector2::new(scatter.sample(&mut rng), scatter.sample(&mut rng))
                        })
                        .collect::<Vec<_>>()
                })
                .collect()
        }
        LandmarkField::ClosePairs { pairs, separation } => (0..pairs)
            .flat_map(|_| {
                let centre = uniform(&mut rng);
                let angle = rng.random_range(0.0..PI);
                let half = Vector2::new(angle.cos(), angle.sin()) * (separation / 2.0);
                [centre - half, centre + half]
            })
            .collect(),
    };
    points
        .into_iter()
        .enumerate()
        .map(|(i, p)| (i as u64, p))
        .collect()
}
