//! End-to-end tests of `diptych incremental --factorization`.

use serde_json::Value;
use std::process::{Command, Output};

fn diptych(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diptych"))
        .args(args)
        .output()
        .expect("the diptych binary runs")
}

fn json(args: &[&str]) -> Value {
    let out = diptych(args);
    assert!(
        out.status.success(),
        "diptych {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

#[test]
fn both_factorisations_replay_pose2example_to_the_same_cost() {
    let run = |extra: &[&str]| {
        let mut args = vec!["incremental", "pose2example", "--json", "--quiet"];
        args.extend_from_slice(extra);
        json(&args)
    };
    let default = run(&[]);
    let cholesky = run(&["--factorization", "cholesky"]);
    let qr = run(&["--factorization", "qr"]);
    assert_eq!(default["factorization"], "cholesky");
    assert_eq!(cholesky["factorization"], "cholesky");
    assert_eq!(qr["factorization"], "qr");
    let cost = |v: &Value| v["final_cost"].as_f64().expect("final_cost");
    assert_eq!(cost(&default), cost(&cholesky));
    assert!(
        (cost(&qr) - cost(&cholesky)).abs() <= 1e-9 * cost(&cholesky),
        "{} vs {}",
        cost(&qr),
        cost(&cholesky)
    );
}

#[test]
fn an_unknown_factorisation_is_refused() {
    let out = diptych(&["incremental", "pose2example", "--factorization", "lu"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cholesky"),
        "the error lists the choices"
    );
}
