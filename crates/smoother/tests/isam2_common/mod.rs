//! Helpers of the iSAM2 tests: seeded random SE2 worlds, dense reference
//! linear algebra, and comparisons of estimates.

#![allow(dead_code)]

use diptych_core::{FactorKind, Value, VarId};
use diptych_geometry::{LieGroup, Se2};
use diptych_smoother::factors::from_kind;
use diptych_smoother::isam2::Isam2;
use diptych_smoother::{GraphFactor, Values};
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};

/// SplitMix64: a small seeded generator, enough for test worlds.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// What one step of a test world adds: pose `X(k)` measured by the
/// factors of the step (the first is the odometry from `X(k-1)`, if any).
pub struct WorldStep {
    pub factors: Vec<FactorKind>,
}

/// A random planar world: a random-walk trajectory, optional landmarks,
/// odometry, loop closures and range-bearing observations, all noisy.
pub struct World {
    pub truth: Vec<Se2>,
    pub landmarks: Vec<Vector2<f64>>,
    pub steps: Vec<WorldStep>,
    pub odometry_information: Matrix3<f64>,
}

pub const ODOMETRY_SIGMAS: [f64; 3] = [0.05, 0.05, 0.02];
pub const RANGE_BEARING_SIGMAS: [f64; 2] = [0.1, 0.02];

fn information(sigmas: [f64; 3]) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(
        sigmas[0].powi(-2),
        sigmas[1].powi(-2),
        sigmas[2].powi(-2),
    ))
}

fn noisy_between(rng: &mut Rng, a: &Se2, b: &Se2, sigmas: [f64; 3]) -> Se2 {
    let noise = Vector3::new(
        sigmas[0] * rng.normal(),
        sigmas[1] * rng.normal(),
        sigmas[2] * rng.normal(),
    );
    a.between(b).retract(&noise)
}

/// A world of `poses` poses with a prior on `X(0)` (in step 0), a loop
/// closure to a random earlier pose with probability `loop_rate` per step,
/// and `landmarks` landmarks observed within 6 m.
pub fn random_world(seed: u64, poses: usize, loop_rate: f64, landmarks: usize) -> World {
    let mut rng = Rng::new(seed);
    let mut truth = vec![Se2::identity()];
    for _ in 1..poses {
        let last = truth[truth.len() - 1];
        let step = Se2::new(1.0, 0.0, (rng.uniform() - 0.5) * 1.2);
        truth.push(last.compose(&step));
    }
    let lm: Vec<Vector2<f64>> = (0..landmarks)
        .map(|_| {
            let anchor = truth[(rng.next_u64() as usize) % poses];
            anchor.act(&Vector2::new(
                4.0 * rng.uniform() - 2.0,
                4.0 * rng.uniform() - 2.0,
            ))
        })
        .collect();
    let odometry_information = information(ODOMETRY_SIGMAS);
    let rb_information = Matrix2::new(
        RANGE_BEARING_SIGMAS[0].powi(-2),
        0.0,
        0.0,
        RANGE_BEARING_SIGMAS[1].powi(-2),
    );
    let mut steps = Vec::with_capacity(poses);
    for k in 0..poses {
        let mut factors = Vec::new();
        if k == 0 {
            factors.push(FactorKind::Prior2 {
                var: VarId::Pose(0),
                z: truth[0],
                information: information([0.01, 0.01, 0.01]),
            });
        } else {
            let z = noisy_between(&mut rng, &truth[k - 1], &truth[k], ODOMETRY_SIGMAS);
            factors.push(FactorKind::Between2 {
                from: VarId::Pose(k as u64 - 1),
                to: VarId::Pose(k as u64),
                z,
                information: odometry_information,
            });
            if k > 3 && rng.uniform() < loop_rate {
                let j = (rng.next_u64() as usize) % (k - 2);
                let z = noisy_between(&mut rng, &truth[j], &truth[k], ODOMETRY_SIGMAS);
                factors.push(FactorKind::Between2 {
                    from: VarId::Pose(j as u64),
                    to: VarId::Pose(k as u64),
                    z,
                    information: odometry_information,
                });
            }
        }
        for (id, l) in lm.iter().enumerate() {
            let q = truth[k].inverse_act(l);
            if q.norm() < 6.0 && q.norm() > 0.3 {
                let range = q.norm() + RANGE_BEARING_SIGMAS[0] * rng.normal();
                let bearing = q.y.atan2(q.x) + RANGE_BEARING_SIGMAS[1] * rng.normal();
                factors.push(FactorKind::RangeBearing2 {
                    pose: VarId::Pose(k as u64),
                    landmark: VarId::Landmark(id as u64),
                    range,
                    bearing,
                    information: rb_information,
                });
            }
        }
        steps.push(WorldStep { factors });
    }
    World {
        truth,
        landmarks: lm,
        steps,
        odometry_information,
    }
}

/// The keys of a factor.
pub fn keys_of(kind: &FactorKind) -> Vec<VarId> {
    from_kind(kind, None)
        .expect("valid factor")
        .keys()
        .iter()
        .map(|k| k.var_id().expect("a pose or a landmark"))
        .collect()
}

/// The initial value of a variable that `kind` introduces, from the
/// current estimate of its other end (`estimate`).
pub fn initial_value(
    kind: &FactorKind,
    key: VarId,
    estimate: &dyn Fn(VarId) -> Option<Value>,
) -> Option<Value> {
    match *kind {
        FactorKind::Between2 { from, to, z, .. } if to == key => match estimate(from)? {
            Value::Pose2(p) => Some(Value::Pose2(p.compose(&z))),
            _ => None,
        },
        FactorKind::Between2 { from, to, z, .. } if from == key => match estimate(to)? {
            Value::Pose2(p) => Some(Value::Pose2(p.compose(&z.inverse()))),
            _ => None,
        },
        FactorKind::RangeBearing2 {
            pose,
            landmark,
            range,
            bearing,
            ..
        } if landmark == key => match estimate(pose)? {
            Value::Pose2(p) => Some(Value::Point2(
                p.act(&(Vector2::new(bearing.cos(), bearing.sin()) * range)),
            )),
            _ => None,
        },
        FactorKind::Prior2 { var, z, .. } if var == key => Some(Value::Pose2(z)),
        _ => None,
    }
}

/// Feeds one step of a world to `isam`: new variables initialised from
/// the current estimate, then the update. Returns the update's factor indices.
pub fn feed(isam: &mut Isam2, factors: &[FactorKind]) -> Vec<usize> {
    let mut fresh = Values::new();
    for kind in factors {
        for key in keys_of(kind) {
            if estimate_value(isam, key).is_none() && !fresh.contains(key) {
                let lookup = |k: VarId| fresh.value(k).or_else(|| estimate_value(isam, k));
                let value = initial_value(kind, key, &lookup).expect("an initial value");
                fresh.extend([(key, value)]);
            }
        }
    }
    let boxed: Vec<Box<dyn GraphFactor>> = factors
        .iter()
        .map(|k| from_kind(k, None).expect("valid"))
        .collect();
    isam.update(boxed, &fresh, &[])
        .expect("update")
        .new_factor_indices
}

/// The Gauss-Newton system `H`, `g` (gradient) of `factors` at `values`,
/// over the variables of `values` in slot order (every one free).
pub fn dense_system(
    factors: &[FactorKind],
    values: &Values,
) -> (DMatrix<f64>, DVector<f64>, Vec<usize>) {
    let mut offsets = vec![0];
    for s in 0..values.len() {
        offsets.push(offsets[offsets.len() - 1] + values.dim_at(s).expect("a slot"));
    }
    let n = offsets[offsets.len() - 1];
    let mut h = DMatrix::zeros(n, n);
    let mut g = DVector::zeros(n);
    for kind in factors {
        let factor = from_kind(kind, None).expect("valid");
        let slots: Vec<usize> = factor
            .keys()
            .iter()
            .map(|k| values.slot(*k).expect("present"))
            .collect();
        let rows = factor.residual_dim();
        let cols: usize = factor.key_dims().iter().sum();
        let mut r = vec![0.0; rows];
        let mut j = vec![0.0; rows * cols];
        factor
            .linearize(values, &slots, &mut r, &mut j)
            .expect("linearize");
        let j = DMatrix::from_column_slice(rows, cols, &j);
        let r = DVector::from_vec(r);
        let mut scalar = Vec::new();
        for (s, d) in slots.iter().zip(factor.key_dims()) {
            scalar.extend(offsets[*s]..offsets[*s] + d);
        }
        let jtj = j.tr_mul(&j);
        let jtr = j.tr_mul(&r);
        for (a, &ia) in scalar.iter().enumerate() {
            g[ia] += jtr[a];
            for (b, &ib) in scalar.iter().enumerate() {
                h[(ia, ib)] += jtj[(a, b)];
            }
        }
    }
    (h, g, offsets)
}

/// `values (+) dx` over every variable, `dx` stacked in slot order.
pub fn retract_all(values: &Values, dx: &DVector<f64>, offsets: &[usize]) -> Values {
    let mut out = values.clone();
    for s in 0..values.len() {
        let d = dx.rows(offsets[s], offsets[s + 1] - offsets[s]);
        let key = values.key_at(s).expect("a slot");
        match values.value(key).expect("a built-in value") {
            Value::Pose2(p) => {
                out.insert(key, p.retract(&Vector3::from_column_slice(d.as_slice())))
            }
            Value::Point2(p) => out.insert(key, p + Vector2::from_column_slice(d.as_slice())),
            other => panic!("{other:?} is not planar"),
        }
        .expect("finite");
    }
    out
}

/// One Gauss-Newton step of `factors` from `values` (dense solve).
pub fn gauss_newton_step(factors: &[FactorKind], values: &Values) -> Values {
    let (h, g, offsets) = dense_system(factors, values);
    let dx = h.cholesky().expect("positive definite").solve(&(-g));
    retract_all(values, &dx, &offsets)
}

/// Largest tangent difference `Log(a^-1 b)` (poses) or `b - a` (points)
/// between two stores over the keys of `a`.
pub fn max_difference(a: &Values, b: &Values) -> f64 {
    a.keys()
        .map(|k| {
            let va = a
                .value(k)
                .unwrap_or_else(|| panic!("{k:?} is not built-in"));
            let vb = b.value(k).unwrap_or_else(|| panic!("{k:?} missing"));
            match (&va, &vb) {
                (Value::Pose2(p), Value::Pose2(q)) => p.between(q).log().amax(),
                (Value::Point2(p), Value::Point2(q)) => (q - p).amax(),
                _ => panic!("type change of {k:?}"),
            }
        })
        .fold(0.0, f64::max)
}

/// The current estimate of a pose-graph variable as data.
pub fn estimate_value(isam: &Isam2, key: VarId) -> Option<Value> {
    match key {
        VarId::Pose(_) => isam.estimate_of::<Se2, 3>(key).map(Value::Pose2),
        VarId::Landmark(_) => isam.estimate_of::<Vector2<f64>, 2>(key).map(Value::Point2),
    }
}
