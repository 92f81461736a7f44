//! Planar motion models: SE2 odometry increments, the velocity model
//! (Probabilistic Robotics 5.3) and the Ackermann vehicle of Victoria Park.

use crate::noise::{sample_semidefinite, standard_normal};
use diptych_geometry::{LieGroup, Se2, wrap_angle};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, SMatrix, Vector3};
use serde::{Deserialize, Serialize};

/// One control input, as carried by a dataset's step stream: the control of
/// one of the motion models, which [`AnyMotionModel`] interprets.
///
/// The serde form is externally tagged by the model (`{"Velocity": {"v": ..,
/// "omega": .., "dt": ..}}`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// A measured SE2 increment with its own covariance (g2o / iSAM
    /// `ODOMETRY`), for [`OdometryModel`].
    Odometry(OdometryControl),
    /// Forward speed and turn rate held for a duration, for [`VelocityModel`].
    Velocity(VelocityControl),
    /// Rear-left wheel encoder speed and front steering angle held for a
    /// duration (Victoria Park car, Guivant and Nebot), for [`AckermannModel`].
    Ackermann(AckermannControl),
    /// A measured SE2 increment whose noise the model supplies (wheel
    /// odometry of a laser log), for [`RotTransRotModel`].
    Increment(IncrementControl),
}

impl Control {
    /// The duration the control is held, s, for the controls that carry one.
    pub fn duration(&self) -> Option<f64> {
        match self {
            Control::Velocity(u) => Some(u.dt),
            Control::Ackermann(u) => Some(u.dt),
            Control::Odometry(_) | Control::Increment(_) => None,
        }
    }
}

/// A planar motion model: predicts the next pose from a pose and a control.
pub trait MotionModel: Send + Sync {
    /// The control this model consumes.
    type Control: Copy + std::fmt::Debug;
    /// Noise-free prediction of the next pose.
    fn predict(&self, pose: &Se2, u: &Self::Control) -> Se2;
    /// Right Jacobian of [`MotionModel::predict`] with respect to `pose`:
    /// `d Log(f(x)^-1 f(x Exp(xi))) / d xi`.
    fn jacobian_pose(&self, pose: &Se2, u: &Self::Control) -> Matrix3<f64>;
    /// Covariance of the predicted pose caused by control noise, in the
    /// right-tangent at the predicted pose (`V M V^T`).
    fn covariance(&self, pose: &Se2, u: &Self::Control) -> Matrix3<f64>;
    /// Draws a next pose with the model's noise.
    fn sample<R: rand::Rng + ?Sized>(&self, pose: &Se2, u: &Self::Control, rng: &mut R) -> Se2;
}

/// Why a motion model's parameters are rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// A parameter is NaN or infinite.
    #[error("motion model parameter `{0}` is NaN or infinite")]
    NonFinite(&'static str),
    /// A parameter that must be non-negative is negative.
    #[error("motion model parameter `{0}` is negative")]
    Negative(&'static str),
    /// A parameter that must be strictly positive is not.
    #[error("motion model parameter `{0}` must be strictly positive")]
    NotPositive(&'static str),
    /// A control of a kind the model does not interpret.
    #[error("control {control} does not match the motion model {model}")]
    Mismatch {
        /// The control, as printed by `Debug`.
        control: String,
        /// The model, as printed by `Debug`.
        model: String,
    },
}

fn check_finite(value: f64, name: &'static str) -> Result<f64, MotionError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(MotionError::NonFinite(name))
    }
}

fn check_non_negative(value: f64, name: &'static str) -> Result<f64, MotionError> {
    if check_finite(value, name)? < 0.0 {
        Err(MotionError::Negative(name))
    } else {
        Ok(value)
    }
}

fn check_positive(value: f64, name: &'static str) -> Result<f64, MotionError> {
    if check_finite(value, name)? <= 0.0 {
        Err(MotionError::NotPositive(name))
    } else {
        Ok(value)
    }
}

/// Right-tangent Jacobian at `increment` from a Jacobian of the increment's
/// additive vector `[dx, dy, dtheta]`: `d Log(delta^-1 delta') = blockdiag(R^T, 1) d[dx, dy, dtheta]`.
fn increment_vector_to_tangent<const C: usize>(
    increment: &Se2,
    jacobian: &SMatrix<f64, 3, C>,
) -> SMatrix<f64, 3, C> {
    increment.world_to_tangent() * jacobian
}

/// Control of [`OdometryModel`]: a measured increment `body_k-1 from body_k`
/// and its covariance over the increment's right tangent `[x, y, theta]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OdometryControl {
    /// The increment.
    pub delta: Se2,
    /// Covariance of the increment (right tangent at `delta`, may be semi-definite).
    pub covariance: Matrix3<f64>,
}

/// Odometry increments: `f(x, delta) = x * delta`.
///
/// The noise is a right perturbation of the increment, `x * delta * Exp(n)`
/// with `n ~ N(0, covariance)`; since `x * delta * Exp(n)` perturbs the
/// predicted pose on the right by `n`, the predicted covariance is the
/// increment's covariance itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OdometryModel;

impl OdometryModel {
    /// Right Jacobian of the predicted pose with respect to the increment:
    /// the identity (`x * delta * Exp(xi)`).
    pub fn jacobian_control(&self, _pose: &Se2, _u: &OdometryControl) -> Matrix3<f64> {
        Matrix3::identity()
    }
}

impl MotionModel for OdometryModel {
    type Control = OdometryControl;

    fn predict(&self, pose: &Se2, u: &OdometryControl) -> Se2 {
        pose.compose(&u.delta)
    }

    fn jacobian_pose(&self, _pose: &Se2, u: &OdometryControl) -> Matrix3<f64> {
        u.delta.inverse().adjoint()
    }

    fn covariance(&self, _pose: &Se2, u: &OdometryControl) -> Matrix3<f64> {
        u.covariance
    }

    fn sample<R: rand::Rng + ?Sized>(&self, pose: &Se2, u: &OdometryControl, rng: &mut R) -> Se2 {
        let noise = sample_semidefinite(&u.covariance, rng);
        self.predict(pose, u).retract(&noise)
    }
}

/// Control of [`VelocityModel`]: forward speed and turn rate held for `dt`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VelocityControl {
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s (counter-clockwise positive).
    pub omega: f64,
    /// Duration, s.
    pub dt: f64,
}

/// Below this `|omega dt|` (rad) the arc functions use their Taylor series.
const SMALL_TURN: f64 = 1e-3;

/// `sin(phi) / phi`, `(1 - cos(phi)) / phi` and their derivatives in `phi`,
/// with Taylor series near 0 (the straight-line limit).
fn arc_functions(phi: f64) -> [f64; 4] {
    if phi.abs() < SMALL_TURN {
        let p2 = phi * phi;
        [
            1.0 - p2 / 6.0 + p2 * p2 / 120.0,
            phi * (0.5 - p2 / 24.0 + p2 * p2 / 720.0),
            phi * (-1.0 / 3.0 + p2 / 30.0),
            0.5 - p2 / 8.0 + p2 * p2 / 144.0,
        ]
    } else {
        let (s, c) = phi.sin_cos();
        let p2 = phi * phi;
        [
            s / phi,
            (1.0 - c) / phi,
            (phi * c - s) / p2,
            (phi * s - (1.0 - c)) / p2,
        ]
    }
}

/// The velocity motion model of Probabilistic Robotics (tables 5.3 and 5.5).
///
/// The robot drives the exact circular arc of speed `v` and turn rate
/// `omega` for `dt`; in the body frame the increment is
/// `[v/omega sin(omega dt), v/omega (1 - cos(omega dt)), omega dt]`, with a
/// Taylor series for `|omega dt| < 1e-3` (straight line, no division by zero).
///
/// Noise: the executed `v`, `omega` and a final rotation rate `gamma` are
/// perturbed by independent zero-mean Gaussians of variances
/// `a1 v^2 + a2 omega^2`, `a3 v^2 + a4 omega^2` and `a5 v^2 + a6 omega^2`
/// (the book's `gamma` term rotates the final pose by `gamma dt`). The
/// covariance is `V M V^T` with `M = diag` of those three variances and `V`
/// the right-tangent Jacobian of [`VelocityModel::jacobian_control`]; with
/// `a5 = a6 = 0` it is the book's two-input `V M V^T`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityModel {
    alphas: [f64; 6],
}

impl VelocityModel {
    /// Model with noise parameters `alpha1..alpha6` (each finite, >= 0).
    pub fn new(alphas: [f64; 6]) -> Result<Self, MotionError> {
        for a in alphas {
            check_non_negative(a, "alpha")?;
        }
        Ok(Self { alphas })
    }

    /// The noise parameters `alpha1..alpha6`.
    pub fn alphas(&self) -> [f64; 6] {
        self.alphas
    }

    /// Noise-free increment `body_k-1 from body_k`.
    pub fn increment(&self, u: &VelocityControl) -> Se2 {
        let phi = u.omega * u.dt;
        let distance = u.v * u.dt;
        let [a, b, _, _] = arc_functions(phi);
        Se2::new(distance * a, distance * b, phi)
    }

    /// A control perturbed by `scale` times the model's control noise, for
    /// adding noise to recorded controls: `v` and `omega` with the variances
    /// of [`VelocityModel::control_variances`] times `scale^2`, and the final
    /// rotation rate `gamma`, which a `(v, omega)` control cannot carry,
    /// folded into `omega` (`omega + n_omega + n_gamma`), so that the
    /// heading increment has the model's variance `(var_omega + var_gamma)
    /// scale^2 dt^2` exactly (the arc's position then moves with it, to first
    /// order in `omega dt`). Three standard normal draws, in the order `v`,
    /// `omega`, `gamma`.
    pub fn perturbed_control<R: rand::Rng + ?Sized>(
        &self,
        u: &VelocityControl,
        scale: f64,
        rng: &mut R,
    ) -> VelocityControl {
        let [var_v, var_omega, var_gamma] = self.control_variances(u);
        let n_v = var_v.sqrt() * standard_normal(rng);
        let n_omega = var_omega.sqrt() * standard_normal(rng);
        let n_gamma = var_gamma.sqrt() * standard_normal(rng);
        VelocityControl {
            v: u.v + scale * n_v,
            omega: u.omega + scale * (n_omega + n_gamma),
            dt: u.dt,
        }
    }

    /// Variances of `v`, `omega` and `gamma` (the diagonal of `M`).
    pub fn control_variances(&self, u: &VelocityControl) -> [f64; 3] {
        let [a1, a2, a3, a4, a5, a6] = self.alphas;
        let (v2, w2) = (u.v * u.v, u.omega * u.omega);
        [a1 * v2 + a2 * w2, a3 * v2 + a4 * w2, a5 * v2 + a6 * w2]
    }

    /// Right-tangent Jacobian `V` (at the predicted pose) of the predicted
    /// pose with respect to `[v, omega, gamma]`, columns in that order.
    pub fn jacobian_control(&self, _pose: &Se2, u: &VelocityControl) -> Matrix3<f64> {
        let phi = u.omega * u.dt;
        let distance = u.v * u.dt;
        let [a, b, da, db] = arc_functions(phi);
        let d_vector = Matrix3::new(
            u.dt * a,
            distance * da * u.dt,
            0.0,
            u.dt * b,
            distance * db * u.dt,
            0.0,
            0.0,
            u.dt,
            u.dt,
        );
        increment_vector_to_tangent(&self.increment(u), &d_vector)
    }
}

impl MotionModel for VelocityModel {
    type Control = VelocityControl;

    fn predict(&self, pose: &Se2, u: &VelocityControl) -> Se2 {
        pose.compose(&self.increment(u))
    }

    fn jacobian_pose(&self, _pose: &Se2, u: &VelocityControl) -> Matrix3<f64> {
        self.increment(u).inverse().adjoint()
    }

    fn covariance(&self, pose: &Se2, u: &VelocityControl) -> Matrix3<f64> {
        let v = self.jacobian_control(pose, u);
        let m = Matrix3::from_diagonal(&Vector3::from(self.control_variances(u)));
        v * m * v.transpose()
    }

    fn sample<R: rand::Rng + ?Sized>(&self, pose: &Se2, u: &VelocityControl, rng: &mut R) -> Se2 {
        let [var_v, var_omega, var_gamma] = self.control_variances(u);
        let noisy = VelocityControl {
            v: u.v + var_v.sqrt() * standard_normal(rng),
            omega: u.omega + var_omega.sqrt() * standard_normal(rng),
            dt: u.dt,
        };
        let gamma = var_gamma.sqrt() * standard_normal(rng);
        self.predict(pose, &noisy)
            .compose(&Se2::new(0.0, 0.0, gamma * u.dt))
    }
}

/// Geometry of an Ackermann car whose pose is that of its laser
/// (Guivant and Nebot's Victoria Park model), metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AckermannGeometry {
    /// Wheelbase `L`, rear axle to front axle.
    pub wheelbase: f64,
    /// Lateral offset `H` of the rear-left encoder wheel from the centre line.
    pub encoder_offset: f64,
    /// Laser offset `a` ahead of the rear axle.
    pub laser_forward: f64,
    /// Laser offset `b` to the left of the centre line.
    pub laser_left: f64,
}

impl AckermannGeometry {
    /// The Victoria Park car: `L = 2.83`, `H = 0.76`, `a = 3.78`, `b = 0.50`.
    pub const VICTORIA_PARK: Self = Self {
        wheelbase: 2.83,
        encoder_offset: 0.76,
        laser_forward: 3.78,
        laser_left: 0.50,
    };
}

/// Control of [`AckermannModel`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AckermannControl {
    /// Encoder speed `v_e` at the rear-left wheel, m/s.
    pub speed: f64,
    /// Front steering angle `alpha`, rad (left positive).
    pub steering: f64,
    /// Duration, s.
    pub dt: f64,
}

/// The Victoria Park car (Guivant and Nebot): state is the laser pose
/// `(x, y, phi)`; one Euler step of `dt`:
///
/// ```text
/// v_c  = v_e / (1 - tan(alpha) H / L)
/// x   += dt (v_c cos phi - v_c / L tan(alpha) (a sin phi + b cos phi))
/// y   += dt (v_c sin phi + v_c / L tan(alpha) (a cos phi - b sin phi))
/// phi += dt v_c / L tan(alpha)
/// ```
///
/// which is `pose * delta` with the body-frame increment
/// `delta = [dt (v_c - k b), dt k a, dt k]`, `k = v_c tan(alpha) / L`.
/// Noise is independent Gaussian on the encoder speed and the steering
/// angle, propagated to the predicted pose with
/// [`AckermannModel::jacobian_control`]. Steering with
/// `tan(alpha) H / L >= 1` (about 75 degrees for Victoria Park) is outside
/// the model and gives a non-finite pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AckermannModel {
    geometry: AckermannGeometry,
    sigma_speed: f64,
    sigma_steering: f64,
}

/// Speed at the rear-axle centre and its derivatives, with the turn rate.
struct AckermannRates {
    /// `v_c`.
    centre_speed: f64,
    /// `k = v_c tan(alpha) / L`, the turn rate.
    turn_rate: f64,
    /// `[d v_c / d v_e, d v_c / d alpha]`.
    d_centre_speed: [f64; 2],
    /// `[d k / d v_e, d k / d alpha]`.
    d_turn_rate: [f64; 2],
}

impl AckermannModel {
    /// Model with the given geometry (wheelbase > 0, offsets finite) and
    /// noise standard deviations (finite, >= 0).
    pub fn new(
        geometry: AckermannGeometry,
        sigma_speed: f64,
        sigma_steering: f64,
    ) -> Result<Self, MotionError> {
        check_positive(geometry.wheelbase, "wheelbase")?;
        check_finite(geometry.encoder_offset, "encoder_offset")?;
        check_finite(geometry.laser_forward, "laser_forward")?;
        check_finite(geometry.laser_left, "laser_left")?;
        check_non_negative(sigma_speed, "sigma_speed")?;
        check_non_negative(sigma_steering, "sigma_steering")?;
        Ok(Self {
            geometry,
            sigma_speed,
            sigma_steering,
        })
    }

    /// The vehicle geometry.
    pub fn geometry(&self) -> &AckermannGeometry {
        &self.geometry
    }

    /// Standard deviations `(speed m/s, steering rad)`.
    pub fn sigmas(&self) -> (f64, f64) {
        (self.sigma_speed, self.sigma_steering)
    }

    fn rates(&self, u: &AckermannControl) -> AckermannRates {
        let AckermannGeometry {
            wheelbase: l,
            encoder_offset: h,
            ..
        } = self.geometry;
        let tan = u.steering.tan();
        let sec2 = 1.0 + tan * tan;
        let denominator = 1.0 - tan * h / l;
        let centre_speed = u.speed / denominator;
        let d_centre_speed = [
            1.0 / denominator,
            u.speed * sec2 * h / (l * denominator * denominator),
        ];
        AckermannRates {
            centre_speed,
            turn_rate: centre_speed * tan / l,
            d_centre_speed,
            d_turn_rate: [
                d_centre_speed[0] * tan / l,
                (d_centre_speed[1] * tan + centre_speed * sec2) / l,
            ],
        }
    }

    /// Noise-free increment `laser_k-1 from laser_k`.
    pub fn increment(&self, u: &AckermannControl) -> Se2 {
        let r = self.rates(u);
        let AckermannGeometry {
            laser_forward: a,
            laser_left: b,
            ..
        } = self.geometry;
        Se2::new(
            u.dt * (r.centre_speed - r.turn_rate * b),
            u.dt * r.turn_rate * a,
            u.dt * r.turn_rate,
        )
    }

    /// Right-tangent Jacobian (at the predicted pose) of the predicted pose
    /// with respect to `[speed, steering]`.
    pub fn jacobian_control(&self, _pose: &Se2, u: &AckermannControl) -> Matrix3x2<f64> {
        let r = self.rates(u);
        let AckermannGeometry {
            laser_forward: a,
            laser_left: b,
            ..
        } = self.geometry;
        let column = |k: usize| {
            Vector3::new(
                u.dt * (r.d_centre_speed[k] - b * r.d_turn_rate[k]),
                u.dt * a * r.d_turn_rate[k],
                u.dt * r.d_turn_rate[k],
            )
        };
        let d_vector = Matrix3x2::from_columns(&[column(0), column(1)]);
        increment_vector_to_tangent(&self.increment(u), &d_vector)
    }
}

impl MotionModel for AckermannModel {
    type Control = AckermannControl;

    fn predict(&self, pose: &Se2, u: &AckermannControl) -> Se2 {
        pose.compose(&self.increment(u))
    }

    fn jacobian_pose(&self, _pose: &Se2, u: &AckermannControl) -> Matrix3<f64> {
        self.increment(u).inverse().adjoint()
    }

    fn covariance(&self, pose: &Se2, u: &AckermannControl) -> Matrix3<f64> {
        let v = self.jacobian_control(pose, u);
        let m = Matrix2::new(
            self.sigma_speed.powi(2),
            0.0,
            0.0,
            self.sigma_steering.powi(2),
        );
        v * m * v.transpose()
    }

    fn sample<R: rand::Rng + ?Sized>(&self, pose: &Se2, u: &AckermannControl, rng: &mut R) -> Se2 {
        let noisy = AckermannControl {
            speed: u.speed + self.sigma_speed * standard_normal(rng),
            steering: u.steering + self.sigma_steering * standard_normal(rng),
            dt: u.dt,
        };
        self.predict(pose, &noisy)
    }
}

/// Control of [`RotTransRotModel`]: a measured increment `body_k-1 from
/// body_k` (the odometry pose at `k - 1` inverted, composed with the one at
/// `k`); its noise comes from the model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IncrementControl {
    /// The increment.
    pub delta: Se2,
}

/// Below this translation (m) an increment is a turn in place: its first
/// rotation is taken as 0 (the direction of travel is undefined).
const TURN_IN_PLACE: f64 = 1e-6;

/// The odometry motion model of Probabilistic Robotics (tables 5.5-5.6):
/// an increment is a rotation `rot1`, a translation `trans` along the new
/// heading and a rotation `rot2`,
///
/// ```text
/// rot1 = atan2(dy, dx),  trans = sqrt(dx^2 + dy^2),  rot2 = dtheta - rot1
/// ```
///
/// in the body frame at `k - 1` (`rot1 = 0` for `trans < 1e-6` m, a turn in
/// place). Each is perturbed by an independent zero-mean Gaussian of
/// variance `a1 rot1^2 + a2 trans^2`, `a3 trans^2 + a4 (rot1^2 + rot2^2)`
/// and `a1 rot2^2 + a2 trans^2` (the book's table 5.6; `a1`: rotation noise
/// from rotation, `a2`: rotation from translation, `a3`: translation from
/// translation, `a4`: translation from rotation; units rad^2/rad^2, rad^2/m^2,
/// m^2/m^2, m^2/rad^2). [`MotionModel::covariance`] is the first-order `V M
/// V^T` of those variances, which the smoother and the EKF use; FastSLAM
/// samples the model itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotTransRotModel {
    alphas: [f64; 4],
}

impl RotTransRotModel {
    /// Model with noise parameters `alpha1..alpha4` (each finite, >= 0).
    pub fn new(alphas: [f64; 4]) -> Result<Self, MotionError> {
        for a in alphas {
            check_non_negative(a, "alpha")?;
        }
        Ok(Self { alphas })
    }

    /// The noise parameters `alpha1..alpha4`.
    pub fn alphas(&self) -> [f64; 4] {
        self.alphas
    }

    /// `[rot1, trans, rot2]` of an increment.
    pub fn decompose(delta: &Se2) -> [f64; 3] {
        let t = delta.translation;
        let trans = t.norm();
        let rot1 = if trans < TURN_IN_PLACE {
            0.0
        } else {
            t.y.atan2(t.x)
        };
        [rot1, trans, wrap_angle(delta.theta() - rot1)]
    }

    /// The increment of `[rot1, trans, rot2]`.
    pub fn compose_parts([rot1, trans, rot2]: [f64; 3]) -> Se2 {
        Se2::new(trans * rot1.cos(), trans * rot1.sin(), rot1 + rot2)
    }

    /// Variances of `rot1`, `trans` and `rot2` (the diagonal of `M`).
    pub fn part_variances(&self, u: &IncrementControl) -> [f64; 3] {
        let [a1, a2, a3, a4] = self.alphas;
        let [rot1, trans, rot2] = Self::decompose(&u.delta);
        let (r1, t, r2) = (rot1 * rot1, trans * trans, rot2 * rot2);
        [a1 * r1 + a2 * t, a3 * t + a4 * (r1 + r2), a1 * r2 + a2 * t]
    }

    /// Right-tangent Jacobian `V` (at the predicted pose) of the predicted
    /// pose with respect to `[rot1, trans, rot2]`, columns in that order.
    pub fn jacobian_control(&self, _pose: &Se2, u: &IncrementControl) -> Matrix3<f64> {
        let [rot1, trans, _] = Self::decompose(&u.delta);
        let (s, c) = rot1.sin_cos();
        let d_vector = Matrix3::new(-trans * s, c, 0.0, trans * c, s, 0.0, 1.0, 0.0, 1.0);
        increment_vector_to_tangent(&u.delta, &d_vector)
    }
}

impl MotionModel for RotTransRotModel {
    type Control = IncrementControl;

    fn predict(&self, pose: &Se2, u: &IncrementControl) -> Se2 {
        pose.compose(&u.delta)
    }

    fn jacobian_pose(&self, _pose: &Se2, u: &IncrementControl) -> Matrix3<f64> {
        u.delta.inverse().adjoint()
    }

    fn covariance(&self, pose: &Se2, u: &IncrementControl) -> Matrix3<f64> {
        let v = self.jacobian_control(pose, u);
        let m = Matrix3::from_diagonal(&Vector3::from(self.part_variances(u)));
        v * m * v.transpose()
    }

    fn sample<R: rand::Rng + ?Sized>(&self, pose: &Se2, u: &IncrementControl, rng: &mut R) -> Se2 {
        let parts = Self::decompose(&u.delta);
        let variances = self.part_variances(u);
        let noisy = std::array::from_fn(|k| parts[k] + variances[k].sqrt() * standard_normal(rng));
        pose.compose(&Self::compose_parts(noisy))
    }
}

/// One of the motion models, consuming the dataset-level [`Control`]: the
/// one description of a motion model that streams carry and estimators
/// instantiate.
///
/// A stream's controls are all of the kind its motion model expects (see
/// [`AnyMotionModel::check_controls`], which every estimator calls before
/// predicting). A control of another kind is a programming error: debug
/// builds panic on a debug assertion; release builds leave the pose
/// unchanged (identity Jacobian, zero covariance).
///
/// The serde form names the model and its parameters (`"Odometry"`,
/// `{"Velocity": {"alphas": [..6]}}`, `{"Ackermann": {"sigma_speed": ..,
/// "sigma_steering": .., "wheelbase": .., "encoder_offset": ..,
/// "laser_forward": .., "laser_left": ..}}`, `{"RotTransRot": {"alphas":
/// [..4]}}`); reading checks the parameters as the constructors do.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(into = "MotionParameters", try_from = "MotionParameters")]
pub enum AnyMotionModel {
    /// [`OdometryModel`] for [`Control::Odometry`].
    Odometry(OdometryModel),
    /// [`VelocityModel`] for [`Control::Velocity`].
    Velocity(VelocityModel),
    /// [`AckermannModel`] for [`Control::Ackermann`].
    Ackermann(AckermannModel),
    /// [`RotTransRotModel`] for [`Control::Increment`].
    RotTransRot(RotTransRotModel),
}

/// The serde form of [`AnyMotionModel`].
#[derive(Clone, Copy, Serialize, Deserialize)]
enum MotionParameters {
    Odometry,
    Velocity {
        alphas: [f64; 6],
    },
    Ackermann {
        sigma_speed: f64,
        sigma_steering: f64,
        wheelbase: f64,
        encoder_offset: f64,
        laser_forward: f64,
        laser_left: f64,
    },
    RotTransRot {
        alphas: [f64; 4],
    },
}

impl From<AnyMotionModel> for MotionParameters {
    fn from(model: AnyMotionModel) -> Self {
        match model {
            AnyMotionModel::Odometry(_) => MotionParameters::Odometry,
            AnyMotionModel::Velocity(m) => MotionParameters::Velocity { alphas: m.alphas },
            AnyMotionModel::Ackermann(m) => MotionParameters::Ackermann {
                sigma_speed: m.sigma_speed,
                sigma_steering: m.sigma_steering,
                wheelbase: m.geometry.wheelbase,
                encoder_offset: m.geometry.encoder_offset,
                laser_forward: m.geometry.laser_forward,
                laser_left: m.geometry.laser_left,
            },
            AnyMotionModel::RotTransRot(m) => MotionParameters::RotTransRot { alphas: m.alphas },
        }
    }
}

impl TryFrom<MotionParameters> for AnyMotionModel {
    type Error = MotionError;

    fn try_from(p: MotionParameters) -> Result<Self, MotionError> {
        Ok(match p {
            MotionParameters::Odometry => AnyMotionModel::Odometry(OdometryModel),
            MotionParameters::Velocity { alphas } => {
                AnyMotionModel::Velocity(VelocityModel::new(alphas)?)
            }
            MotionParameters::Ackermann {
                sigma_speed,
                sigma_steering,
                wheelbase,
                encoder_offset,
                laser_forward,
                laser_left,
            } => AnyMotionModel::Ackermann(AckermannModel::new(
                AckermannGeometry {
                    wheelbase,
                    encoder_offset,
                    laser_forward,
                    laser_left,
                },
                sigma_speed,
                sigma_steering,
            )?),
            MotionParameters::RotTransRot { alphas } => {
                AnyMotionModel::RotTransRot(RotTransRotModel::new(alphas)?)
            }
        })
    }
}

/// A model paired with a control of its kind.
enum Matched<'a> {
    Odometry(&'a OdometryModel, &'a OdometryControl),
    Velocity(&'a VelocityModel, &'a VelocityControl),
    Ackermann(&'a AckermannModel, &'a AckermannControl),
    RotTransRot(&'a RotTransRotModel, &'a IncrementControl),
    Mismatch,
}

impl AnyMotionModel {
    /// Whether `u` is of the kind this model consumes.
    pub fn accepts(&self, u: &Control) -> bool {
        !matches!(self.pair(u), Matched::Mismatch)
    }

    /// An error naming the first of `controls` this model does not consume.
    /// Every estimator checks a step's controls with it before predicting,
    /// so a mismatched control is an error, never a pose left unchanged.
    pub fn check_controls(&self, controls: &[Control]) -> Result<(), MotionError> {
        match controls.iter().find(|u| !self.accepts(u)) {
            Some(u) => Err(MotionError::Mismatch {
                control: format!("{u:?}"),
                model: format!("{self:?}"),
            }),
            None => Ok(()),
        }
    }

    fn pair<'a>(&'a self, u: &'a Control) -> Matched<'a> {
        match (self, u) {
            (Self::Odometry(m), Control::Odometry(c)) => Matched::Odometry(m, c),
            (Self::Velocity(m), Control::Velocity(c)) => Matched::Velocity(m, c),
            (Self::Ackermann(m), Control::Ackermann(c)) => Matched::Ackermann(m, c),
            (Self::RotTransRot(m), Control::Increment(c)) => Matched::RotTransRot(m, c),
            _ => Matched::Mismatch,
        }
    }

    fn matched<'a>(&'a self, u: &'a Control) -> Matched<'a> {
        let pair = self.pair(u);
        debug_assert!(
            !matches!(pair, Matched::Mismatch),
            "control {u:?} does not match motion model {self:?}"
        );
        pair
    }
}

impl MotionModel for AnyMotionModel {
    type Control = Control;

    fn predict(&self, pose: &Se2, u: &Control) -> Se2 {
        match self.matched(u) {
            Matched::Odometry(m, c) => m.predict(pose, c),
            Matched::Velocity(m, c) => m.predict(pose, c),
            Matched::Ackermann(m, c) => m.predict(pose, c),
            Matched::RotTransRot(m, c) => m.predict(pose, c),
            Matched::Mismatch => *pose,
        }
    }

    fn jacobian_pose(&self, pose: &Se2, u: &Control) -> Matrix3<f64> {
        match self.matched(u) {
            Matched::Odometry(m, c) => m.jacobian_pose(pose, c),
            Matched::Velocity(m, c) => m.jacobian_pose(pose, c),
            Matched::Ackermann(m, c) => m.jacobian_pose(pose, c),
            Matched::RotTransRot(m, c) => m.jacobian_pose(pose, c),
            Matched::Mismatch => Matrix3::identity(),
        }
    }

    fn covariance(&self, pose: &Se2, u: &Control) -> Matrix3<f64> {
        match self.matched(u) {
            Matched::Odometry(m, c) => m.covariance(pose, c),
            Matched::Velocity(m, c) => m.covariance(pose, c),
            Matched::Ackermann(m, c) => m.covariance(pose, c),
            Matched::RotTransRot(m, c) => m.covariance(pose, c),
            Matched::Mismatch => Matrix3::zeros(),
        }
    }

    fn sample<R: rand::Rng + ?Sized>(&self, pose: &Se2, u: &Control, rng: &mut R) -> Se2 {
        match self.matched(u) {
            Matched::Odometry(m, c) => m.sample(pose, c, rng),
            Matched::Velocity(m, c) => m.sample(pose, c, rng),
            Matched::Ackermann(m, c) => m.sample(pose, c, rng),
            Matched::RotTransRot(m, c) => m.sample(pose, c, rng),
            Matched::Mismatch => *pose,
        }
    }
}

/// Applies `controls` in order from `pose`, propagating to first order:
/// returns the predicted pose, the right Jacobian of the predicted pose with
/// respect to `pose`, and the covariance of the predicted pose (right
/// tangent at it) caused by the controls' noise.
///
/// With `F_k` the pose Jacobian and `Q_k` the covariance of step `k`:
/// `J = F_n ... F_1` and `Sigma_k = F_k Sigma_k-1 F_k^T + Q_k`, `Sigma_0 = 0`.
/// No controls give `(pose, I, 0)`.
pub fn compound<M: MotionModel>(
    model: &M,
    pose: &Se2,
    controls: &[M::Control],
) -> (Se2, Matrix3<f64>, Matrix3<f64>) {
    controls.iter().fold(
        (*pose, Matrix3::identity(), Matrix3::zeros()),
        |(x, jacobian, covariance), u| {
            let f = model.jacobian_pose(&x, u);
            let q = model.covariance(&x, u);
            (
                model.predict(&x, u),
                f * jacobian,
                f * covariance * f.transpose() + q,
            )
        },
    )
}
