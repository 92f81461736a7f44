//! Hand-checked values: closed-form motions, Euler-angle and quaternion
//! conventions, angle wrapping, and invalid-input handling.

use diptych_geometry::numerical::jacobian_group_to_vector;
use diptych_geometry::{LieGroup, Se2, Se3, So2, So3, wrap_angle};
use nalgebra::{Matrix3, Vector1, Vector2, Vector3, Vector6};
use std::f64::consts::{FRAC_PI_2, PI};

fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

#[test]
fn wrap_angle_maps_into_half_open_interval() {
    assert_eq!(wrap_angle(PI), PI);
    assert_eq!(wrap_angle(-PI), PI);
    assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(-0.5 - 4.0 * PI) + 0.5).abs() < 1e-12);
    assert!((wrap_angle(0.25) - 0.25).abs() == 0.0);
    // In range: unchanged, bit for bit (a wrap through `rem_euclid` moves
    // small negative angles by the rounding of `theta + TAU`).
    for theta in [-0.1, -1e-3, -2.5, -PI + 1e-9, 1e-17, -1e-17, 3.0] {
        assert_eq!(wrap_angle(theta), theta, "{theta}");
    }
}

#[test]
fn so2_angle_is_in_half_open_interval() {
    assert_eq!(So2::from_angle(PI).angle(), PI);
    assert_eq!(So2::from_angle(-PI).angle(), PI);
    assert_eq!(So2::exp(&Vector1::new(-PI)).log()[0], PI);
    let r = So2::from_angle(0.3).compose(&So2::from_angle(0.4));
    assert!((r.angle() - 0.7).abs() < 1e-15);
    assert!(So2::from_cos_sin(0.0, 0.0).is_none());
    assert!(So2::from_cos_sin(f64::NAN, 1.0).is_none());
    let half = So2::from_cos_sin(0.0, 2.0).expect("nonzero");
    assert!((half.angle() - FRAC_PI_2).abs() < 1e-15);
}

#[test]
fn se2_exp_of_pure_rotation_keeps_the_origin() {
    let x = Se2::exp(&Vector3::new(0.0, 0.0, 1.2));
    assert_eq!(x.translation, Vector2::zeros());
    assert!((x.theta() - 1.2).abs() < 1e-15);
}

#[test]
fn se2_exp_follows_a_circular_arc() {
    // Unit forward speed with turn rate w for unit time: a circle of radius 1/w.
    let w = FRAC_PI_2;
    let x = Se2::exp(&Vector3::new(1.0, 0.0, w));
    let radius = 1.0 / w;
    let expected = Vector2::new(radius * w.sin(), radius * (1.0 - w.cos()));
    assert!((x.translation - expected).norm() < 1e-15, "{x}");
    assert!((x.theta() - w).abs() < 1e-15);
}

#[test]
fn se2_accessors_and_matrix_agree() {
    let x = Se2::new(1.0, -2.0, 0.5);
    assert_eq!(x.to_vector(), Vector3::new(1.0, -2.0, 0.5));
    let p = Vector2::new(0.3, 0.7);
    let homogeneous = x.matrix() * Vector3::new(p.x, p.y, 1.0);
    assert!((homogeneous.xy() - x.act(&p)).norm() < 1e-15);
    assert!((x.inverse_act(&x.act(&p)) - p).norm() < 1e-15);
}

#[test]
fn se2_tangent_to_world_maps_right_perturbations_to_world_increments() {
    let x = Se2::new(1.0, -2.0, 0.8);
    let numeric = jacobian_group_to_vector(|g: &Se2| g.to_vector(), &x, 1e-6);
    assert!((numeric - x.tangent_to_world()).norm() < 1e-9);
    assert!((x.world_to_tangent() * x.tangent_to_world() - Matrix3::identity()).norm() < 1e-15);
}

#[test]
fn se2_log_near_pi_is_finite_and_round_trips() {
    let x = Se2::new(0.5, 1.5, PI - 1e-12);
    let xi = x.log();
    assert!(xi.iter().all(|v| v.is_finite()));
    assert!(Se2::exp(&xi).approx_eq(&x, 1e-9));
}

#[test]
fn from_rpy_is_yaw_pitch_roll_composition() {
    let (roll, pitch, yaw) = (0.3, -0.7, 2.1);
    let expected = rot_z(yaw) * rot_y(pitch) * rot_x(roll);
    let got = So3::from_rpy(roll, pitch, yaw).matrix();
    assert!((got - expected).norm() < 1e-14, "{got}\n{expected}");
    let (r, p, y) = So3::from_rpy(roll, pitch, yaw).to_rpy();
    assert!((r - roll).abs() < 1e-12 && (p - pitch).abs() < 1e-12 && (y - yaw).abs() < 1e-12);
}

#[test]
fn quaternion_round_trip_normalises_and_fixes_the_sign() {
    let (x, y, z, w): (f64, f64, f64, f64) = (0.1, -0.4, 0.2, -0.8);
    let norm = (x * x + y * y + z * z + w * w).sqrt();
    let r = So3::from_xyzw(2.0 * x, 2.0 * y, 2.0 * z, 2.0 * w).expect("valid quaternion");
    let q = r.to_xyzw();
    let expected = [-x / norm, -y / norm, -z / norm, -w / norm];
    for (a, b) in q.iter().zip(expected) {
        assert!((a - b).abs() < 1e-15, "{q:?} vs {expected:?}");
    }
    let again = So3::from_xyzw(q[0], q[1], q[2], q[3]).expect("valid quaternion");
    assert!(again.approx_eq(&r, 1e-15));
    assert!(So3::from_xyzw(0.0, 0.0, 0.0, 0.0).is_none());
    assert!(So3::from_xyzw(f64::NAN, 0.0, 0.0, 1.0).is_none());
    assert!(So3::from_xyzw(f64::INFINITY, 0.0, 0.0, 1.0).is_none());
}

#[test]
fn quaternion_sign_does_not_change_the_logarithm() {
    let q = [0.3, 0.1, -0.2, 0.5];
    let plus = So3::from_xyzw(q[0], q[1], q[2], q[3]).expect("valid");
    let minus = So3::from_xyzw(-q[0], -q[1], -q[2], -q[3]).expect("valid");
    assert!((plus.log() - minus.log()).norm() < 1e-15);
    assert!(plus.log().norm() <= PI);
}

#[test]
fn so3_log_at_exactly_pi_returns_the_axis() {
    let r = So3::from_xyzw(1.0, 0.0, 0.0, 0.0).expect("valid");
    let w = r.log();
    assert!((w.norm() - PI).abs() < 1e-15);
    assert!((w.x.abs() - PI).abs() < 1e-15 && w.y == 0.0 && w.z == 0.0);
    assert!((r.matrix() - rot_x(PI)).norm() < 1e-15);
}

#[test]
fn so3_exp_and_log_of_tiny_rotations_are_exact_to_first_order() {
    let w = Vector3::new(1e-12, -2e-12, 3e-12);
    let r = So3::exp(&w);
    assert!((r.log() - w).norm() < 1e-27);
    let expected = Matrix3::identity() + So3::hat(&w);
    assert!((r.matrix() - expected).norm() < 1e-22);
}

#[test]
fn so3_from_matrix_projects_onto_rotations() {
    let r = So3::from_rpy(0.2, 0.4, -1.0);
    let noisy = r.matrix() + Matrix3::new(1e-4, -2e-4, 0.0, 0.0, 3e-4, 1e-4, -1e-4, 0.0, 2e-4);
    let projected = So3::from_matrix(&noisy).expect("finite");
    assert!(projected.approx_eq(&r, 1e-3));
    let m = projected.matrix();
    assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-14);
    assert!((m.determinant() - 1.0).abs() < 1e-14);
    let reflection = Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    let from_reflection = So3::from_matrix(&reflection).expect("finite");
    assert!((from_reflection.matrix().determinant() - 1.0).abs() < 1e-14);
    let mut bad = Matrix3::identity();
    bad[(1, 2)] = f64::NAN;
    assert!(So3::from_matrix(&bad).is_none());
}

#[test]
fn se3_exp_of_pure_translation_is_that_translation() {
    let x = Se3::exp(&Vector6::new(0.0, 0.0, 0.0, 1.0, -2.0, 3.0));
    assert_eq!(x.translation, Vector3::new(1.0, -2.0, 3.0));
    assert_eq!(x.rotation, So3::identity());
}

#[test]
fn se3_exp_follows_a_helix() {
    // Turn about z at rate w while moving forward along x and up along z:
    // a planar arc of radius 1/w, lifted by the z velocity.
    let w = FRAC_PI_2;
    let x = Se3::exp(&Vector6::new(0.0, 0.0, w, 1.0, 0.0, 0.5));
    let radius = 1.0 / w;
    let expected = Vector3::new(radius * w.sin(), radius * (1.0 - w.cos()), 0.5);
    assert!((x.translation - expected).norm() < 1e-15, "{x}");
    assert!((x.rotation.matrix() - rot_z(w)).norm() < 1e-15);
}

#[test]
fn se3_tangent_is_rotation_first() {
    let xi = Vector6::new(0.1, 0.2, 0.3, 4.0, 5.0, 6.0);
    let x = Se3::exp(&xi);
    assert!((x.rotation.log() - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-15);
    let hat = Se3::hat(&xi);
    assert_eq!(
        hat.fixed_view::<3, 1>(0, 3).into_owned(),
        Vector3::new(4.0, 5.0, 6.0)
    );
}

#[test]
fn se3_new_matches_parts_and_matrix() {
    let x = Se3::new(1.0, 2.0, 3.0, 0.1, 0.2, 0.3);
    assert_eq!(x.rotation, So3::from_rpy(0.1, 0.2, 0.3));
    let p = Vector3::new(-0.5, 0.25, 2.0);
    let homogeneous = x.matrix() * p.push(1.0);
    assert!((homogeneous.xyz() - x.act(&p)).norm() < 1e-15);
    assert!((x.inverse_act(&x.act(&p)) - p).norm() < 1e-14);
}

#[test]
fn displays_are_readable() {
    assert_eq!(
        format!("{}", Se2::new(1.0, 2.0, 0.5)),
        "Se2(x: 1, y: 2, theta: 0.5)"
    );
    assert_eq!(format!("{}", So2::from_angle(0.0)), "So2(0 rad)");
    assert!(format!("{}", Se3::identity()).starts_with("Se3(t: [0, 0, 0], So3("));
}
