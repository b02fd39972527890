//! Nothing runaway: every loop whose length comes from input is sized
//! before it runs, against what the process can allocate (the machine's
//! available memory, its own `ulimit -v`, its cgroup), and refused with
//! the figures; θ is a price (≥ 0, each once); no valued rate is negative.
//! Every case here was an abort, a run until the kernel's OOM killer or a
//! negative figure before (issue 43).

use crate::common::scratch;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn exe(name: &str) -> &'static str {
    match name {
        "dp_solve" => env!("CARGO_BIN_EXE_dp_solve"),
        "simulate" => env!("CARGO_BIN_EXE_simulate"),
        "certify" => env!("CARGO_BIN_EXE_certify"),
        other => panic!("{other}"),
    }
}

fn bad_input(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/bad_inputs")
        .join(name)
}

/// `bin ARGS` under an address-space limit of `kib` KiB (`ulimit -v`), by
/// a shell.
fn limited(kib: u64, bin: &str, args: &[&str]) -> Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    let script = format!(
        "ulimit -v {kib} && exec '{}' {}",
        exe(bin),
        quoted.join(" ")
    );
    Command::new("sh").arg("-c").arg(&script).output().unwrap()
}

/// Refused: `status`, one line on stderr containing every one of `what`,
/// no abort, no panic.
fn assert_refused(o: &Output, status: i32, what: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(status), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "stderr: {err}");
    assert!(err.starts_with("error: "), "{err}");
    for w in what {
        assert!(err.contains(w), "{w:?} not in {err}");
    }
    assert!(
        !err.contains("panicked") && !err.contains("memory allocation of"),
        "{err}"
    );
}

#[test]
fn a_horizon_beyond_memory_is_refused_before_the_recursion_by_every_binary() {
    let dir = scratch("runaway", "horizon");
    let cfg = bad_input("huge_horizon.toml");
    let cfg = cfg.to_str().unwrap();
    let out = dir.join("out");
    let out = out.to_str().unwrap();
    for (bin, args) in [
        ("dp_solve", vec!["--config", cfg, "--quiet", "--out", out]),
        (
            "simulate",
            vec!["--config", cfg, "--policy", "voip", "--theta", "1"],
        ),
        ("certify", vec!["--config", cfg, "--quiet", "--out", out]),
    ] {
        let started = std::time::Instant::now();
        let o = Command::new(exe(bin)).args(&args).output().unwrap();
        assert_refused(
            &o,
            2,
            &["horizon = 100000000", "GiB", "shorten the horizon"],
        );
        // Refused from the estimate, before any of the 10⁸ steps ran.
        assert!(
            started.elapsed().as_secs_f64() < 5.0,
            "{bin}: {:?}",
            started.elapsed()
        );
        assert!(
            o.stdout.is_empty(),
            "{bin}: {}",
            String::from_utf8_lossy(&o.stdout)
        );
    }
    assert!(!dir.join("out").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_process_s_own_address_space_limit_is_part_of_the_memory_check() {
    // 3·10⁶ steps need about 3.5 GiB: within the machine's memory, beyond
    // a 1.5 GB ulimit -v, which the check names.
    let cfg = bad_input("long_horizon.toml");
    let o = limited(
        1_500_000,
        "simulate",
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--policy",
            "always",
            "--trials",
            "10",
        ],
    );
    assert_refused(&o, 2, &["horizon = 3000000", "ulimit -v"]);
    // The tables of a fine grid under the same limit: a refusal with the
    // figures or the allocator's refusal as one line, never an abort.
    let dir = scratch("runaway", "grid");
    let out = dir.join("out");
    let o = limited(
        1_500_000,
        "dp_solve",
        &[
            "--grid",
            "1001",
            "--theta",
            "0.1",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(matches!(o.status.code(), Some(1 | 2)), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(!err.contains("memory allocation of"), "{err}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_billion_stages_is_refused_with_the_figures() {
    let dir = scratch("runaway", "stages");
    let cfg = bad_input("huge_stages.toml");
    let cfg = cfg.to_str().unwrap();
    let out = dir.join("out");
    let o = Command::new(exe("certify"))
        .args(["--config", cfg, "--theta", "1", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_refused(&o, 2, &["K = 1000000000 stages", "GiB", "fewer stages"]);
    assert!(o.stdout.is_empty());
    let o = Command::new(exe("dp_solve"))
        .args(["--config", cfg, "--theta", "1", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(matches!(o.status.code(), Some(1 | 2)), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("the value tables need"), "{err}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn a_huge_max_period_searches_no_period_beyond_the_horizon_and_finds_the_same_one() {
    // The double integrator has fewer than 1000 stages K: a period p ≥ K
    // sends at stage 0 only, so the search over 1..=10⁹ is the search over
    // 1..=1000. Under a 2 GB ulimit -v (the 10⁹ rules alone took 4 GB
    // before).
    let dir = scratch("runaway", "period");
    let (huge, horizon) = (dir.join("huge"), dir.join("horizon"));
    for (out, p) in [(&huge, "1000000000"), (&horizon, "1000")] {
        let o = limited(
            2_000_000,
            "dp_solve",
            &[
                "--preset",
                "double_integrator",
                "--theta",
                "30",
                "--tables",
                "none",
                "--quiet",
                "--max-period",
                p,
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (a, b) = (
        &summary(&huge)["results"][0],
        &summary(&horizon)["results"][0],
    );
    for key in [
        "periodic_best_period",
        "periodic_best_cost",
        "periodic_best_rate",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
    // At θ = 30 the best period is long (the search matters).
    assert!(a["periodic_best_period"].as_u64().unwrap() > 20, "{a}");
    let o = limited(
        2_000_000,
        "certify",
        &[
            "--theta",
            "1",
            "--trials",
            "200",
            "--samples",
            "200",
            "--quiet",
            "--max-period",
            "1000000000",
            "--out",
            dir.join("c").to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn no_valued_send_rate_is_negative_and_the_warning_says_why() {
    // The double integrator at θ = 30: VoIP almost never sends (a Monte
    // Carlo of 2·10⁴ trials puts its rate at 1.1e-5 ± 2.4e-6), and the
    // graded grid valued it at −8.1e-5 before.
    let dir = scratch("runaway", "rate");
    let out = dir.join("out");
    let o = Command::new(exe("dp_solve"))
        .args([
            "--preset",
            "double_integrator",
            "--theta",
            "30",
            "--tables",
            "none",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let row = &summary(&out)["results"][0];
    let keys: Vec<&String> = row
        .as_object()
        .unwrap()
        .keys()
        .filter(|k| k.ends_with("_rate"))
        .collect();
    assert!(keys.len() >= 5, "{keys:?}");
    for k in keys {
        assert!(row[k].as_f64().unwrap() >= 0.0, "{k} = {}", row[k]);
    }
    assert!(
        err.contains("the grid valued the send rate of voip at -") && err.contains("reported as 0"),
        "{err}"
    );
    // In the user's terms: no percentage of a rate that is about zero.
    assert!(!err.contains("% of its send rate"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn certify_times_its_trials_by_a_pilot_and_refuses_beyond_max_hours() {
    // 10⁷ trials of the paper preset take about half an hour on two
    // cores; the limit here is 0.36 s. The refusal comes after the fit,
    // from a pilot of 2000 of the run's own trials, with the estimate.
    let dir = scratch("runaway", "certify_hours");
    let out = dir.join("out");
    let o = Command::new(exe("certify"))
        .args([
            "--theta",
            "1",
            "--trials",
            "10000000",
            "--max-hours",
            "0.0001",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_refused(
        &o,
        2,
        &[
            "trials = 10000000",
            "would take about",
            "a pilot of 2000 trials",
        ],
    );
    assert!(!out.exists());
    // 10⁹ trials' results alone would not fit: refused before the fit.
    let started = std::time::Instant::now();
    let o = Command::new(exe("certify"))
        .args([
            "--theta",
            "1",
            "--trials",
            "1000000000000",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_refused(&o, 2, &["1000000000000 trials", "GiB"]);
    assert!(started.elapsed().as_secs_f64() < 5.0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ctrl_c_stops_a_long_horizons_reduction_within_a_second() {
    // 3·10⁶ steps of LQG recursion and reduction take many seconds; the
    // signal comes while they run, before any output exists.
    let cfg = bad_input("long_horizon.toml");
    let dir = scratch("runaway", "sigint");
    for bin in ["dp_solve", "simulate"] {
        let mut cmd = Command::new(exe(bin));
        cmd.arg("--config").arg(&cfg);
        if bin == "dp_solve" {
            cmd.args(["--quiet", "--out"]).arg(dir.join("out"));
        } else {
            cmd.args(["--policy", "always", "--trials", "10"]);
        }
        let mut child = cmd.stderr(std::process::Stdio::piped()).spawn().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(700));
        assert!(
            child.try_wait().unwrap().is_none(),
            "{bin} ended before the signal"
        );
        let sent = std::time::Instant::now();
        let ok = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
        let status = child.wait().unwrap();
        let took = sent.elapsed();
        assert!(
            took < std::time::Duration::from_secs(1),
            "{bin}: stopped after {took:?}"
        );
        assert_eq!(status.code(), Some(130), "{bin}");
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert!(err.starts_with("error: interrupted"), "{bin}: {err}");
    }
    assert!(!dir.join("out").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cost_below_the_least_possible_is_said_to_be_unresolved() {
    // The double integrator at θ = 30 on a graded grid of 33 nodes: VoIP's
    // valuation comes out negative (a Monte Carlo of 2·10⁴ trials puts it
    // at 0.846 ± 0.008), below the policy-independent part every policy
    // pays; it used to be printed without a word.
    let dir = scratch("runaway", "cost");
    let out = dir.join("out");
    let o = Command::new(exe("dp_solve"))
        .args([
            "--preset",
            "double_integrator",
            "--theta",
            "30",
            "--grid",
            "33",
            "--tables",
            "none",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let row = &summary(&out)["results"][0];
    let voip = row["voip_cost"].as_f64().unwrap();
    assert!(voip < 0.0, "the case no longer arises: {row}");
    let first = err.lines().next().unwrap_or_default();
    assert!(
        first.contains("the grid valued voip's total cost at")
            && first.contains("does not resolve voip"),
        "{err}"
    );
    let warnings = row["warnings"].as_array().unwrap();
    assert!(warnings[0]
        .as_str()
        .unwrap()
        .contains("the least any policy can cost"));
    let _ = std::fs::remove_dir_all(&dir);
}
