//! The seeded simulator: determinism, truth consistency, sensor limits,
//! clutter rate, closed routes.

use diptych_core::{SensorKind, Stream};
use diptych_datasets::simulator::{ControlKind, SIM_WORLDS, SimConfig, SimWorld, simulate};
use diptych_geometry::{LieGroup, Se2};
use diptych_models::{Control, MeasurementModel, RangeBearing2, VelocityControl};

fn run(config: &SimConfig) -> Stream {
    simulate(config).expect("valid configuration")
}

fn noise_free(world: &str) -> SimConfig {
    SimConfig {
        world: SimWorld::from_name(world).expect("preset"),
        noise_scale: 0.0,
        measurement_noise_scale: 0.0,
        detection_probability: 1.0,
        clutter_rate: 0.0,
        ..SimConfig::default()
    }
}

fn truth_poses(s: &Stream) -> Vec<Se2> {
    s.truth
        .as_ref()
        .expect("truth")
        .poses
        .iter()
        .map(|p| p.expect("known"))
        .collect()
}

#[test]
fn same_seed_same_stream_other_seed_differs() {
    let config = SimConfig::default();
    assert_eq!(run(&config), run(&config));
    let other = run(&SimConfig {
        seed: 7,
        ..config.clone()
    });
    assert_ne!(run(&config).steps, other.steps);
    assert_ne!(
        run(&config).truth.expect("truth").landmarks,
        other.truth.expect("truth").landmarks
    );
}

#[test]
fn every_preset_is_valid_and_closes_without_noise() {
    for (name, _) in SIM_WORLDS {
        let s = run(&noise_free(name));
        s.validate().expect("valid stream");
        let poses = truth_poses(&s);
        let (start, end) = (poses[0], *poses.last().expect("a pose"));
        let gap = start.local(&end).norm();
        assert!(gap < 1e-6, "{name}: ends {gap} from its start");
        assert!(s.steps.len() > 100, "{name}: {} steps", s.steps.len());
    }
}

#[test]
fn noise_free_controls_and_observations_are_exact() {
    for kind in [ControlKind::Velocity, ControlKind::Odometry] {
        let s = run(&SimConfig {
            control: kind,
            ..noise_free("manhattan")
        });
        let truth = s.truth.as_ref().expect("truth");
        for (dr, t) in s.dead_reckoning().iter().zip(truth_poses(&s)) {
            assert!(
                dr.local(&t).norm() < 1e-9,
                "{kind:?}: dead reckoning leaves the truth"
            );
        }
        let model = RangeBearing2::new(
            s.landmark_sensor()
                .expect("landmark sensor")
                .noise()
                .expect("noise"),
        );
        for (k, st) in s.steps.iter().enumerate() {
            let pose = truth.poses[k + 1].expect("pose");
            let visible = truth
                .landmarks
                .values()
                .filter(|l| {
                    s.landmark_sensor()
                        .expect("landmark sensor")
                        .sees(&pose.inverse_act(l))
                })
                .count();
            assert_eq!(
                st.observations.len(),
                visible,
                "step {k}: every landmark in view is seen"
            );
            for o in &st.observations {
                let l = truth.landmarks[&o.landmark.expect("no clutter")];
                let predicted = model.predict(&pose, &l);
                assert!((model.residual(&o.z, &predicted)).norm() < 1e-12);
            }
        }
    }
}

#[test]
fn detections_respect_range_and_field_of_view() {
    let s = run(&SimConfig {
        clutter_rate: 1.0,
        ..SimConfig::default()
    });
    let truth = s.truth.as_ref().expect("truth");
    let mut seen = 0;
    for (k, st) in s.steps.iter().enumerate() {
        let pose = truth.poses[k + 1].expect("pose");
        assert_eq!(
            truth.associations[k],
            st.observations
                .iter()
                .map(|o| o.landmark)
                .collect::<Vec<_>>()
        );
        for o in &st.observations {
            if let Some(id) = o.landmark {
                let d = pose.inverse_act(&truth.landmarks[&id]);
                assert!(
                    d.norm() <= s.landmark_sensor().expect("landmark sensor").max_range
                        && d.norm() >= s.landmark_sensor().expect("landmark sensor").min_range
                );
                assert!(
                    d.y.atan2(d.x).abs() <= s.landmark_sensor().expect("landmark sensor").half_fov
                );
                seen += 1;
            } else {
                assert!(
                    o.z.x >= s.landmark_sensor().expect("landmark sensor").min_range
                        && o.z.x <= s.landmark_sensor().expect("landmark sensor").max_range
                );
                assert!(o.z.y.abs() <= s.landmark_sensor().expect("landmark sensor").half_fov);
            }
        }
        let bearings: Vec<f64> = st.observations.iter().map(|o| o.z.y).collect();
        assert!(
            bearings.windows(2).all(|w| w[0] <= w[1]),
            "sorted by bearing"
        );
    }
    assert!(seen > 1000, "{seen} detections");
}

#[test]
fn clutter_and_missed_detections_follow_their_rates() {
    let rate = 2.0;
    let s = run(&SimConfig {
        clutter_rate: rate,
        detection_probability: 0.5,
        ..SimConfig::default()
    });
    let full = run(&SimConfig {
        clutter_rate: rate,
        detection_probability: 1.0,
        ..SimConfig::default()
    });
    let clutter: usize = s
        .steps
        .iter()
        .flat_map(|st| &st.observations)
        .filter(|o| o.landmark.is_none())
        .count();
    let mean = clutter as f64 / s.steps.len() as f64;
    // Poisson: the standard error of the mean over n steps is sqrt(rate / n).
    let tolerance = 4.0 * (rate / s.steps.len() as f64).sqrt();
    assert!((mean - rate).abs() < tolerance, "clutter mean {mean}");
    let detected = |s: &Stream| {
        s.steps
            .iter()
            .flat_map(|st| &st.observations)
            .filter(|o| o.landmark.is_some())
            .count()
    };
    let ratio = detected(&s) as f64 / detected(&full) as f64;
    assert!((ratio - 0.5).abs() < 0.05, "detection ratio {ratio}");
}

#[test]
fn noisy_loop_returns_near_its_start_and_controls_are_noisy() {
    let s = run(&SimConfig {
        world: SimWorld::from_name("loop").expect("preset"),
        ..SimConfig::default()
    });
    let poses = truth_poses(&s);
    let gap = (poses[0].translation - poses.last().expect("pose").translation).norm();
    assert!(gap < 2.0, "true loop ends {gap} m from the start");
    let dr_end = *s.dead_reckoning().last().expect("pose");
    let dr_error = (dr_end.translation - poses.last().expect("pose").translation).norm();
    assert!(dr_error > 1e-3, "controls must carry noise");
    let noise_free = run(&SimConfig {
        noise_scale: 0.0,
        ..SimConfig::default()
    });
    assert_eq!(
        noise_free.truth.expect("truth").landmarks,
        s.truth.expect("truth").landmarks
    );
}

#[test]
fn noise_scale_scales_the_applied_noise() {
    let spread = |scale: f64| {
        let s = run(&SimConfig {
            noise_scale: scale,
            ..noise_free("loop")
        });
        let exact = run(&noise_free("loop"));
        let mut sum = 0.0;
        let mut n = 0.0;
        for (a, b) in s.steps.iter().zip(&exact.steps) {
            for (u, w) in a.controls.iter().zip(&b.controls) {
                if let (
                    Control::Velocity(VelocityControl { v, .. }),
                    Control::Velocity(VelocityControl { v: v0, .. }),
                ) = (u, w)
                {
                    sum += (v - v0).powi(2);
                    n += 1.0;
                }
            }
        }
        (sum / n).sqrt()
    };
    let ratio = spread(2.0) / spread(1.0);
    assert!((ratio - 2.0).abs() < 1e-9, "ratio {ratio}");
}

#[test]
fn position_sensor_and_bad_configurations() {
    let mut config = noise_free("figure8");
    config.sensor.kind = SensorKind::Position2;
    let s = run(&config);
    let truth = s.truth.as_ref().expect("truth");
    for (k, st) in s.steps.iter().enumerate() {
        let pose = truth.poses[k + 1].expect("pose");
        for o in &st.observations {
            let d = pose.inverse_act(&truth.landmarks[&o.landmark.expect("known")]);
            assert!((o.z - d).norm() < 1e-12);
        }
    }
    assert!(
        simulate(&SimConfig {
            detection_probability: 1.5,
            ..SimConfig::default()
        })
        .is_err()
    );
    assert!(
        simulate(&SimConfig {
            dt: 0.0,
            ..SimConfig::default()
        })
        .is_err()
    );
    assert!(
        simulate(&SimConfig {
            clutter_rate: f64::NAN,
            ..SimConfig::default()
        })
        .is_err()
    );
    assert!(SimWorld::from_name("nowhere").is_none());
}
