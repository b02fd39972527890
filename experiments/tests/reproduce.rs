//! `reproduce` on the shipped quick spec: every output exists, every CSV
//! has its columns and only finite numbers, every PNG decodes and shows a
//! drawing, the computed invariants hold, reruns are byte-identical, and
//! bad specs are refused with one line and no output folder.

use crate::common::{assert_drawn, scratch};
use std::path::Path;
use std::process::{Command, Output};

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/quick.toml");

fn reproduce(spec: &Path, out: &Path, threads: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reproduce"))
        .arg("--spec")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap()
}

/// The columns each CSV must have; `text` columns hold names, the rest
/// must be finite numbers.
fn expected_csvs() -> Vec<(&'static str, Vec<&'static str>, Vec<&'static str>)> {
    vec![
        (
            "fig3_voi_trace.csv",
            vec![
                "k",
                "voip_value",
                "voip_send",
                "optimal_value",
                "optimal_send",
            ],
            vec![],
        ),
        (
            "fig4_states.csv",
            vec!["k", "x1", "x2", "xhat1", "xhat2", "u1", "u2"],
            vec![],
        ),
        (
            "fig5_mse_rate.csv",
            vec![
                "policy",
                "parameter",
                "rate_mc",
                "rate_ci_low",
                "rate_ci_high",
                "mse_mc",
                "mse_ci_low",
                "mse_ci_high",
                "rate_dp",
                "mse_dp",
            ],
            vec!["policy"],
        ),
        (
            "cost_rate.csv",
            vec![
                "policy",
                "parameter",
                "rate_mc",
                "rate_ci_low",
                "rate_ci_high",
                "total_cost_mc",
                "total_cost_ci_low",
                "total_cost_ci_high",
                "rate_dp",
                "total_cost_dp",
            ],
            vec!["policy"],
        ),
        (
            "gap.csv",
            vec![
                "theta",
                "optimal_total",
                "voip_total",
                "aoi_total",
                "age_optimal_total",
                "voip_gap_percent",
                "aoi_gap_percent",
                "age_optimal_gap_percent",
            ],
            vec![],
        ),
        (
            "equal_rate.csv",
            vec![
                "target_rate",
                "policy",
                "parameter",
                "matched",
                "rate_dp",
                "rate_mc",
                "rate_mc_se",
                "mse_dp",
                "mse_mc",
                "mse_mc_se",
                "lqg_cost_dp",
                "lqg_cost_mc",
                "total_cost_own_theta_dp",
                "total_cost_common_price_dp",
            ],
            vec!["policy"],
        ),
        (
            "delay.csv",
            vec![
                "tau",
                "theta",
                "policy",
                "parameter",
                "total_cost",
                "rate",
                "mse",
                "lqg_cost",
            ],
            vec!["policy"],
        ),
    ]
}

const FIGURES: [&str; 6] = [
    "fig3_voi_trace",
    "fig4_states",
    "fig5_mse_rate",
    "cost_rate",
    "gap",
    "delay",
];

#[test]
fn quick_spec_produces_every_output() {
    let dir = scratch("reproduce", "quick");
    let out = dir.join("results");
    let run = reproduce(Path::new(QUICK), &out, "2");
    assert!(
        run.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    for f in ["COMPLETE", "REPORT.md", "summary.json", "spec.toml"] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    assert_eq!(
        std::fs::read_to_string(out.join("spec.toml")).unwrap(),
        std::fs::read_to_string(QUICK).unwrap()
    );
    for (name, columns, text) in expected_csvs() {
        let body =
            std::fs::read_to_string(out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mut lines = body.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(header, columns, "{name}");
        let mut rows = 0;
        for line in lines {
            let cells: Vec<&str> = line.split(',').collect();
            assert_eq!(cells.len(), columns.len(), "{name}: {line}");
            for (c, v) in columns.iter().zip(&cells) {
                if text.contains(c) {
                    assert!(!v.is_empty(), "{name}: empty {c}");
                } else {
                    let x: f64 = v
                        .parse()
                        .unwrap_or_else(|_| panic!("{name}: {c} = {v:?} is not a number"));
                    assert!(x.is_finite(), "{name}: {c} = {v}");
                }
            }
            rows += 1;
        }
        assert!(rows > 0, "{name} has no rows");
    }
    for stem in FIGURES {
        let svg = std::fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.contains("</svg>"), "{stem}.svg");
        assert_drawn(&out.join(format!("{stem}.png")), 800, 400);
    }
    // The invariants of the produced numbers.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let checks = summary["checks"].as_array().unwrap();
    assert_eq!(checks.len(), 4);
    for c in checks {
        assert_eq!(c["passed"], true, "{c}");
    }
    let points = summary["points"].as_array().unwrap();
    let total = |policy: &str, theta: f64| {
        points
            .iter()
            .find(|p| p["policy"] == policy && p["parameter"].as_f64() == Some(theta))
            .map(|p| p["dp"]["total_cost"].as_f64().unwrap())
            .unwrap()
    };
    for theta in [0.1, 0.3] {
        assert!(total("optimal", theta) <= total("voip", theta));
        assert!(total("optimal", theta) <= total("aoi", theta));
    }
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    for stem in FIGURES {
        assert!(
            report.contains(&format!("**{stem}")),
            "REPORT.md says nothing of {stem}"
        );
    }
    assert!(report.contains("seed 7"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reruns_are_byte_identical_for_one_and_two_threads() {
    let dir = scratch("reproduce", "rerun");
    let (a, b) = (dir.join("a"), dir.join("b"));
    assert!(reproduce(Path::new(QUICK), &a, "1").status.success());
    assert!(reproduce(Path::new(QUICK), &b, "2").status.success());
    let mut compared = 0;
    for e in std::fs::read_dir(&a).unwrap() {
        let name = e.unwrap().file_name();
        let n = name.to_string_lossy();
        if n.ends_with(".csv") || n.ends_with(".json") || n.ends_with(".md") {
            assert_eq!(
                std::fs::read(a.join(&name)).unwrap(),
                std::fs::read(b.join(&name)).unwrap(),
                "{n} differs"
            );
            compared += 1;
        }
    }
    assert!(compared >= 9, "only {compared} files compared");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_specs_are_refused_without_output() {
    let dir = scratch("reproduce", "bad");
    let good = std::fs::read_to_string(QUICK).unwrap();
    for (case, text, needle) in [
        (
            "unknown key",
            good.replace("seed = 7", "seed = 7\ncolour = \"red\""),
            "unknown field",
        ),
        (
            "no thetas",
            good.replace("thetas = [0.0, 0.1, 0.3]", "thetas = []"),
            "thetas",
        ),
        (
            "negative theta",
            good.replace("thetas = [0.0, 0.1, 0.3]", "thetas = [-0.1]"),
            "thetas",
        ),
        (
            "one trial",
            good.replace("trials = 200", "trials = 1"),
            "trials",
        ),
        (
            "bad rate",
            good.replace("equal_rates = [0.15, 0.30]", "equal_rates = [1.5]"),
            "equal_rates",
        ),
        (
            "no system",
            good.replace("preset = \"paper\"\n", ""),
            "no system",
        ),
        ("syntax", good.replace("seed = 7", "seed = = 7"), "line"),
    ] {
        let spec = dir.join("spec.toml");
        std::fs::write(&spec, text).unwrap();
        let out = dir.join("out");
        let r = reproduce(&spec, &out, "2");
        assert_eq!(
            r.status.code(),
            Some(2),
            "{case}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{case}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{case}: {err}"
        );
        assert!(!out.exists(), "{case}: output folder left behind");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_policies_of_a_spec_choose_what_is_shown() {
    let dir = scratch("reproduce", "policies");
    let text = std::fs::read_to_string(QUICK).unwrap().replace(
        "max_period = 12",
        "max_period = 12\npolicies = [\"voip\", \"periodic\"]",
    );
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, text).unwrap();
    let out = dir.join("out");
    let r = reproduce(&spec, &out, "2");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for csv in ["fig5_mse_rate.csv", "equal_rate.csv", "delay.csv"] {
        let body = std::fs::read_to_string(out.join(csv)).unwrap();
        let col = if csv == "equal_rate.csv" {
            1
        } else if csv == "delay.csv" {
            2
        } else {
            0
        };
        let names: std::collections::BTreeSet<String> = body
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(col).unwrap().to_string())
            .collect();
        let allowed = ["voip", "periodic", "periodic_best"];
        assert!(
            names.iter().all(|n| allowed.contains(&n.as_str())),
            "{csv}: {names:?}"
        );
        assert!(names.contains("voip"), "{csv}: {names:?}");
    }
    // The checks still compare the optimum with the others.
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("optimal total cost"));
    let _ = std::fs::remove_dir_all(&dir);
}
