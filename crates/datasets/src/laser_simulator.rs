//! A seeded simulator of planar laser logs with full ground truth: a world
//! of wall segments (rooms, corridors, a loop), a route of waypoints the
//! robot drives, odometry with the noise of Probabilistic Robotics'
//! odometry model and scans by exact ray casting.
//!
//! - Motion: the robot drives the route's polyline at
//!   [`LaserSimConfig::speed`], turning in place at each waypoint at
//!   [`LaserSimConfig::turn_rate`] to face the next one, and scans every
//!   `1 / scan_rate` s. The true pose at each scan is on the route.
//! - Odometry: step `k`'s control is the true increment `x_{k-1}^-1 x_k`
//!   perturbed as the odometry model perturbs one
//!   ([`RotTransRotModel`]'s sample of it: `rot1`, `trans`, `rot2` each with
//!   Gaussian noise of the model's variances for [`LaserSimConfig::alphas`],
//!   standard deviations times [`LaserSimConfig::noise_scale`]); the
//!   stream's motion model declares `alphas`, so at scale 1 it describes the
//!   noise exactly.
//! - Scans: beam `i` at `-fov / 2 + i fov / (beams - 1)` in the sensor
//!   frame ([`LaserSimConfig::mount`] on the robot); its reading is the
//!   distance to the nearest wall along the beam plus Gaussian noise of
//!   standard deviation [`LaserSimConfig::range_sigma`] (never below 0), or
//!   exactly `range_max` (no return) when no wall is nearer than
//!   `range_max`.
//! - The stream: step `k` (from 1) is scan `k - 1` with the odometry since
//!   scan `k - 2` (the identity for the first), as CARMEN logs are read
//!   ([`crate::carmen::CarmenLog::to_stream`]); `truth.poses` holds the
//!   true pose of pose 0 and of every step.
//!
//! Randomness: the odometry noise and the range noise each draw from their
//! own [`ChaCha8Rng`] stream of [`LaserSimConfig::seed`]; the same seed
//! gives the same stream.

use crate::simulator::SimConfigError;
use diptych_core::laser::{LaserGeometry, LaserScan};
use diptych_core::stream::{GroundTruth, Step, Stream};
use diptych_geometry::{LieGroup, Se2, wrap_angle};
use diptych_models::motion::{IncrementControl, RotTransRotModel};
use diptych_models::noise::standard_normal;
use diptych_models::{AnyMotionModel, Control, MotionModel};
use nalgebra::{Matrix3, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// A wall: the segment between two points, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    /// One end.
    pub a: Vector2<f64>,
    /// The other end.
    pub b: Vector2<f64>,
}

impl Wall {
    /// The wall from `(ax, ay)` to `(bx, by)`.
    pub fn new(ax: f64, ay: f64, bx: f64, by: f64) -> Self {
        Self {
            a: Vector2::new(ax, ay),
            b: Vector2::new(bx, by),
        }
    }

    /// Distance along the ray `origin + r (cos angle, sin angle)`, `r >= 0`,
    /// to this wall, if the ray meets it (a ray along the wall does not).
    pub fn ray_distance(&self, origin: &Vector2<f64>, angle: f64) -> Option<f64> {
        let d = Vector2::new(angle.cos(), angle.sin());
        let e = self.b - self.a;
        let cross = |u: &Vector2<f64>, v: &Vector2<f64>| u.x * v.y - u.y * v.x;
        let denominator = cross(&d, &e);
        if denominator.abs() < 1e-12 {
            return None;
        }
        let w = self.a - origin;
        let r = cross(&w, &e) / denominator;
        let s = cross(&w, &d) / denominator;
        (r >= 0.0 && (0.0..=1.0).contains(&s)).then_some(r)
    }
}

/// Closed rectangle `[x0, x1] x [y0, y1]` as four walls.
fn rectangle(x0: f64, y0: f64, x1: f64, y1: f64) -> [Wall; 4] {
    [
        Wall::new(x0, y0, x1, y0),
        Wall::new(x1, y0, x1, y1),
        Wall::new(x1, y1, x0, y1),
        Wall::new(x0, y1, x0, y0),
    ]
}

/// A world: walls and the route through it.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserWorld {
    /// Preset or user name, used in the stream's name.
    pub name: String,
    /// The walls.
    pub walls: Vec<Wall>,
    /// The route's waypoints, driven in order from the first; the robot
    /// starts at the first facing the second.
    pub route: Vec<Vector2<f64>>,
}

/// The world presets: `(name, description)`.
pub const LASER_WORLDS: [(&str, &str); 2] = [
    (
        "corridor-loop",
        "a 1.5 m wide corridor round a 17 x 9 m block (58 m round its centre line), \
         wall stubs every few metres; driven once round and 6 m on, so the loop closes",
    ),
    (
        "room",
        "an 8 x 6 m room with a 2 x 1 m box and a pillar; driven twice round the box",
    ),
];

impl LaserWorld {
    /// The preset called `name` (see [`LASER_WORLDS`]).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "corridor-loop" => Some(Self::corridor_loop()),
            "room" => Some(Self::room()),
            _ => None,
        }
    }

    /// The corridor loop: outer walls `[0, 20] x [0, 12]`, the block
    /// `[1.5, 18.5] x [1.5, 10.5]`, stubs 0.3 m long off the outer wall
    /// (alternating sides along the block too) so that the corridors are
    /// not featureless, the route along the centre line from `(10, 0.75)`
    /// counter-clockwise, once round and on to `(16, 0.75)`.
    pub fn corridor_loop() -> Self {
        let mut walls = Vec::new();
        walls.extend(rectangle(0.0, 0.0, 20.0, 12.0));
        walls.extend(rectangle(1.5, 1.5, 18.5, 10.5));
        for k in 0..6 {
            let x = 2.5 + 3.0 * k as f64 + if k % 2 == 0 { 0.0 } else { 0.7 };
            walls.push(Wall::new(x, 0.0, x, 0.3));
            walls.push(Wall::new(x + 1.3, 12.0, x + 1.3, 11.7));
            if x + 0.6 < 18.0 {
                walls.push(Wall::new(x + 0.6, 1.5, x + 0.6, 1.2));
            }
        }
        for k in 0..3 {
            let y = 2.5 + 3.0 * k as f64;
            walls.push(Wall::new(0.0, y, 0.3, y));
            walls.push(Wall::new(20.0, y + 1.0, 19.7, y + 1.0));
            walls.push(Wall::new(18.5, y + 1.8, 18.8, y + 1.8));
        }
        let c = 0.75;
        let route = vec![
            Vector2::new(10.0, c),
            Vector2::new(20.0 - c, c),
            Vector2::new(20.0 - c, 12.0 - c),
            Vector2::new(c, 12.0 - c),
            Vector2::new(c, c),
            Vector2::new(10.0, c),
            Vector2::new(16.0, c),
        ];
        Self {
            name: "corridor-loop".to_string(),
            walls,
            route,
        }
    }

    /// The room: walls `[0, 8] x [0, 6]`, a box `[3, 5] x [2.5, 3.5]`, a
    /// 0.4 m square pillar at `(6.5, 1)`; the route twice round the box
    /// through `(1.5, 1.5), (5.5, 1.5), (6.5, 2.5), (6.5, 4.5), (1.5, 4.5)`
    /// and back to `(1.5, 1.5)`.
    pub fn room() -> Self {
        let mut walls = Vec::new();
        walls.extend(rectangle(0.0, 0.0, 8.0, 6.0));
        walls.extend(rectangle(3.0, 2.5, 5.0, 3.5));
        walls.extend(rectangle(6.3, 0.8, 6.7, 1.2));
        let lap = [
            Vector2::new(1.5, 1.5),
            Vector2::new(5.5, 1.5),
            Vector2::new(6.5, 2.5),
            Vector2::new(6.5, 4.5),
            Vector2::new(1.5, 4.5),
        ];
        let mut route: Vec<Vector2<f64>> = lap.iter().chain(lap.iter()).copied().collect();
        route.push(lap[0]);
        Self {
            name: "room".to_string(),
            walls,
            route,
        }
    }

    /// Distance from `origin` along `angle` to the nearest wall, if one is
    /// nearer than `range_max`.
    pub fn cast(&self, origin: &Vector2<f64>, angle: f64, range_max: f64) -> Option<f64> {
        self.walls
            .iter()
            .filter_map(|w| w.ray_distance(origin, angle))
            .filter(|r| *r < range_max)
            .min_by(f64::total_cmp)
    }
}

/// Parameters of [`simulate_laser`].
#[derive(Clone, Debug, PartialEq)]
pub struct LaserSimConfig {
    /// Seed of every random stream.
    pub seed: u64,
    /// Beams per scan (at least 2).
    pub beams: usize,
    /// Field of view, first beam to last, rad (in `(0, 2 pi]`).
    pub fov: f64,
    /// Smallest valid range, m.
    pub range_min: f64,
    /// Readings at this range are no return, m.
    pub range_max: f64,
    /// Standard deviation of the range noise, m.
    pub range_sigma: f64,
    /// Odometry noise `[a1, a2, a3, a4]` of [`RotTransRotModel`].
    pub alphas: [f64; 4],
    /// Forward speed along the route, m/s.
    pub speed: f64,
    /// Turn rate at the waypoints, rad/s.
    pub turn_rate: f64,
    /// Scans per second.
    pub scan_rate: f64,
    /// Pose of the laser on the robot (`body_from_sensor`).
    pub mount: Se2,
    /// Multiplier of the odometry noise's standard deviations actually
    /// applied; the stream's motion model declares `alphas` (0: exact
    /// odometry, 2: an estimator that underestimates the noise twofold).
    pub noise_scale: f64,
}

impl Default for LaserSimConfig {
    /// A SICK-like laser (181 beams over 180 deg, 1 cm noise, 30 m), 0.5 m/s
    /// and 0.5 rad/s, 5 scans/s, odometry noise `[0.01, 0.001, 0.005,
    /// 0.001]`.
    fn default() -> Self {
        Self {
            seed: 1,
            beams: 181,
            fov: PI,
            range_min: 0.05,
            range_max: 30.0,
            range_sigma: 0.01,
            alphas: [0.01, 0.001, 0.005, 0.001],
            speed: 0.5,
            turn_rate: 0.5,
            scan_rate: 5.0,
            mount: Se2::new(0.0, 0.0, 0.0),
            noise_scale: 1.0,
        }
    }
}

impl LaserSimConfig {
    /// The beam geometry of the simulated laser.
    pub fn geometry(&self) -> LaserGeometry {
        LaserGeometry {
            angle_min: -0.5 * self.fov,
            angle_increment: self.fov / (self.beams.max(2) - 1) as f64,
            range_min: self.range_min,
            range_max: self.range_max,
            mount: self.mount,
        }
    }

    fn check(&self, world: &LaserWorld) -> Result<(), SimConfigError> {
        let positive = [self.speed, self.turn_rate, self.scan_rate, self.fov];
        if self.beams < 2 || !positive.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(SimConfigError(
                "beams >= 2 and a finite positive speed, turn rate, scan rate and fov".into(),
            ));
        }
        if self.fov > 2.0 * PI || !(self.range_sigma.is_finite() && self.range_sigma >= 0.0) {
            return Err(SimConfigError(
                "fov at most 2 pi and range_sigma >= 0".into(),
            ));
        }
        if let Some(p) = self.geometry().problem() {
            return Err(SimConfigError(p.to_string()));
        }
        if world.route.len() < 2 || world.route.windows(2).any(|w| (w[1] - w[0]).norm() < 1e-9) {
            return Err(SimConfigError(
                "a route of at least two distinct consecutive waypoints".into(),
            ));
        }
        if !(self.noise_scale.is_finite() && self.noise_scale >= 0.0) {
            return Err(SimConfigError("noise_scale must be finite and >= 0".into()));
        }
        RotTransRotModel::new(self.alphas).map_err(|e| SimConfigError(e.to_string()))?;
        Ok(())
    }
}

/// One piece of the route: a turn in place or a straight drive.
#[derive(Clone, Copy, Debug)]
struct Piece {
    start: Se2,
    duration: f64,
    /// Turn rate (rad/s) and speed (m/s).
    omega: f64,
    v: f64,
}

fn pieces(world: &LaserWorld, config: &LaserSimConfig) -> Vec<Piece> {
    let heading = |a: &Vector2<f64>, b: &Vector2<f64>| (b.y - a.y).atan2(b.x - a.x);
    let route = &world.route;
    let mut theta = heading(&route[0], &route[1]);
    let mut out = Vec::new();
    for w in route.windows(2) {
        let target = heading(&w[0], &w[1]);
        let turn = wrap_angle(target - theta);
        if turn.abs() > 1e-12 {
            out.push(Piece {
                start: Se2::new(w[0].x, w[0].y, theta),
                duration: turn.abs() / config.turn_rate,
                omega: config.turn_rate * turn.signum(),
                v: 0.0,
            });
        }
        theta = target;
        out.push(Piece {
            start: Se2::new(w[0].x, w[0].y, theta),
            duration: (w[1] - w[0]).norm() / config.speed,
            omega: 0.0,
            v: config.speed,
        });
    }
    out
}

/// The true poses at times `0, 1 / scan_rate, ...` up to the route's end.
pub fn route_poses(
    world: &LaserWorld,
    config: &LaserSimConfig,
) -> Result<Vec<Se2>, SimConfigError> {
    config.check(world)?;
    let pieces = pieces(world, config);
    let total: f64 = pieces.iter().map(|p| p.duration).sum();
    let count = (total * config.scan_rate).floor() as usize + 1;
    let mut out = Vec::with_capacity(count);
    let (mut index, mut piece_start) = (0, 0.0);
    for k in 0..count {
        let t = k as f64 / config.scan_rate;
        while index + 1 < pieces.len() && t > piece_start + pieces[index].duration {
            piece_start += pieces[index].duration;
            index += 1;
        }
        let p = &pieces[index];
        let s = (t - piece_start).clamp(0.0, p.duration);
        out.push(p.start.compose(&Se2::new(p.v * s, 0.0, p.omega * s)));
    }
    Ok(out)
}

/// The scan of `world` from the true pose `pose` (exact ranges when `rng`
/// is `None`).
pub fn simulate_scan(
    world: &LaserWorld,
    config: &LaserSimConfig,
    pose: &Se2,
    time: f64,
    mut rng: Option<&mut ChaCha8Rng>,
) -> LaserScan {
    let geometry = config.geometry();
    let sensor = pose.compose(&geometry.mount);
    let ranges = (0..config.beams)
        .map(|i| {
            let angle = sensor.theta() + geometry.angle(i);
            match world.cast(&sensor.translation, angle, config.range_max) {
                None => config.range_max,
                Some(r) => {
                    let noise = rng
                        .as_deref_mut()
                        .map_or(0.0, |g| config.range_sigma * standard_normal(g));
                    (r + noise).clamp(0.0, config.range_max)
                }
            }
        })
        .collect();
    LaserScan {
        time,
        geometry,
        ranges,
    }
}

/// Simulates `world` (see the module documentation).
pub fn simulate_laser(
    world: &LaserWorld,
    config: &LaserSimConfig,
) -> Result<Stream, SimConfigError> {
    let truth = route_poses(world, config)?;
    let model = RotTransRotModel::new(config.alphas).map_err(|e| SimConfigError(e.to_string()))?;
    let scale = config.noise_scale * config.noise_scale;
    let applied = RotTransRotModel::new(config.alphas.map(|a| a * scale))
        .map_err(|e| SimConfigError(e.to_string()))?;
    let mut motion_rng = ChaCha8Rng::seed_from_u64(config.seed);
    motion_rng.set_stream(1);
    let mut range_rng = ChaCha8Rng::seed_from_u64(config.seed);
    range_rng.set_stream(2);
    let identity = Se2::identity();
    let mut previous = truth[0];
    let steps = truth
        .iter()
        .enumerate()
        .map(|(k, pose)| {
            let time = k as f64 / config.scan_rate;
            let delta = previous.between(pose);
            previous = *pose;
            let measured = if k == 0 {
                identity
            } else {
                applied.sample(&identity, &IncrementControl { delta }, &mut motion_rng)
            };
            Step {
                time,
                controls: vec![Control::Increment(IncrementControl { delta: measured })],
                observations: Vec::new(),
                looked: true,
                scan: Some(simulate_scan(
                    world,
                    config,
                    pose,
                    time,
                    Some(&mut range_rng),
                )),
            }
        })
        .collect();
    let mut poses = Vec::with_capacity(truth.len() + 1);
    poses.push(Some(truth[0]));
    poses.extend(truth.iter().map(|p| Some(*p)));
    Ok(Stream {
        name: format!("sim:{}", world.name),
        initial_pose: truth[0],
        initial_covariance: Matrix3::zeros(),
        initial_time: 0.0,
        motion: AnyMotionModel::RotTransRot(model),
        sensor: None,
        steps,
        truth: Some(GroundTruth {
            poses,
            ..GroundTruth::default()
        }),
    })
}

/// A preset world with [`LaserSimConfig::default`] but for the seed and
/// the noise scale: what `sim:<name>` gives.
pub fn simulate_named(
    world: &LaserWorld,
    seed: u64,
    noise_scale: f64,
) -> Result<Stream, SimConfigError> {
    let config = LaserSimConfig {
        seed,
        noise_scale,
        ..LaserSimConfig::default()
    };
    simulate_laser(world, &config)
}

/// Reference relations for a simulated laser stream, exact from its true
/// poses, for the relations metric (`diptych_eval::relations`): one between
/// every two consecutive scans, and for each scan `i` one to the first
/// later scan `j` at least `loop_gap` seconds after it whose true position
/// is within `loop_radius` metres (a revisit: the loop closures a filter
/// must get right). `delta = x_i^-1 x_j` of the true poses; times are the
/// steps' times. Empty for a stream without true poses.
pub fn truth_relations(
    stream: &Stream,
    loop_gap: f64,
    loop_radius: f64,
) -> Vec<crate::relations::Relation> {
    let Some(truth) = stream.truth.as_ref() else {
        return Vec::new();
    };
    // Pose k + 1 of the truth is the pose of step k.
    let poses: Vec<(f64, Se2)> = stream
        .steps
        .iter()
        .zip(truth.poses.iter().skip(1))
        .filter_map(|(step, pose)| pose.map(|p| (step.time, p)))
        .collect();
    let relation = |i: usize, j: usize| crate::relations::Relation {
        line: 0,
        t1: poses[i].0,
        t2: poses[j].0,
        delta: poses[i].1.between(&poses[j].1),
    };
    let mut out: Vec<_> = (1..poses.len()).map(|j| relation(j - 1, j)).collect();
    for i in 0..poses.len() {
        let revisit = (i + 1..poses.len()).find(|&j| {
            poses[j].0 - poses[i].0 >= loop_gap
                && (poses[j].1.translation - poses[i].1.translation).norm() <= loop_radius
        });
        if let Some(j) = revisit {
            out.push(relation(i, j));
        }
    }
    out
}
