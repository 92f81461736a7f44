//! Motion models: predictions against closed forms, Jacobians against
//! central differences, covariances against seeded Monte Carlo.

use diptych_geometry::{LieGroup, Se2, numerical};
use diptych_models::{
    AckermannControl, AckermannGeometry, AckermannModel, AnyMotionModel, Control, IncrementControl,
    MotionError, MotionModel, OdometryControl, OdometryModel, RotTransRotModel, VelocityControl,
    VelocityModel, compound,
};
use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const H: f64 = 1e-6;

fn assert_close<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
) {
    assert!((a - b).amax() < tol, "\n{a}\n!=\n{b}\n(tol {tol})");
}

fn random_pose(rng: &mut ChaCha8Rng) -> Se2 {
    Se2::new(
        rng.random_range(-10.0..10.0),
        rng.random_range(-10.0..10.0),
        rng.random_range(-3.1..3.1),
    )
}

fn assert_pose_jacobian<M: MotionModel>(model: &M, pose: &Se2, u: &M::Control) {
    let numeric = numerical::jacobian_group_to_group(|x: &Se2| model.predict(x, u), pose, H);
    assert_close(&model.jacobian_pose(pose, u), &numeric, 1e-7);
}

/// Sample covariance of `Log(predicted^-1 sample)` over `n` seeded draws.
fn monte_carlo_covariance(
    predicted: &Se2,
    n: usize,
    mut draw: impl FnMut() -> Se2,
) -> (Vector3<f64>, Matrix3<f64>) {
    let errors: Vec<Vector3<f64>> = (0..n).map(|_| predicted.local(&draw())).collect();
    let mean = errors.iter().sum::<Vector3<f64>>() / n as f64;
    let cov = errors
        .iter()
        .map(|e| (e - mean) * (e - mean).transpose())
        .sum::<Matrix3<f64>>()
        / (n as f64 - 1.0);
    (mean, cov)
}

/// Relative agreement of a Monte Carlo covariance with a propagated one:
/// with 20000 draws the standard error of each entry is about 1% of the
/// scale; 8% also allows for the (small) nonlinearity of the model.
fn assert_covariance_matches(sampled: &Matrix3<f64>, propagated: &Matrix3<f64>) {
    let scale = propagated.amax();
    assert!(scale > 0.0);
    assert_close(&(sampled / scale), &(propagated / scale), 0.08);
}

fn velocity_model() -> VelocityModel {
    VelocityModel::new([0.01, 0.002, 0.003, 0.02, 0.001, 0.002]).expect("valid alphas")
}

fn ackermann_model() -> AckermannModel {
    AckermannModel::new(AckermannGeometry::VICTORIA_PARK, 0.05, 0.02).expect("valid parameters")
}

#[test]
fn odometry_predicts_the_composition_and_its_jacobians_match() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let model = OdometryModel;
    for _ in 0..20 {
        let pose = random_pose(&mut rng);
        let u = OdometryControl {
            delta: random_pose(&mut rng),
            covariance: Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.003)),
        };
        assert_close(
            &model.predict(&pose, &u).matrix(),
            &(pose.matrix() * u.delta.matrix()),
            1e-12,
        );
        assert_pose_jacobian(&model, &pose, &u);
        let numeric = numerical::jacobian_group_to_group(
            |d: &Se2| model.predict(&pose, &OdometryControl { delta: *d, ..u }),
            &u.delta,
            H,
        );
        assert_close(&model.jacobian_control(&pose, &u), &numeric, 1e-7);
        assert_eq!(model.covariance(&pose, &u), u.covariance);
    }
}

#[test]
fn odometry_samples_have_the_increment_covariance() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let model = OdometryModel;
    let pose = Se2::new(1.0, 2.0, 0.5);
    let a = Matrix3::new(0.1, 0.02, 0.0, 0.0, 0.05, 0.01, 0.03, 0.0, 0.02);
    let u = OdometryControl {
        delta: Se2::new(1.0, 0.1, 0.2),
        covariance: a * a.transpose(),
    };
    let predicted = model.predict(&pose, &u);
    let (mean, cov) =
        monte_carlo_covariance(&predicted, 20_000, || model.sample(&pose, &u, &mut rng));
    assert!(mean.amax() < 3e-3, "mean {mean}");
    assert_covariance_matches(&cov, &u.covariance);
}

#[test]
fn odometry_sampling_tolerates_semidefinite_and_non_finite_covariances() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let pose = Se2::new(0.0, 0.0, 0.0);
    let delta = Se2::new(1.0, 0.0, 0.1);
    let fixed_heading = OdometryControl {
        delta,
        covariance: Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.0)),
    };
    let predicted = OdometryModel.predict(&pose, &fixed_heading);
    for _ in 0..100 {
        let s = OdometryModel.sample(&pose, &fixed_heading, &mut rng);
        assert!((s.theta() - predicted.theta()).abs() < 1e-12);
    }
    let broken = OdometryControl {
        delta,
        covariance: Matrix3::from_element(f64::NAN),
    };
    assert_eq!(OdometryModel.sample(&pose, &broken, &mut rng), predicted);
}

/// Probabilistic Robotics (5.9): the world-frame arc, written independently.
fn book_velocity_prediction(pose: &Se2, u: &VelocityControl) -> Vector3<f64> {
    let (x, y, theta) = (pose.x(), pose.y(), pose.theta());
    let r = u.v / u.omega;
    let theta_new = theta + u.omega * u.dt;
    Vector3::new(
        x - r * theta.sin() + r * theta_new.sin(),
        y + r * theta.cos() - r * theta_new.cos(),
        theta_new,
    )
}

fn assert_same_pose(a: &Se2, b: &Vector3<f64>, tol: f64) {
    assert!(
        (a.x() - b.x).abs() < tol && (a.y() - b.y).abs() < tol,
        "{a:?} vs {b}"
    );
    assert!(
        diptych_models::wrap_angle(a.theta() - b.z).abs() < tol,
        "{a:?} vs {b}"
    );
}

#[test]
fn velocity_model_follows_the_book_arc() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let model = velocity_model();
    for _ in 0..50 {
        let pose = random_pose(&mut rng);
        let u = VelocityControl {
            v: rng.random_range(-2.0..3.0),
            omega: rng.random_range(-1.5..1.5),
            dt: rng.random_range(0.05..1.0),
        };
        if (u.omega * u.dt).abs() < 0.05 {
            continue;
        }
        assert_same_pose(
            &model.predict(&pose, &u),
            &book_velocity_prediction(&pose, &u),
            1e-10,
        );
    }
}

#[test]
fn velocity_model_is_continuous_through_the_straight_line_limit() {
    let model = velocity_model();
    let pose = Se2::new(1.0, -2.0, 0.7);
    let straight = model.predict(
        &pose,
        &VelocityControl {
            v: 2.0,
            omega: 0.0,
            dt: 0.5,
        },
    );
    let expected = Vector3::new(1.0 + 0.7f64.cos(), -2.0 + 0.7f64.sin(), 0.7);
    assert_same_pose(&straight, &expected, 1e-14);

    for omega in [1e-12, 1e-9, 1e-6, 1e-4] {
        let arc = model.predict(
            &pose,
            &VelocityControl {
                v: 2.0,
                omega,
                dt: 0.5,
            },
        );
        assert!(straight.local(&arc).norm() < 2.0 * omega, "omega {omega}");
    }
    // Either side of the Taylor threshold |omega dt| = 1e-3.
    let dt = 0.5;
    let below = VelocityControl {
        v: 2.0,
        omega: 2e-3 * (1.0 - 1e-9),
        dt,
    };
    let above = VelocityControl {
        v: 2.0,
        omega: 2e-3 * (1.0 + 1e-9),
        dt,
    };
    let (p_below, p_above) = (model.predict(&pose, &below), model.predict(&pose, &above));
    assert!(p_below.local(&p_above).norm() < 1e-11);
    assert_close(
        &model.jacobian_control(&pose, &below),
        &model.jacobian_control(&pose, &above),
        1e-11,
    );
    assert_same_pose(&p_above, &book_velocity_prediction(&pose, &above), 1e-11);
}

fn velocity_control_jacobian_numeric(
    model: &VelocityModel,
    pose: &Se2,
    u: &VelocityControl,
) -> Matrix3<f64> {
    let f = |p: &Vector3<f64>| {
        let noisy = VelocityControl {
            v: p.x,
            omega: p.y,
            dt: u.dt,
        };
        model
            .predict(pose, &noisy)
            .compose(&Se2::new(0.0, 0.0, p.z * u.dt))
    };
    numerical::jacobian_vector_to_group(f, &Vector3::new(u.v, u.omega, 0.0), H)
}

#[test]
fn velocity_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let model = velocity_model();
    let mut controls: Vec<VelocityControl> = (0..20)
        .map(|_| VelocityControl {
            v: rng.random_range(-2.0..3.0),
            omega: rng.random_range(-1.5..1.5),
            dt: rng.random_range(0.05..1.0),
        })
        .collect();
    for omega in [0.0, 1e-9, 1e-4, 2e-3, -2e-3] {
        controls.push(VelocityControl {
            v: 1.5,
            omega,
            dt: 0.5,
        });
    }
    for u in controls {
        let pose = random_pose(&mut rng);
        assert_pose_jacobian(&model, &pose, &u);
        let numeric = velocity_control_jacobian_numeric(&model, &pose, &u);
        assert_close(&model.jacobian_control(&pose, &u), &numeric, 1e-7);
    }
}

#[test]
fn velocity_samples_match_the_propagated_covariance() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let model = velocity_model();
    let pose = Se2::new(3.0, 1.0, -0.4);
    for u in [
        VelocityControl {
            v: 1.0,
            omega: 0.5,
            dt: 0.5,
        },
        VelocityControl {
            v: 1.0,
            omega: 0.0,
            dt: 0.5,
        },
    ] {
        let predicted = model.predict(&pose, &u);
        let (mean, cov) =
            monte_carlo_covariance(&predicted, 20_000, || model.sample(&pose, &u, &mut rng));
        assert!(mean.amax() < 3e-3, "mean {mean}");
        assert_covariance_matches(&cov, &model.covariance(&pose, &u));
    }
}

#[test]
fn invalid_motion_parameters_are_rejected() {
    assert_eq!(
        VelocityModel::new([0.1, -0.1, 0.0, 0.0, 0.0, 0.0]),
        Err(MotionError::Negative("alpha"))
    );
    assert_eq!(
        VelocityModel::new([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Err(MotionError::NonFinite("alpha"))
    );
    let no_wheelbase = AckermannGeometry {
        wheelbase: 0.0,
        ..AckermannGeometry::VICTORIA_PARK
    };
    assert_eq!(
        AckermannModel::new(no_wheelbase, 0.1, 0.1),
        Err(MotionError::NotPositive("wheelbase"))
    );
    let nan_offset = AckermannGeometry {
        laser_left: f64::NAN,
        ..AckermannGeometry::VICTORIA_PARK
    };
    assert_eq!(
        AckermannModel::new(nan_offset, 0.1, 0.1),
        Err(MotionError::NonFinite("laser_left"))
    );
    assert_eq!(
        AckermannModel::new(AckermannGeometry::VICTORIA_PARK, -0.1, 0.1),
        Err(MotionError::Negative("sigma_speed"))
    );
}

/// The Victoria Park Euler step in the world frame, as in the vehicle notes.
fn euler_ackermann(pose: &Se2, u: &AckermannControl, g: &AckermannGeometry) -> Vector3<f64> {
    let (x, y, phi) = (pose.x(), pose.y(), pose.theta());
    let tan = u.steering.tan();
    let vc = u.speed / (1.0 - tan * g.encoder_offset / g.wheelbase);
    let k = vc / g.wheelbase * tan;
    Vector3::new(
        x + u.dt * (vc * phi.cos() - k * (g.laser_forward * phi.sin() + g.laser_left * phi.cos())),
        y + u.dt * (vc * phi.sin() + k * (g.laser_forward * phi.cos() - g.laser_left * phi.sin())),
        phi + u.dt * k,
    )
}

#[test]
fn ackermann_model_is_the_victoria_park_euler_step() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let model = ackermann_model();
    for _ in 0..50 {
        let pose = random_pose(&mut rng);
        let u = AckermannControl {
            speed: rng.random_range(-0.1..6.6),
            steering: rng.random_range(-0.6..0.6),
            dt: 0.025,
        };
        let expected = euler_ackermann(&pose, &u, &AckermannGeometry::VICTORIA_PARK);
        assert_same_pose(&model.predict(&pose, &u), &expected, 1e-12);
    }
}

#[test]
fn ackermann_jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(32);
    let model = ackermann_model();
    let mut controls: Vec<AckermannControl> = (0..20)
        .map(|_| AckermannControl {
            speed: rng.random_range(-0.1..6.6),
            steering: rng.random_range(-0.6..0.6),
            dt: rng.random_range(0.01..0.3),
        })
        .collect();
    controls.push(AckermannControl {
        speed: 3.0,
        steering: 0.0,
        dt: 0.025,
    });
    controls.push(AckermannControl {
        speed: 0.0,
        steering: 0.3,
        dt: 0.025,
    });
    for u in controls {
        let pose = random_pose(&mut rng);
        assert_pose_jacobian(&model, &pose, &u);
        let f = |p: &Vector2<f64>| {
            model.predict(
                &pose,
                &AckermannControl {
                    speed: p.x,
                    steering: p.y,
                    dt: u.dt,
                },
            )
        };
        let numeric = numerical::jacobian_vector_to_group(f, &Vector2::new(u.speed, u.steering), H);
        assert_close(&model.jacobian_control(&pose, &u), &numeric, 1e-7);
    }
}

#[test]
fn ackermann_samples_match_the_propagated_covariance() {
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let model = AckermannModel::new(AckermannGeometry::VICTORIA_PARK, 0.3, 0.05).expect("valid");
    let pose = Se2::new(-67.6, -41.7, 0.62);
    for steering in [0.0, 0.3] {
        let u = AckermannControl {
            speed: 4.0,
            steering,
            dt: 0.2,
        };
        let predicted = model.predict(&pose, &u);
        let (mean, cov) =
            monte_carlo_covariance(&predicted, 20_000, || model.sample(&pose, &u, &mut rng));
        assert!(mean.amax() < 3e-3, "mean {mean}");
        assert_covariance_matches(&cov, &model.covariance(&pose, &u));
    }
}

fn rot_trans_rot_model() -> RotTransRotModel {
    RotTransRotModel::new([0.02, 0.01, 0.03, 0.005]).expect("valid alphas")
}

/// Table 5.6 of Probabilistic Robotics written out in world coordinates:
/// the pose after `[rot1, trans, rot2]` from `pose`.
fn book_odometry_step(pose: &Se2, [rot1, trans, rot2]: [f64; 3]) -> Vector3<f64> {
    let theta = pose.theta();
    Vector3::new(
        pose.x() + trans * (theta + rot1).cos(),
        pose.y() + trans * (theta + rot1).sin(),
        theta + rot1 + rot2,
    )
}

#[test]
fn rot_trans_rot_decomposes_and_recomposes_the_increment_as_the_book_does() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    for _ in 0..100 {
        let pose = random_pose(&mut rng);
        let delta = Se2::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let parts = RotTransRotModel::decompose(&delta);
        assert!(RotTransRotModel::compose_parts(parts).approx_eq(&delta, 1e-12));
        let model = rot_trans_rot_model();
        let u = IncrementControl { delta };
        assert_same_pose(
            &model.predict(&pose, &u),
            &book_odometry_step(&pose, parts),
            1e-9,
        );
        assert_pose_jacobian(&model, &pose, &u);
    }
    // A turn in place has no direction of travel: all of it is rot2.
    let turn = RotTransRotModel::decompose(&Se2::new(0.0, 0.0, 0.4));
    assert_eq!(turn, [0.0, 0.0, 0.4]);
}

#[test]
fn rot_trans_rot_control_jacobian_matches_central_differences() {
    let model = rot_trans_rot_model();
    let pose = Se2::new(1.0, -2.0, 0.7);
    for delta in [Se2::new(0.8, 0.3, 0.2), Se2::new(-0.5, 0.1, -0.4)] {
        let u = IncrementControl { delta };
        let parts = RotTransRotModel::decompose(&delta);
        let predicted = model.predict(&pose, &u);
        let mut numeric = Matrix3::zeros();
        for k in 0..3 {
            let (mut plus, mut minus) = (parts, parts);
            plus[k] += H;
            minus[k] -= H;
            let f = |p| predicted.local(&pose.compose(&RotTransRotModel::compose_parts(p)));
            numeric.set_column(k, &((f(plus) - f(minus)) / (2.0 * H)));
        }
        assert_close(&model.jacobian_control(&pose, &u), &numeric, 1e-7);
    }
}

#[test]
fn rot_trans_rot_samples_match_the_propagated_covariance() {
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let model = RotTransRotModel::new([0.002, 0.001, 0.003, 0.0005]).expect("valid");
    let pose = Se2::new(3.0, 1.0, -0.4);
    for delta in [Se2::new(0.5, 0.05, 0.1), Se2::new(0.2, -0.3, -0.6)] {
        let u = IncrementControl { delta };
        let predicted = model.predict(&pose, &u);
        let (mean, cov) =
            monte_carlo_covariance(&predicted, 20_000, || model.sample(&pose, &u, &mut rng));
        assert!(mean.amax() < 3e-3, "mean {mean}");
        assert_covariance_matches(&cov, &model.covariance(&pose, &u));
    }
}

#[test]
fn motion_models_read_back_from_their_serde_form_and_bad_parameters_are_refused() {
    let models = [
        AnyMotionModel::Odometry(OdometryModel),
        AnyMotionModel::Velocity(velocity_model()),
        AnyMotionModel::Ackermann(ackermann_model()),
        AnyMotionModel::RotTransRot(rot_trans_rot_model()),
    ];
    for model in models {
        let text = serde_json::to_string(&model).expect("serialises");
        let back: AnyMotionModel = serde_json::from_str(&text).expect("reads back");
        assert_eq!(back, model, "{text}");
    }
    assert_eq!(
        serde_json::to_string(&AnyMotionModel::Odometry(OdometryModel)).expect("serialises"),
        "\"Odometry\""
    );
    for bad in [
        r#"{"Velocity": {"alphas": [-1, 0, 0, 0, 0, 0]}}"#,
        r#"{"RotTransRot": {"alphas": [0, 0, -0.1, 0]}}"#,
        r#"{"Ackermann": {"sigma_speed": 0.1, "sigma_steering": 0.1, "wheelbase": 0,
            "encoder_offset": 0, "laser_forward": 0, "laser_left": 0}}"#,
    ] {
        let error = serde_json::from_str::<AnyMotionModel>(bad).expect_err(bad);
        assert!(
            error.to_string().contains("motion model parameter"),
            "{error}"
        );
    }
}

fn any_models() -> [(AnyMotionModel, Control); 4] {
    [
        (
            AnyMotionModel::Odometry(OdometryModel),
            Control::Odometry(OdometryControl {
                delta: Se2::new(0.5, 0.1, 0.2),
                covariance: Matrix3::identity() * 0.01,
            }),
        ),
        (
            AnyMotionModel::Velocity(velocity_model()),
            Control::Velocity(VelocityControl {
                v: 1.0,
                omega: 0.3,
                dt: 0.4,
            }),
        ),
        (
            AnyMotionModel::Ackermann(ackermann_model()),
            Control::Ackermann(AckermannControl {
                speed: 3.0,
                steering: 0.1,
                dt: 0.025,
            }),
        ),
        (
            AnyMotionModel::RotTransRot(rot_trans_rot_model()),
            Control::Increment(IncrementControl {
                delta: Se2::new(0.4, -0.1, 0.3),
            }),
        ),
    ]
}

#[test]
fn any_motion_model_dispatches_to_the_concrete_model() {
    let pose = Se2::new(1.0, 2.0, 3.0);
    let [odo, vel, ack, _] = any_models();
    let odo_u = OdometryControl {
        delta: Se2::new(0.5, 0.1, 0.2),
        covariance: Matrix3::identity() * 0.01,
    };
    assert_eq!(
        odo.0.predict(&pose, &odo.1),
        OdometryModel.predict(&pose, &odo_u)
    );
    assert_eq!(
        odo.0.covariance(&pose, &odo.1),
        OdometryModel.covariance(&pose, &odo_u)
    );
    let vel_u = VelocityControl {
        v: 1.0,
        omega: 0.3,
        dt: 0.4,
    };
    assert_eq!(
        vel.0.predict(&pose, &vel.1),
        velocity_model().predict(&pose, &vel_u)
    );
    assert_eq!(
        vel.0.jacobian_pose(&pose, &vel.1),
        velocity_model().jacobian_pose(&pose, &vel_u)
    );
    let ack_u = AckermannControl {
        speed: 3.0,
        steering: 0.1,
        dt: 0.025,
    };
    assert_eq!(
        ack.0.covariance(&pose, &ack.1),
        ackermann_model().covariance(&pose, &ack_u)
    );
    let (mut rng_a, mut rng_b) = (ChaCha8Rng::seed_from_u64(5), ChaCha8Rng::seed_from_u64(5));
    assert_eq!(
        ack.0.sample(&pose, &ack.1, &mut rng_a),
        ackermann_model().sample(&pose, &ack_u, &mut rng_b)
    );
    for (model, u) in any_models() {
        assert_pose_jacobian(&model, &pose, &u);
    }
}

#[test]
fn any_motion_model_accepts_only_its_kind() {
    let models = any_models();
    for (i, (model, _)) in models.iter().enumerate() {
        for (j, (_, u)) in models.iter().enumerate() {
            assert_eq!(model.accepts(u), i == j);
        }
    }
}

#[test]
#[cfg_attr(debug_assertions, should_panic(expected = "does not match"))]
fn a_mismatched_control_leaves_the_pose_unchanged_in_release() {
    let [(odometry, _), (_, velocity_control), _, _] = any_models();
    let pose = Se2::new(1.0, 2.0, 0.3);
    assert_eq!(odometry.predict(&pose, &velocity_control), pose);
    assert_eq!(
        odometry.covariance(&pose, &velocity_control),
        Matrix3::zeros()
    );
    assert_eq!(
        odometry.jacobian_pose(&pose, &velocity_control),
        Matrix3::identity()
    );
}

fn ackermann_burst(rng: &mut ChaCha8Rng, n: usize) -> Vec<AckermannControl> {
    (0..n)
        .map(|_| AckermannControl {
            speed: rng.random_range(2.0..5.0),
            steering: rng.random_range(-0.4..0.4),
            dt: 0.025,
        })
        .collect()
}

#[test]
fn compound_equals_applying_controls_one_by_one() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let model = ackermann_model();
    let pose = random_pose(&mut rng);
    let controls = ackermann_burst(&mut rng, 9);
    let (predicted, jacobian, covariance) = compound(&model, &pose, &controls);

    let mut x = pose;
    let mut sigma = Matrix3::zeros();
    for u in &controls {
        let f = model.jacobian_pose(&x, u);
        sigma = f * sigma * f.transpose() + model.covariance(&x, u);
        x = model.predict(&x, u);
    }
    assert!(predicted.local(&x).norm() < 1e-12);
    assert_close(&covariance, &sigma, 1e-15);

    let chain = |start: &Se2| controls.iter().fold(*start, |p, u| model.predict(&p, u));
    let numeric = numerical::jacobian_group_to_group(chain, &pose, H);
    assert_close(&jacobian, &numeric, 1e-7);

    let (same, identity, zero) = compound(&model, &pose, &[]);
    assert_eq!(
        (same, identity, zero),
        (pose, Matrix3::identity(), Matrix3::zeros())
    );
}

#[test]
fn compound_covariance_matches_sequential_sampling() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let model = AckermannModel::new(AckermannGeometry::VICTORIA_PARK, 0.3, 0.05).expect("valid");
    let pose = Se2::new(2.0, -1.0, 1.0);
    let controls = ackermann_burst(&mut rng, 9);
    let (predicted, _, covariance) = compound(&model, &pose, &controls);
    let (mean, sampled) = monte_carlo_covariance(&predicted, 20_000, || {
        controls
            .iter()
            .fold(pose, |p, u| model.sample(&p, u, &mut rng))
    });
    assert!(mean.amax() < 3e-3, "mean {mean}");
    assert_covariance_matches(&sampled, &covariance);
}
