//! The laser simulator against hand-computed rays and its own route.

use diptych_datasets::laser_simulator::{
    LaserSimConfig, LaserWorld, Wall, route_poses, simulate_laser, simulate_scan,
};
use diptych_datasets::source::{SourceOptions, open};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::Control;
use nalgebra::Vector2;
use std::f64::consts::{FRAC_PI_2, PI};

#[test]
fn rays_meet_the_walls_they_should() {
    let wall = Wall::new(0.0, -1.0, 0.0, 1.0);
    let origin = Vector2::new(-2.0, 0.0);
    assert!((wall.ray_distance(&origin, 0.0).expect("hit") - 2.0).abs() < 1e-12);
    assert_eq!(wall.ray_distance(&origin, PI), None, "behind the ray");
    assert_eq!(wall.ray_distance(&origin, FRAC_PI_2), None, "parallel");
    // 45 deg up crosses x = 0 at y = 2, beyond the wall (it ends at y = 1).
    assert_eq!(wall.ray_distance(&origin, PI / 4.0), None);
    let to_end = (1.0f64).atan2(2.0);
    let r = wall.ray_distance(&origin, to_end).expect("the end point");
    assert!((r - 5f64.sqrt()).abs() < 1e-12);

    // The room, from the first waypoint (1.5, 1.5) facing +x: forward the
    // far wall at x = 8, left the top wall at y = 6, right the floor y = 0;
    // from (4, 1.5) facing +y the box's lower side at y = 2.5.
    let room = LaserWorld::room();
    let config = LaserSimConfig::default();
    let scan = simulate_scan(&room, &config, &Se2::new(1.5, 1.5, 0.0), 0.0, None);
    assert_eq!(scan.ranges.len(), 181);
    assert!((scan.geometry.angle(90)).abs() < 1e-12);
    assert!((scan.ranges[90] - 6.5).abs() < 1e-12);
    assert!((scan.ranges[180] - 4.5).abs() < 1e-12);
    assert!((scan.ranges[0] - 1.5).abs() < 1e-12);
    let scan = simulate_scan(&room, &config, &Se2::new(4.0, 1.5, FRAC_PI_2), 0.0, None);
    assert!((scan.ranges[90] - 1.0).abs() < 1e-12);
    // The mount moves the sensor: 0.5 m forward is 0.5 m nearer the box.
    let mounted = LaserSimConfig {
        mount: Se2::new(0.5, 0.0, 0.0),
        ..LaserSimConfig::default()
    };
    let scan = simulate_scan(&room, &mounted, &Se2::new(4.0, 1.5, FRAC_PI_2), 0.0, None);
    assert!((scan.ranges[90] - 0.5).abs() < 1e-12);
    // Nothing within range_max: the reading is range_max, no return.
    let short = LaserSimConfig {
        range_max: 2.0,
        ..LaserSimConfig::default()
    };
    let scan = simulate_scan(&room, &short, &Se2::new(1.5, 1.5, 0.0), 0.0, None);
    assert_eq!(scan.ranges[90], 2.0);
    assert!(!scan.geometry.is_return(scan.ranges[90]));
    assert!(scan.geometry.is_return(scan.ranges[0]));
}

fn distance_to_route(route: &[Vector2<f64>], p: &Vector2<f64>) -> f64 {
    route
        .windows(2)
        .map(|w| {
            let e = w[1] - w[0];
            let s = ((p - w[0]).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            (w[0] + e * s - p).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn true_poses_follow_the_route() {
    for world in [LaserWorld::corridor_loop(), LaserWorld::room()] {
        let config = LaserSimConfig::default();
        let poses = route_poses(&world, &config).expect("poses");
        let length: f64 = world.route.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        assert!(poses.len() as f64 > length / config.speed * config.scan_rate);
        assert!((poses[0].translation - world.route[0]).norm() < 1e-12);
        let end = poses.last().expect("poses").translation;
        let step = config.speed / config.scan_rate;
        assert!((end - world.route[world.route.len() - 1]).norm() <= step + 1e-9);
        for (k, p) in poses.iter().enumerate() {
            assert!(
                distance_to_route(&world.route, &p.translation) < 1e-9,
                "pose {k}"
            );
        }
        // Consecutive poses move at most one scan period's drive or turn.
        for w in poses.windows(2) {
            let d = w[0].between(&w[1]);
            assert!(d.translation.norm() <= step + 1e-9);
            assert!(d.theta().abs() <= config.turn_rate / config.scan_rate + 1e-9);
        }
    }
    let corridor = LaserWorld::corridor_loop();
    let length: f64 = corridor
        .route
        .windows(2)
        .map(|w| (w[1] - w[0]).norm())
        .sum();
    assert!(
        (length - 64.0).abs() < 1e-9,
        "58 m round and 6 m on: {length}"
    );
}

#[test]
fn the_stream_validates_and_exact_odometry_composes_to_the_truth() {
    let world = LaserWorld::room();
    let exact = LaserSimConfig {
        noise_scale: 0.0,
        ..LaserSimConfig::default()
    };
    let stream = simulate_laser(&world, &exact).expect("simulates");
    stream.validate().expect("valid");
    let truth = stream.truth.as_ref().expect("truth");
    assert_eq!(truth.poses.len(), stream.steps.len() + 1);
    let mut pose = stream.initial_pose;
    for (k, step) in stream.steps.iter().enumerate() {
        let Control::Increment(u) = &step.controls[0] else {
            panic!("increment control")
        };
        pose = pose.compose(&u.delta);
        let true_pose = truth.poses[k + 1].expect("true pose");
        assert!(pose.approx_eq(&true_pose, 1e-9), "step {}", k + 1);
        let scan = step.scan.as_ref().expect("scan");
        assert_eq!(scan.time, step.time);
        // The scan is the exact one from the true pose, up to range noise.
        let exact_scan = simulate_scan(&world, &exact, &true_pose, step.time, None);
        let worst = scan
            .ranges
            .iter()
            .zip(&exact_scan.ranges)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 6.0 * exact.range_sigma, "step {}: {worst}", k + 1);
    }
    // With noise the odometry drifts from the truth.
    let noisy = simulate_laser(&world, &LaserSimConfig::default()).expect("simulates");
    let mut pose = noisy.initial_pose;
    for step in &noisy.steps {
        let Control::Increment(u) = &step.controls[0] else {
            panic!("increment control")
        };
        pose = pose.compose(&u.delta);
    }
    let end = noisy
        .truth
        .as_ref()
        .expect("truth")
        .poses
        .last()
        .copied()
        .flatten()
        .expect("end");
    assert!((pose.translation - end.translation).norm() > 0.01);
}

#[test]
fn same_seed_same_stream() {
    let world = LaserWorld::room();
    let config = LaserSimConfig::default();
    let a = simulate_laser(&world, &config).expect("simulates");
    let b = simulate_laser(&world, &config).expect("simulates");
    assert_eq!(a, b);
    let other = LaserSimConfig {
        seed: 2,
        ..LaserSimConfig::default()
    };
    let c = simulate_laser(&world, &other).expect("simulates");
    assert_ne!(a.steps[5], c.steps[5]);
}

#[test]
fn named_worlds_open_as_sim_names_and_bad_configurations_are_errors() {
    let loaded = open("sim:corridor-loop", &SourceOptions::default()).expect("opens");
    let stream = loaded.into_stream().expect("a stream");
    assert_eq!(stream.name, "sim:corridor-loop");
    assert!(stream.sensor.is_none());
    stream.validate().expect("valid");
    let e = open("sim:nowhere", &SourceOptions::default()).expect_err("unknown");
    assert!(e.to_string().contains("corridor-loop"), "{e}");
    let world = LaserWorld::room();
    for bad in [
        LaserSimConfig {
            beams: 1,
            ..LaserSimConfig::default()
        },
        LaserSimConfig {
            speed: 0.0,
            ..LaserSimConfig::default()
        },
        LaserSimConfig {
            range_max: 0.01,
            ..LaserSimConfig::default()
        },
        LaserSimConfig {
            alphas: [-1.0, 0.0, 0.0, 0.0],
            ..LaserSimConfig::default()
        },
    ] {
        assert!(simulate_laser(&world, &bad).is_err(), "{bad:?}");
    }
}

#[test]
fn truth_relations_are_exact_and_include_the_loop_closures() {
    use diptych_datasets::laser_simulator::truth_relations;
    let config = LaserSimConfig::default();
    let stream = simulate_laser(&LaserWorld::corridor_loop(), &config).expect("simulates");
    let relations = truth_relations(&stream, 60.0, 1.0);
    let steps = stream.steps.len();
    assert!(
        relations.len() > steps - 1,
        "consecutive pairs and revisits"
    );
    let truth = stream.truth.as_ref().expect("truth");
    let time_of = |t: f64| {
        stream
            .steps
            .iter()
            .position(|s| s.time == t)
            .expect("a step time")
    };
    for r in &relations {
        let (i, j) = (time_of(r.t1), time_of(r.t2));
        let (a, b) = (
            truth.poses[i + 1].expect("pose"),
            truth.poses[j + 1].expect("pose"),
        );
        assert!(a.between(&b).approx_eq(&r.delta, 1e-12));
    }
    // The revisits: the 6 m driven past the start, about 1 m either side
    // of each of its points, at least 60 s later.
    let revisits: Vec<_> = relations.iter().filter(|r| r.t2 - r.t1 >= 60.0).collect();
    assert!(!revisits.is_empty());
    for r in &revisits {
        let p = truth.poses[time_of(r.t2) + 1].expect("pose").translation;
        assert!(
            (9.0..=17.0).contains(&p.x) && (p.y - 0.75).abs() < 1e-9,
            "{p:?}"
        );
    }
}
