mod common;

use common::{Room, laser};
use diptych_core::{LaserGeometry, LaserScan};
use diptych_geometry::Se2;
use diptych_laser::distance::squared_distance_1d;
use diptych_laser::{
    CellBox, CellWindow, DistanceMap, EndPointModel, InverseSensorModel, LaserError,
    LikelihoodField, OccupancyGrid,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

proptest! {
    #[test]
    fn distance_transform_equals_brute_force(
        width in 1usize..24, height in 1usize..24, seed in 0u64..1000, density in 0.0..0.3f64,
        cap in 0.05..2.0f64,
    ) {
        use rand::RngExt;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let bounds = CellBox { i0: -7, j0: 3, width, height };
        let res = 0.1;
        let mut window = CellWindow::filled(bounds, res, 0.0f32);
        for l in &mut window.data {
            if rng.random::<f64>() < density {
                *l = 1.0;
            } else if rng.random::<f64>() < 0.5 {
                *l = -1.0;
            }
        }
        let map = DistanceMap::from_window(&window, 0.0, cap);
        let occupied: Vec<(i32, i32)> = (0..bounds.len())
            .filter(|&k| window.data[k] > 0.0)
            .map(|k| (bounds.i0 + (k % width) as i32, bounds.j0 + (k / width) as i32))
            .collect();
        for k in 0..bounds.len() {
            let (i, j) = (bounds.i0 + (k % width) as i32, bounds.j0 + (k / width) as i32);
            let brute = occupied
                .iter()
                .map(|&(a, b)| res * (((a - i).pow(2) + (b - j).pow(2)) as f64).sqrt())
                .fold(cap, f64::min);
            prop_assert!((map.at_cell(i, j) - brute).abs() < 1e-5, "cell ({}, {}): {} vs {}", i, j, map.at_cell(i, j), brute);
        }
        prop_assert_eq!(map.at_cell(bounds.i0 - 1, bounds.j0), cap);
    }

    #[test]
    fn one_dimensional_transform_equals_brute_force(
        f in proptest::collection::vec(prop_oneof![0.0..50.0f64, Just(1e20)], 1..40),
    ) {
        let mut out = vec![0.0; f.len()];
        squared_distance_1d(&f, &mut out, &mut Vec::new(), &mut Vec::new());
        for (q, o) in out.iter().enumerate() {
            let brute = f
                .iter()
                .enumerate()
                .filter(|(_, fp)| **fp < 1e20)
                .map(|(p, fp)| (q as f64 - p as f64).powi(2) + fp)
                .fold(1e20, f64::min);
            prop_assert!((o - brute).abs() < 1e-9, "{} vs {}", o, brute);
        }
    }
}

fn one_beam(range: f64) -> LaserScan {
    LaserScan {
        time: 0.0,
        geometry: LaserGeometry {
            angle_min: 0.0,
            angle_increment: 0.1,
            range_min: 0.1,
            range_max: 10.0,
            mount: Se2::new(0.0, 0.0, 0.0),
        },
        ranges: vec![range, f64::NAN],
    }
}

#[test]
fn likelihood_field_of_one_beam_matches_table_6_3() {
    let mut grid = OccupancyGrid::new(0.1).unwrap();
    grid.set_log_odds((20, 0), 3.0);
    let model = LikelihoodField::default();
    let pose = Se2::new(0.05, 0.05, 0.0);
    // End point at x = 1.75 (cell 17), three cells from the obstacle.
    let ll = model
        .log_likelihood_on_grid(&grid, &one_beam(1.7), &pose)
        .unwrap();
    let s = model.sigma_hit;
    let d: f64 = 0.3;
    let expected = (model.z_hit * (-0.5 * (d / s).powi(2)).exp()
        / (s * (2.0 * std::f64::consts::PI).sqrt())
        + model.z_rand / 10.0)
        .ln();
    assert!((ll - expected).abs() < 1e-6, "{ll} vs {expected}");
    // On the obstacle.
    let ll = model
        .log_likelihood_on_grid(&grid, &one_beam(2.0), &pose)
        .unwrap();
    let expected =
        (model.z_hit / (s * (2.0 * std::f64::consts::PI).sqrt()) + model.z_rand / 10.0).ln();
    assert!((ll - expected).abs() < 1e-6);
    // Bad input.
    let bad = LikelihoodField {
        sigma_hit: 0.0,
        ..model
    };
    assert!(matches!(
        bad.log_likelihood_on_grid(&grid, &one_beam(2.0), &pose),
        Err(LaserError::InvalidConfig(_))
    ));
    assert!(matches!(
        model.log_likelihood_on_grid(&grid, &one_beam(-1.0), &pose),
        Err(LaserError::InvalidScan(_))
    ));
}

#[test]
fn end_point_model_of_one_beam() {
    let mut grid = OccupancyGrid::new(0.1).unwrap();
    grid.set_log_odds((20, 0), 2.0);
    let model = EndPointModel::default();
    let pose = Se2::new(0.05, 0.05, 0.0);
    let ll = model.log_likelihood(&grid, &one_beam(2.0), &pose).unwrap();
    let p = 1.0 - 1.0 / (1.0 + 2.0f64.exp());
    assert!((ll - (model.z_hit * p + model.z_rand).ln()).abs() < 1e-6);
    let unknown = model.log_likelihood(&grid, &one_beam(3.0), &pose).unwrap();
    assert!((unknown - (model.z_hit * 0.5 + model.z_rand).ln()).abs() < 1e-9);
}

#[test]
fn both_models_peak_at_the_true_pose() {
    let room = Room::office();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut grid = OccupancyGrid::new(0.05).unwrap();
    let truth = Se2::new(0.3, -0.5, 0.4);
    for pose in [truth, Se2::new(-2.0, 1.0, 2.0), Se2::new(3.0, -2.0, -1.0)] {
        for _ in 0..3 {
            let scan = room.scan(&pose, &laser(), 0.01, &mut rng);
            InverseSensorModel::default()
                .integrate(&mut grid, &scan, &pose)
                .unwrap();
        }
    }
    let scan = room.scan(&truth, &laser(), 0.02, &mut rng);
    let field = LikelihoodField {
        beam_stride: 2,
        ..LikelihoodField::default()
    };
    let end_point = EndPointModel::default();
    let at_truth = field.log_likelihood_on_grid(&grid, &scan, &truth).unwrap();
    let e_truth = end_point.log_likelihood(&grid, &scan, &truth).unwrap();
    for offset in [
        Se2::new(0.15, 0.0, 0.0),
        Se2::new(0.0, -0.15, 0.0),
        Se2::new(0.0, 0.0, 0.05),
    ] {
        let off = diptych_geometry::LieGroup::compose(&truth, &offset);
        assert!(field.log_likelihood_on_grid(&grid, &scan, &off).unwrap() < at_truth - 10.0);
        assert!(end_point.log_likelihood(&grid, &scan, &off).unwrap() < e_truth - 10.0);
    }
}
