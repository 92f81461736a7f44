mod common;

use common::{Room, laser};
use diptych_geometry::numerical::jacobian_group_to_vector;
use diptych_geometry::{LieGroup, Se2};
use diptych_laser::likelihood::strided_points_in_body;
use diptych_laser::matcher::correlative::{SearchWindow, search, search_exhaustive};
use diptych_laser::matcher::refine::point_residual;
use diptych_laser::{
    InverseSensorModel, LaserError, LookupMap, MatchConfig, OccupancyGrid, match_scan_to_lookup,
    match_scan_to_map, match_scan_to_scan, prepare_for_scan, prepare_for_scan_into,
};
use nalgebra::{SVector, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The office mapped at `res` from a ring of known poses.
fn office_map(res: f64, seed: u64) -> (Room, OccupancyGrid) {
    let room = Room::office();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut grid = OccupancyGrid::new(res).unwrap();
    for k in 0..16 {
        let t = k as f64 / 16.0 * std::f64::consts::TAU;
        let pose = Se2::new(-1.0 + 2.5 * t.cos(), 0.3 + 2.2 * t.sin(), 2.0 * t);
        for _ in 0..2 {
            let scan = room.scan(&pose, &laser(), 0.005, &mut rng);
            InverseSensorModel::default()
                .integrate(&mut grid, &scan, &pose)
                .unwrap();
        }
    }
    (room, grid)
}

/// A pose in the free middle of the office.
fn random_pose(rng: &mut ChaCha8Rng) -> Se2 {
    Se2::new(
        rng.random_range(-3.0..0.0),
        rng.random_range(-1.0..2.5),
        rng.random_range(-3.1..3.1),
    )
}

#[test]
fn branch_and_bound_equals_the_exhaustive_search() {
    let (room, grid) = office_map(0.05, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let config = MatchConfig::default();
    let known = grid.known_box().unwrap().grown(12);
    // Half the room: many points fall past the table's edges.
    let part = diptych_laser::CellBox {
        width: known.width / 2,
        ..known
    };
    for (k, bounds) in [
        (0usize, known),
        (1, known),
        (2, part),
        (5, known),
        (5, part),
    ] {
        let map = LookupMap::build(&grid, bounds, &config.field, 12.0, k);
        for _ in 0..5 {
            let truth = random_pose(&mut rng);
            let scan = room.scan(&truth, &laser(), 0.02, &mut rng);
            let points = strided_points_in_body(&scan, 3, f64::INFINITY);
            let initial = truth.compose(&Se2::new(
                rng.random_range(-0.15..0.15),
                rng.random_range(-0.15..0.15),
                rng.random_range(-0.08..0.08),
            ));
            let window = SearchWindow {
                cells: 5,
                angles: 8,
                angular_step: 0.015,
            };
            let exhaustive = search_exhaustive(&map, &points, &initial, &window);
            let fast = search(&map, &points, &initial, &window);
            assert_eq!(fast.score, exhaustive.score, "k = {k}");
            assert_eq!(fast.pose, exhaustive.pose, "k = {k}");
            assert_eq!(exhaustive.evaluated, 11 * 11 * 17);
            if k == 5 && bounds == known {
                assert!(
                    fast.evaluated < exhaustive.evaluated / 4,
                    "{} of {}",
                    fast.evaluated,
                    exhaustive.evaluated
                );
            }
        }
    }
}

#[test]
fn residual_jacobian_matches_numerical_differentiation() {
    let (_, grid) = office_map(0.05, 3);
    let config = MatchConfig::default();
    let map = LookupMap::build(&grid, grid.known_box().unwrap(), &config.field, 12.0, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut informative = 0;
    for _ in 0..200 {
        let pose = random_pose(&mut rng);
        let p = Vector2::new(rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0));
        let (_, analytic) = point_residual(&map.distance, 0.05, &pose, &p);
        let numeric = jacobian_group_to_vector::<Se2, 3, 1>(
            |x| SVector::<f64, 1>::new(point_residual(&map.distance, 0.05, x, &p).0),
            &pose,
            1e-7,
        );
        let err = (analytic - numeric).norm();
        assert!(
            err <= 1e-4 * (1.0 + analytic.norm()),
            "{analytic} vs {numeric}"
        );
        if analytic.norm() > 1.0 {
            informative += 1;
        }
    }
    assert!(informative > 50, "only {informative} points near walls");
}

#[test]
fn scan_to_map_recovers_known_offsets() {
    let (room, grid) = office_map(0.05, 5);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    // Offsets up to 0.3 m per body axis reach 0.3 * sqrt(2) m along a
    // world axis: a 0.45 m window holds them.
    let config = MatchConfig {
        search_xy: 0.45,
        search_theta: 0.25,
        ..MatchConfig::default()
    };
    let bounds = grid.known_box().unwrap().grown(30);
    let everything = LookupMap::build(&grid, bounds, &config.field, laser().range_max, 5);
    let mut reused = LookupMap::build(&grid, bounds.grown(5), &config.field, 20.0, 8);
    let (mut worst_t, mut worst_r) = (0.0f64, 0.0f64);
    let (mut refined_sum, mut correlative_sum) = (0.0, 0.0);
    for _ in 0..40 {
        let truth = random_pose(&mut rng);
        let scan = room.scan(&truth, &laser(), 0.02, &mut rng);
        let offset = Se2::new(
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.2..0.2),
        );
        let initial = truth.compose(&offset);
        let result = match_scan_to_map(&grid, &scan, &initial, &config).unwrap();
        // The window prepared for the scan holds everything the search
        // reaches: the same answer as on the whole map.
        let whole = match_scan_to_lookup(&everything, &scan, &initial, &config).unwrap();
        let prepared = prepare_for_scan(&grid, &scan, &initial, &config).unwrap();
        assert_eq!(
            match_scan_to_lookup(&prepared, &scan, &initial, &config).unwrap(),
            result
        );
        // A map rebuilt in place (after holding another window, with more
        // levels) answers as a fresh one.
        prepare_for_scan_into(&mut reused, &grid, &scan, &initial, &config).unwrap();
        assert_eq!(
            match_scan_to_lookup(&reused, &scan, &initial, &config).unwrap(),
            result
        );
        assert_eq!(result.correlative_pose, whole.correlative_pose);
        assert_eq!(result.correlative_score, whole.correlative_score);
        assert!(result.pose.approx_eq(&whole.pose, 1e-9));
        // The search's score is the likelihood field model at cell
        // resolution (one model, two uses).
        let model = config
            .field
            .log_likelihood(&everything.distance, &scan, &result.correlative_pose)
            .unwrap();
        assert!(
            (model - result.correlative_score).abs() < 1e-3 * model.abs(),
            "{model} vs {}",
            result.correlative_score
        );
        let e = truth.local(&result.pose);
        worst_t = worst_t.max(e.fixed_rows::<2>(0).norm());
        worst_r = worst_r.max(e.z.abs());
        refined_sum += e.fixed_rows::<2>(0).norm();
        correlative_sum += truth
            .local(&result.correlative_pose)
            .fixed_rows::<2>(0)
            .norm();
    }
    assert!(worst_t < 0.02, "translation error {worst_t} m");
    assert!(worst_r < 0.005, "rotation error {worst_r} rad");
    // Refinement goes below the cell size of the correlative search.
    assert!(
        refined_sum < 0.6 * correlative_sum,
        "refined {refined_sum}, correlative {correlative_sum}"
    );
}

#[test]
fn covariance_is_consistent_over_seeded_trials() {
    let trials = 100;
    let mut nees_sum = 0.0;
    // The field's sigma_hit (0.05 m) equals the simulated range noise.
    let config = MatchConfig::default();
    let sigma = config.field.sigma_hit;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for t in 0..trials {
        let (room, grid) = office_map(0.05, 100 + t);
        let truth = random_pose(&mut rng);
        let scan = room.scan(&truth, &laser(), sigma, &mut rng);
        let initial = truth.compose(&Se2::new(0.1, -0.1, 0.05));
        let result = match_scan_to_map(&grid, &scan, &initial, &config).unwrap();
        let e: Vector3<f64> = truth.local(&result.pose);
        let cov = result.covariance;
        assert!(cov.cholesky().is_some());
        assert_eq!(cov, cov.transpose());
        let nees = e.dot(&(cov.try_inverse().unwrap() * e));
        nees_sum += nees;
    }
    let dof = 3.0 * trials as f64;
    let lo = diptych_models::chi2_quantile(0.005, dof).unwrap() / trials as f64;
    let hi = diptych_models::chi2_quantile(0.995, dof).unwrap() / trials as f64;
    let mean = nees_sum / trials as f64;
    println!("mean NEES {mean} band [{lo}, {hi}]");
    assert!(
        mean > lo && mean < hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
}

#[test]
fn scan_to_scan_recovers_the_relative_pose() {
    let room = Room::office();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let config = MatchConfig::default();
    for _ in 0..10 {
        let a = random_pose(&mut rng);
        let relative = Se2::new(
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.2..0.2),
            rng.random_range(-0.15..0.15),
        );
        let b = a.compose(&relative);
        let reference = room.scan(&a, &laser(), 0.01, &mut rng);
        let scan = room.scan(&b, &laser(), 0.01, &mut rng);
        let guess = relative.compose(&Se2::new(0.1, -0.1, 0.05));
        let result = match_scan_to_scan(&reference, &scan, &guess, &config).unwrap();
        let e = relative.local(&result.pose);
        assert!(
            e.fixed_rows::<2>(0).norm() < 0.03 && e.z.abs() < 0.01,
            "error {e:?}"
        );
    }
}

#[test]
fn bad_match_input_is_a_typed_error() {
    let (room, grid) = office_map(0.1, 10);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let pose = Se2::new(0.0, 0.0, 0.0);
    let scan = room.scan(&pose, &laser(), 0.0, &mut rng);
    let config = MatchConfig::default();
    let bad = MatchConfig {
        search_xy: 0.0,
        ..config
    };
    assert!(matches!(
        match_scan_to_map(&grid, &scan, &pose, &bad),
        Err(LaserError::InvalidConfig(_))
    ));
    assert!(matches!(
        match_scan_to_map(&grid, &scan, &Se2::new(0.0, f64::INFINITY, 0.0), &config),
        Err(LaserError::NonFinitePose)
    ));
    let mut silent = scan.clone();
    silent.ranges.iter_mut().for_each(|r| *r = f64::NAN);
    assert!(matches!(
        match_scan_to_map(&grid, &silent, &pose, &config),
        Err(LaserError::InvalidScan(_))
    ));
    let near_only = MatchConfig {
        max_point_range: Some(0.05),
        ..config
    };
    assert!(matches!(
        match_scan_to_map(&grid, &scan, &pose, &near_only),
        Err(LaserError::InvalidScan(_))
    ));
    let negative = MatchConfig {
        max_point_range: Some(-1.0),
        ..config
    };
    assert!(matches!(
        match_scan_to_map(&grid, &scan, &pose, &negative),
        Err(LaserError::InvalidConfig(_))
    ));
    let within = MatchConfig {
        max_point_range: Some(3.0),
        ..config
    };
    let r = match_scan_to_map(&grid, &scan, &pose, &within).unwrap();
    assert!(r.points < scan.points_in_body().len());
    // A return a kilometre away: Olson's step would rotate too many points,
    // and with a set step the window to prepare is too large.
    let mut far = scan.clone();
    far.geometry.range_max = 1e9;
    far.ranges[0] = 1e6;
    assert!(matches!(
        match_scan_to_map(&grid, &far, &pose, &config),
        Err(LaserError::InvalidConfig(_))
    ));
    let stepped = MatchConfig {
        angular_step: Some(0.01),
        ..config
    };
    assert!(matches!(
        match_scan_to_map(&grid, &far, &pose, &stepped),
        Err(LaserError::InvalidScan(_))
    ));
    // An empty map: the answer is the initial pose's neighbourhood, with a
    // covariance no smaller than the search window's prior.
    let empty = OccupancyGrid::new(0.1).unwrap();
    let r = match_scan_to_map(&empty, &scan, &pose, &config).unwrap();
    assert!(r.covariance[(0, 0)] > 0.25 * config.search_xy.powi(2));
    assert_eq!(r.correlative_pose, pose);
    assert_eq!(r.pose, pose);
}

#[test]
fn a_corridor_leaves_its_axis_uncertain() {
    // Walls through cell centres: a wall on a cell boundary is drawn as a
    // ragged mix of two rows, whose texture would pin the axis.
    let room = Room::new(
        &[(0.0, -1.975), (60.0, -1.975), (60.0, 2.025), (0.0, 2.025)],
        &[],
    );
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut geometry = laser();
    geometry.range_max = 6.0;
    let mut grid = OccupancyGrid::new(0.05).unwrap();
    for k in 0..30 {
        let pose = Se2::new(15.0 + k as f64, 0.0, 0.0);
        let scan = room.scan(&pose, &geometry, 0.01, &mut rng);
        InverseSensorModel::default()
            .integrate(&mut grid, &scan, &pose)
            .unwrap();
    }
    let truth = Se2::new(30.2, 0.3, 0.05);
    let scan = room.scan(&truth, &geometry, 0.02, &mut rng);
    let initial = truth.compose(&Se2::new(0.1, -0.1, 0.03));
    let result = match_scan_to_map(&grid, &scan, &initial, &MatchConfig::default()).unwrap();
    let e = truth.local(&result.pose);
    // Across the corridor and in heading the walls pin the pose ...
    assert!(e.y.abs() < 0.01 && e.z.abs() < 0.005, "error {e:?}");
    // ... along it nothing does: the variance there is the window prior's
    // order, far above the constrained ones.
    let c = result.covariance;
    assert!(c[(0, 0)] > 100.0 * c[(1, 1)], "{c}");
    assert!(c[(0, 0)].sqrt() > 0.1, "{c}");
}
