//! `reproduce` on a `[benchmarks]` spec (the quick one): the outputs exist
//! and decode, the CSVs hold the summary's numbers, the invariants that
//! follow from optimality hold within the DP's own grid tolerance, the
//! DP's predictions agree with Monte Carlo, and a run split into two
//! shards merges into the single run.

use crate::common::{assert_drawn, ok, reproduce, scratch};
use serde_json::Value;
use std::path::{Path, PathBuf};

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/benchmarks_quick.toml");

fn run_spec(out: &Path, shard: Option<&str>) {
    let mut a: Vec<&std::ffi::OsStr> = vec![
        "--spec".as_ref(),
        QUICK.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    if let Some(s) = shard {
        a.push("--shard".as_ref());
        a.push(s.as_ref());
    }
    ok(&reproduce(&a));
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The rows of a CSV as (header → cell) maps.
fn csv(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), head.len(), "{l}");
            head.iter()
                .cloned()
                .zip(cells.iter().map(|c| c.to_string()))
                .collect()
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300)
}

/// The quick spec's single (unsharded) run, made once for the tests that
/// read it (the first to ask runs it, the others wait for it).
fn single_run() -> &'static Path {
    static SINGLE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    SINGLE.get_or_init(|| {
        let out = scratch("benchmarks", "single").join("out");
        run_spec(&out, None);
        out
    })
}

#[test]
fn benchmarks_quick_outputs_and_invariants() {
    let out = single_run();
    for file in [
        "summary.json",
        "benchmarks.csv",
        "equal_rate.csv",
        "benchmarks_gap.csv",
        "benchmarks_gap.png",
        "benchmarks_gap.svg",
        "REPORT.md",
        "spec.toml",
        "COMPLETE",
    ] {
        assert!(out.join(file).is_file(), "missing {file}");
    }
    assert_drawn(&out.join("benchmarks_gap.png"), 800, 1000);
    let s = summary(out);
    let rows = s["rows"].as_array().unwrap();
    let spec: toml::Table = toml::from_str(&std::fs::read_to_string(QUICK).unwrap()).unwrap();
    let plants = spec["benchmarks"]["plant"].as_array().unwrap();
    let max_period = spec["benchmarks"]["max_period"].as_integer().unwrap() as usize;
    // Every plant, every θ, five policies; the periodic curve once a plant.
    let thetas: usize = plants
        .iter()
        .map(|p| p["thetas"].as_array().unwrap().len())
        .sum();
    let count = |kind: &str| rows.iter().filter(|r| r["kind"] == kind).count();
    assert_eq!(count("theta"), 5 * thetas);
    assert_eq!(count("period"), plants.len() * max_period);
    // VoIP, AoI and age-optimal matched to the optimum's rate at every θ
    // (each reaches it: its rate at θ′ = 0 is above the optimum's).
    assert_eq!(count("equal_rate"), 3 * thetas);
    // The certified cells: each certified plant's θ (a grid plant with
    // certify = true, every beyond_grid plant), six policies each.
    let beyond = spec["benchmarks"]["beyond_grid"].as_array().unwrap();
    let certified_thetas: usize = plants
        .iter()
        .filter(|p| p.get("certify").and_then(|c| c.as_bool()) == Some(true))
        .chain(beyond.iter())
        .map(|p| p["thetas"].as_array().unwrap().len())
        .sum();
    assert!(certified_thetas > 0 && !beyond.is_empty());
    assert_eq!(count("certified"), 6 * certified_thetas);
    assert_eq!(
        rows.len(),
        8 * thetas + plants.len() * max_period + 6 * certified_thetas
    );

    let theta_rows: Vec<&Value> = rows.iter().filter(|r| r["kind"] == "theta").collect();
    let opt = |r: &Value| -> &Value {
        theta_rows
            .iter()
            .find(|o| {
                o["plant"] == r["plant"] && o["theta"] == r["theta"] && o["policy"] == "optimal"
            })
            .unwrap()
    };
    for r in &theta_rows {
        let o = opt(r);
        let (po, pr) = (f(&o["dp"]["total_cost"]), f(&r["dp"]["total_cost"]));
        let tol = f(&o["tolerance"]);
        assert!(tol >= 0.0 && tol.is_finite());
        // The optimum of the grid is at most any policy's valuation on it,
        // up to the grid's own error estimate.
        assert!(
            po <= pr + tol,
            "{} {} θ = {}: optimum {po} above {pr} + {tol}",
            r["plant"],
            r["policy"],
            r["theta"]
        );
        // The gap is its definition, and not below −tolerance.
        let g = f(&r["gap"]);
        assert!(close(g, (pr - po) / po), "gap {g}");
        assert!(g >= -tol / po, "{} {} gap {g}", r["plant"], r["policy"]);
        // Ψ = J + θ·rate.
        let th = f(&r["theta"]);
        let dp = &r["dp"];
        assert!(
            (f(&dp["total_cost"]) - f(&dp["lqg_cost"]) - th * f(&dp["rate"])).abs()
                <= 1e-9 * f(&dp["total_cost"]).abs()
        );
        // DP against Monte Carlo of the same policy: within 4 se.
        if let Some(m) = r["mc"].as_object() {
            for (fig, z) in [
                ("total_cost", "z_total"),
                ("rate", "z_rate"),
                ("mse", "z_mse"),
            ] {
                let mc = &m["mc"][fig];
                let diff = f(&dp[fig]) - f(&mc["mean"]);
                let se = f(&mc["se"]);
                let what = format!("{} {} θ = {} {fig}", r["plant"], r["policy"], r["theta"]);
                if se > 1e-12 * f(&mc["mean"]).abs() {
                    assert!(diff.abs() <= 4.0 * se, "{what}: DP − MC = {diff}, se {se}");
                    assert!(close(f(&m[z]), diff / se), "{what}");
                } else {
                    // A figure the rule fixes (a schedule's rate): exact.
                    assert!(diff.abs() <= 1e-9 * f(&dp[fig]).abs(), "{what}: {diff}");
                    assert_eq!(f(&m[z]), 0.0, "{what}");
                }
            }
        }
    }
    // Every plant's optimum and VoIP are checked by Monte Carlo at its
    // mc_thetas.
    for p in plants {
        let name = p["preset"].as_str().unwrap();
        for t in p["mc_thetas"].as_array().unwrap() {
            let t = t.as_float().unwrap();
            for pol in ["optimal", "voip"] {
                assert!(
                    theta_rows.iter().any(|r| r["plant"] == name
                        && f(&r["theta"]) == t
                        && r["policy"] == pol
                        && r["mc"].is_object()),
                    "{name} {pol} θ = {t} has no Monte Carlo"
                );
            }
        }
    }
    // Every equal-rate row meets the optimum's rate: VoIP by one θ′ to
    // the search's tolerance, the stepped rules by a mixture exactly, the
    // two rules on either side of the target.
    for r in rows.iter().filter(|r| r["kind"] == "equal_rate") {
        let o = opt(r);
        let (rate, target) = (f(&r["dp"]["rate"]), f(&o["dp"]["rate"]));
        let m = &r["matched"];
        assert!(
            (rate - target).abs() <= 1e-4 * target * 1.0001,
            "{} {} θ = {}: rate {rate} against {target}",
            r["plant"],
            r["policy"],
            r["theta"]
        );
        assert!(close(f(&m["residual"]), (rate - target).abs()) || f(&m["residual"]) < 1e-12);
        assert!(f(&m["theta_lo"]) <= f(&m["theta_hi"]));
        let w = f(&m["weight_lo"]);
        assert!((0.0..=1.0).contains(&w));
        if r["policy"] == "voip" {
            assert_eq!(w, 1.0, "VoIP is matched by a single θ′");
        }
        // J_opt is the least lqg cost at its rate.
        assert!(f(&r["dp"]["lqg_cost"]) >= f(&o["dp"]["lqg_cost"]) - f(&o["tolerance"]));
    }
    // At equal rate (Lagrangian duality: the θ-optimum has the least lqg
    // cost among policies of its rate) every gap ≥ −tolerance.
    let eq = s["equal_rate"].as_array().unwrap();
    assert!(!eq.is_empty());
    for e in eq {
        let g = f(&e["gap"]);
        assert!(
            g >= -f(&e["tolerance_rel"]),
            "{} {} at rate {}: {g}",
            e["plant"],
            e["policy"],
            e["rate"]
        );
        assert!(close(
            g,
            (f(&e["lqg_cost"]) - f(&e["optimal_lqg_cost"])) / f(&e["optimal_lqg_cost"])
        ));
        assert!(f(&e["gap_error"]) >= f(&e["tolerance_rel"]));
        let how = e["how"].as_str().unwrap();
        if e["policy"] == "periodic" {
            assert!(how.starts_with("mixture of periods"), "{how}");
        }
    }
    // The three priced rules at every θ of every plant; periodic where a
    // period of at most max_period has the optimum's rate.
    let np = eq.iter().filter(|e| e["policy"] == "periodic").count();
    assert_eq!(eq.len() - np, 3 * thetas);
    assert!(np <= thetas);
    // The CSVs hold the summary's numbers, row by row.
    // (certified rows are in certified.csv.)
    let c = csv(&out.join("benchmarks.csv"));
    let grid_rows: Vec<&Value> = rows.iter().filter(|r| r["kind"] != "certified").collect();
    assert_eq!(c.len(), grid_rows.len());
    for (r, c) in grid_rows.iter().zip(&c) {
        assert_eq!(c["plant"], r["plant"].as_str().unwrap());
        assert_eq!(c["policy"], r["policy"].as_str().unwrap());
        for (col, v) in [
            ("theta", &r["theta"]),
            ("dp_total_cost", &r["dp"]["total_cost"]),
            ("dp_rate", &r["dp"]["rate"]),
            ("dp_mse", &r["dp"]["mse"]),
            ("tolerance", &r["tolerance"]),
        ] {
            assert!(close(c[col].parse().unwrap(), f(v)), "{col}");
        }
        if r["kind"] == "theta" {
            assert!(close(c["gap"].parse().unwrap(), f(&r["gap"])));
        }
    }
    let c = csv(&out.join("equal_rate.csv"));
    assert_eq!(c.len(), eq.len());
    for (e, c) in eq.iter().zip(&c) {
        assert!(close(c["gap"].parse().unwrap(), f(&e["gap"])));
        assert!(close(c["rate"].parse().unwrap(), f(&e["rate"])));
    }
    // The figure's CSV: the gaps in %, one per (plant, θ, shown policy).
    let g = csv(&out.join("benchmarks_gap.csv"));
    assert_eq!(g.len(), 4 * thetas);
    for c in &g {
        let r = theta_rows
            .iter()
            .find(|r| {
                r["plant"] == c["plant"].as_str()
                    && r["policy"] == c["policy"].as_str()
                    && close(f(&r["theta"]), c["theta"].parse().unwrap())
            })
            .unwrap();
        assert!(close(c["gap_pct"].parse().unwrap(), 100.0 * f(&r["gap"])));
    }
    // The verdicts follow from the rows: max VoIP gap against the
    // threshold.
    let near = f(&s["near_optimal"]);
    for v in s["verdicts"].as_array().unwrap() {
        let max = theta_rows
            .iter()
            .filter(|r| r["plant"] == v["plant"] && r["policy"] == "voip")
            .map(|r| f(&r["gap"]))
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(close(max, f(&v["voip_max_gap"])));
        assert_eq!(v["near_optimal"].as_bool().unwrap(), max < near);
    }
    // The REPORT names the proxy, the channel and every plant, and its
    // checks are what the rows say.
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(report.contains("η'M_kη > θ") && report.contains("lossless, constant delay"));
    for p in plants {
        assert!(report.contains(&format!("## {}", p["preset"].as_str().unwrap())));
    }
    // The optimality checks pass; the Monte Carlo check (|z| ≤ 3 for
    // every figure, a flag rather than a bound: the test's bound is 4 se
    // above) fails exactly when some |z| exceeds 3.
    let checks = s["checks"].as_array().unwrap();
    for c in &checks[..2] {
        assert!(
            c["passed"].as_bool().unwrap(),
            "{}: {}",
            c["what"],
            c["detail"]
        );
    }
    let worst = theta_rows
        .iter()
        .filter_map(|r| r["mc"].as_object())
        .flat_map(|m| ["z_total", "z_rate", "z_mse"].map(|z| f(&m[z]).abs()))
        .fold(0.0, f64::max);
    assert_eq!(checks[2]["passed"].as_bool().unwrap(), worst <= 3.0);
    // Certified gaps: the bound at or below every policy of its cell
    // (within 3 se of their paired difference), at or below the grid's
    // exact optimum, and the best policy at or above it (3 se and the
    // grid's tolerance); the check that says so passed; the CSV and the
    // REPORT's section are there.
    let cert: Vec<&Value> = rows.iter().filter(|r| r["kind"] == "certified").collect();
    for r in &cert {
        let c = &r["certified"];
        let (lb, lb_se) = (f(&c["lower_bound"]), f(&c["lower_bound_se"]));
        assert!(lb > 0.0 && lb_se > 0.0 && lb_se < 1e-2 * lb, "{r}");
        let cost = f(&r["dp"]["total_cost"]);
        assert!(cost >= lb - 3.0 * (f(&c["gap_to_bound_se"]) * lb), "{r}");
        assert!(f(&c["best_cost"]) <= cost);
        if let Some(o) = theta_rows.iter().find(|o| {
            o["plant"] == r["plant"] && o["theta"] == r["theta"] && o["policy"] == "optimal"
        }) {
            let (po, tol) = (f(&o["dp"]["total_cost"]), f(&o["tolerance"]));
            assert!(
                lb <= po + 3.0 * lb_se + tol,
                "bound {lb} above the optimum {po}: {r}"
            );
            if r["policy"] == c["best"] {
                let se = f(&c["cost_se"]);
                assert!(
                    po <= cost + 3.0 * se + tol,
                    "best {cost} ± {se} below the optimum {po}"
                );
            }
        } else {
            assert_eq!(r["grid"], 0, "a certified row without a grid optimum: {r}");
        }
    }
    let check = checks
        .iter()
        .find(|c| {
            c["what"]
                .as_str()
                .unwrap()
                .starts_with("the certified interval")
        })
        .unwrap();
    assert!(check["passed"].as_bool().unwrap(), "{}", check["detail"]);
    assert!(out.join("certified.csv").is_file());
    assert_eq!(csv(&out.join("certified.csv")).len(), cert.len());
    assert!(report.contains("## Certified gaps"));
}

#[test]
fn benchmarks_shards_merge_into_the_single_run() {
    let d = scratch("benchmarks", "shards");
    let single = single_run();
    let parts: Vec<PathBuf> = (1..=2).map(|i| d.join(format!("part{i}"))).collect();
    for (i, p) in parts.iter().enumerate() {
        run_spec(p, Some(&format!("{}/2", i + 1)));
        assert!(p.join("shard.json").is_file());
    }
    let merged = d.join("merged");
    let a: Vec<&std::ffi::OsStr> = vec![
        "--out".as_ref(),
        merged.as_os_str(),
        "--merge".as_ref(),
        parts[1].as_os_str(),
        parts[0].as_os_str(),
    ];
    ok(&reproduce(&a));
    // The same numbers: summary, CSVs and REPORT byte for byte.
    for f in [
        "summary.json",
        "benchmarks.csv",
        "equal_rate.csv",
        "benchmarks_gap.csv",
        "REPORT.md",
    ] {
        assert_eq!(
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
            "{f} differs"
        );
    }
}
