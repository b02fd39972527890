//! The binaries as a user runs them: output, determinism, bad input.

use crate::common::scratch;
use crate::renewal;
use std::path::PathBuf;
use std::process::{Command, Output};

fn bin(name: &str) -> Command {
    let path = match name {
        "simulate" => env!("CARGO_BIN_EXE_simulate"),
        _ => env!("CARGO_BIN_EXE_dp_solve"),
    };
    Command::new(path)
}

fn assert_bad_input(out: &Output) {
    assert_eq!(
        out.status.code(),
        Some(2),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stdout.is_empty(),
        "stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "stderr: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"));
}

#[test]
fn simulate_json_is_identical_for_one_and_two_threads() {
    let run = |threads: &str| {
        let out = bin("simulate")
            .args([
                "--policy", "voip", "--theta", "0.3", "--trials", "300", "--json",
            ])
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(out.status.success());
        out.stdout
    };
    let one = run("1");
    assert_eq!(one, run("2"));
    let v: serde_json::Value = serde_json::from_slice(&one).unwrap();
    for k in [
        "policy",
        "theta",
        "trials",
        "seed",
        "rate",
        "mse",
        "lqg_cost",
        "total_cost",
        "total_cost_se",
        "mse_se",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    assert_eq!(v["policy"], "voip");
    assert_eq!(String::from_utf8(one).unwrap().lines().count(), 1);
}

#[test]
fn simulate_bad_inputs() {
    let dir = scratch("cli", "sim");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[system]\nA = [[1.0]]\nB = [[1.0]]\nW = [[-1.0]]\nQ = [[1.0]]\nR = [[1.0]]\ndelay = 0\nhorizon = 5\n").unwrap();
    let cases: Vec<Vec<String>> = vec![
        vec!["--policy".into(), "bogus".into()],
        vec!["--policy".into(), "voip".into()],
        vec![
            "--policy".into(),
            "aoi".into(),
            "--theta".into(),
            "nan".into(),
        ],
        vec![
            "--policy".into(),
            "always".into(),
            "--trials".into(),
            "0".into(),
        ],
        vec![
            "--policy".into(),
            "always".into(),
            "--config".into(),
            bad.display().to_string(),
        ],
        vec![
            "--policy".into(),
            "always".into(),
            "--config".into(),
            "/no/such/file.toml".into(),
        ],
        vec![
            "--policy".into(),
            "periodic".into(),
            "--period".into(),
            "0".into(),
        ],
        vec![
            "--policy".into(),
            "always".into(),
            "--preset".into(),
            "nope".into(),
        ],
        vec![
            "--policy".into(),
            "optimal".into(),
            "--theta".into(),
            "0.3".into(),
            "--margin".into(),
            "0".into(),
        ],
        vec!["--nonsense".into()],
    ];
    for args in cases {
        let out = bin("simulate").args(&args).output().unwrap();
        assert_bad_input(&out);
    }
}

#[test]
fn dp_solve_writes_tables_that_numpy_reads() {
    let dir = scratch("cli", "dp");
    let out_dir = dir.join("out");
    let out = bin("dp_solve")
        .args([
            "--grid", "17", "--theta", "0.1", "--theta", "0.3", "--quiet", "--out",
        ])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/check_tables.py");
    let py = Command::new("python3").arg(&script).arg(&out_dir).output();
    let py = py.expect("python3 is needed for the .npy checks (scripts/test installs numpy)");
    assert!(
        py.status.success(),
        "numpy check failed (install numpy: pip install numpy):\n{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    // A rerun replaces the folder as a whole; no temporary folder is left.
    let again = bin("dp_solve")
        .args(["--grid", "17", "--theta", "0.2", "--quiet", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(again.status.success());
    assert!(!out_dir.join("theta_0.1").exists());
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "out")
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn dp_solve_bad_inputs_leave_no_output() {
    let dir = scratch("cli", "dpbad");
    let four = dir.join("four.toml");
    std::fs::write(
        &four,
        "[trigger]\nA = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nW = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nM = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nstages = 3\n",
    )
    .unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[system]\nA = [[1.0]\n").unwrap();
    let out_dir = dir.join("out");
    let cases: Vec<Vec<String>> = vec![
        vec!["--grid".into(), "4".into()],
        vec!["--grid".into(), "3".into()],
        vec!["--theta".into(), "nan".into()],
        vec!["--theta".into(), "inf".into()],
        // A 4-D grid of 65 nodes a side (the 4-D default is 21) is beyond
        // a 1 GB limit.
        vec![
            "--config".into(),
            four.display().to_string(),
            "--grid".into(),
            "65".into(),
            "--max-memory".into(),
            "1000000000".into(),
        ],
        vec!["--config".into(), bad.display().to_string()],
        vec![
            "--grid".into(),
            "4001".into(),
            "--max-memory".into(),
            "1000000".into(),
        ],
    ];
    for args in cases {
        let out = bin("dp_solve")
            .args(&args)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        assert_bad_input(&out);
        let entries: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".toml"))
            .collect();
        assert_eq!(
            entries.len(),
            std::fs::read_dir(&dir).unwrap().count(),
            "{args:?} left output"
        );
    }
    // --out naming an existing file.
    let file = dir.join("file");
    std::fs::write(&file, "x").unwrap();
    let out = bin("dp_solve")
        .args(["--grid", "17", "--theta", "0.1", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert_bad_input(&out);
}

#[test]
fn dp_solve_stationary_scalar_threshold() {
    let dir = scratch("cli", "stat");
    let cfg = dir.join("scalar.toml");
    std::fs::write(
        &cfg,
        "[trigger]\nA = [[1.0]]\nW = [[1.0]]\nM = [[1.0]]\nstages = 2000\n",
    )
    .unwrap();
    let out_dir = dir.join("out");
    let out = bin("dp_solve")
        .args(["--stationary", "--theta", "2.0", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("summary.json")).unwrap()).unwrap();
    let r = &s["results"][0];
    let thr = r["threshold"].as_f64().unwrap();
    let g = r["average_cost"].as_f64().unwrap();
    // Against the renewal–reward oracle, which shares no code with the
    // solver (tests/common/renewal.rs): at the default grid 65 both agree
    // to about 2e-5 (measured), asserted to 1e-4.
    let oracle = renewal::Scalar {
        a: 1.0,
        w: 1.0,
        m: 1.0,
        theta: 2.0,
    };
    let (g_star, beta) = oracle.optimum(4.0 * 2f64.sqrt());
    assert!(
        (g - g_star).abs() <= 1e-3 * g_star,
        "average cost {g} vs {g_star}"
    );
    assert!(
        (thr - beta).abs() <= 1e-2 * beta,
        "threshold {thr} vs {beta}"
    );
}

/// Sends `signal` to a running child.
fn signal(child: &std::process::Child, signal: &str) {
    let ok = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {signal} failed");
}

/// The results folder is either absent or complete, and when complete its
/// summary is the reference one (same inputs, deterministic output).
fn assert_complete_or_absent(out: &std::path::Path, reference: &[u8]) {
    if out.exists() {
        assert!(
            out.join("COMPLETE").is_file(),
            "incomplete {}",
            out.display()
        );
        assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), reference);
        for t in ["theta_0", "theta_0.3"] {
            for f in ["V.npy", "rho.npy", "decision.npy", "axes.npz", "meta.json"] {
                assert!(out.join(t).join(f).is_file(), "{t}/{f} missing");
            }
        }
    }
}

#[test]
fn dp_solve_killed_at_any_moment_leaves_previous_results_or_none() {
    let dir = scratch("cli", "kill");
    let out = dir.join("res");
    let reference = {
        let r = bin("dp_solve")
            .args(["--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(r.status.success());
        std::fs::read(out.join("summary.json")).unwrap()
    };
    // SIGKILL at spread-out moments of a rerun over the previous results,
    // then of a first run with no previous results.
    for (keep_previous, delays) in [(true, [30u64, 400, 1000]), (false, [30, 500, 1100])] {
        for ms in delays {
            if !keep_previous {
                let _ = std::fs::remove_dir_all(&out);
            }
            let child = bin("dp_solve")
                .args(["--quiet", "--out"])
                .arg(&out)
                .spawn()
                .unwrap();
            std::thread::sleep(std::time::Duration::from_millis(ms));
            let mut child = child;
            signal(&child, "-KILL");
            let _ = child.wait();
            if keep_previous {
                assert!(
                    out.exists()
                        || dir.read_dir().unwrap().any(|e| {
                            e.unwrap()
                                .file_name()
                                .to_string_lossy()
                                .starts_with(".res.old-")
                        }),
                    "previous results lost at {ms} ms"
                );
            }
            assert_complete_or_absent(&out, &reference);
            // The next run recovers or cleans up after the killed one.
            let r = bin("dp_solve")
                .args(["--quiet", "--out"])
                .arg(&out)
                .output()
                .unwrap();
            assert!(r.status.success());
            assert_complete_or_absent(&out, &reference);
            let leftovers: Vec<_> = dir
                .read_dir()
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with('.'))
                .collect();
            assert!(leftovers.is_empty(), "left behind: {leftovers:?}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigint_stops_a_long_run_within_a_second_and_keeps_previous_results() {
    let dir = scratch("cli", "sigint");
    let out = dir.join("res");
    let r = bin("dp_solve")
        .args(["--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success());
    let reference = std::fs::read(out.join("summary.json")).unwrap();
    // A run of many seconds (fine grid), interrupted after it has started.
    let mut child = bin("dp_solve")
        .args(["--quiet", "--grid", "257", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(800));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the signal"
    );
    let sent = std::time::Instant::now();
    signal(&child, "-INT");
    let status = child.wait().unwrap();
    let took = sent.elapsed();
    assert!(
        took < std::time::Duration::from_secs(1),
        "stopped after {took:?}"
    );
    assert_eq!(status.code(), Some(130));
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.starts_with("error: interrupted"), "{err}");
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), reference);
    let leftovers = dir.read_dir().unwrap().filter(|e| {
        e.as_ref()
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with('.')
    });
    assert_eq!(leftovers.count(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dp_solve_tables_are_byte_identical_for_one_and_two_threads() {
    let dir = scratch("cli", "threads");
    let run = |threads: &str| {
        let out = dir.join(format!("t{threads}"));
        let r = bin("dp_solve")
            .args(["--quiet", "--theta", "0.1", "--theta", "0.3", "--out"])
            .arg(&out)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        out
    };
    let (a, b) = (run("1"), run("2"));
    let mut compared = 0;
    for rel in [
        "summary.json",
        "theta_0.1/V.npy",
        "theta_0.1/rho.npy",
        "theta_0.1/decision.npy",
        "theta_0.1/axes.npz",
        "theta_0.1/meta.json",
        "theta_0.3/V.npy",
        "theta_0.3/decision.npy",
    ] {
        assert_eq!(
            std::fs::read(a.join(rel)).unwrap(),
            std::fs::read(b.join(rel)).unwrap(),
            "{rel} differs"
        );
        compared += 1;
    }
    assert_eq!(compared, 8);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dp_solve_shards_merge_into_the_single_run_byte_for_byte() {
    let dir = scratch("cli", "shards");
    let thetas = [
        "--theta", "0", "--theta", "0.1", "--theta", "0.2", "--theta", "0.3",
    ];
    let run = |extra: &[&str], out: &str| {
        let r = bin("dp_solve")
            .args(["--quiet", "--grid", "33"])
            .args(thetas)
            .args(extra)
            .arg("--out")
            .arg(dir.join(out))
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    };
    run(&[], "full");
    for i in 1..=3 {
        run(&["--shard", &format!("{i}/3")], &format!("s{i}"));
    }
    // Shards hold disjoint parts of the sweep.
    let count = |d: &str| {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join(d).join("summary.json")).unwrap())
                .unwrap();
        v["results"].as_array().unwrap().len()
    };
    assert_eq!((count("s1"), count("s2"), count("s3")), (2, 1, 1));
    // Merged in any order: the single run's summary.json and tables, byte for byte.
    let r = bin("dp_solve")
        .args(["--quiet", "--merge"])
        .args(["s3", "s1", "s2"].map(|s| dir.join(s)))
        .arg("--out")
        .arg(dir.join("merged"))
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let read = |d: &str, f: &str| std::fs::read(dir.join(d).join(f)).unwrap();
    assert_eq!(read("full", "summary.json"), read("merged", "summary.json"));
    for t in ["theta_0", "theta_0.1", "theta_0.2", "theta_0.3"] {
        for f in ["V.npy", "rho.npy", "decision.npy", "axes.npz", "meta.json"] {
            assert_eq!(
                read("full", &format!("{t}/{f}")),
                read("merged", &format!("{t}/{f}")),
                "{t}/{f}"
            );
        }
    }
    assert!(dir.join("merged/COMPLETE").is_file());
    // A missing or repeated shard is refused.
    for set in [vec!["s1", "s2"], vec!["s1", "s1", "s2", "s3"]] {
        let r = bin("dp_solve")
            .args(["--quiet", "--merge"])
            .args(set.iter().map(|s| dir.join(s)))
            .arg("--out")
            .arg(dir.join("bad"))
            .output()
            .unwrap();
        assert_bad_input(&r);
        assert!(!dir.join("bad").exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The lock file a run holds on `out` (see `OutLock`).
fn lock_path(out: &std::path::Path) -> PathBuf {
    let name = out.file_name().unwrap().to_string_lossy().into_owned();
    out.with_file_name(format!(".{name}.lock"))
}

#[test]
fn a_second_run_into_the_same_out_is_refused_while_the_first_runs() {
    let dir = scratch("cli", "twice");
    let out = dir.join("res");
    // A run of many seconds (fine grid) holds the lock once it has started.
    let mut first = bin("dp_solve")
        .args(["--quiet", "--grid", "257", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let lock = lock_path(&out);
    let started = std::time::Instant::now();
    while !lock.exists() && started.elapsed() < std::time::Duration::from_secs(20) {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(lock.exists(), "the first run took no lock");
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first run ended too soon"
    );
    let second = bin("dp_solve")
        .args(["--quiet", "--grid", "17", "--theta", "0.1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_bad_input(&second);
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("another run is writing this folder"), "{err}");
    assert!(
        first.try_wait().unwrap().is_none(),
        "the refused run disturbed the first"
    );
    signal(&first, "-INT");
    assert_eq!(first.wait().unwrap().code(), Some(130));
    // Nothing left: no results, no temporary folder, no lock file.
    assert_eq!(dir.read_dir().unwrap().count(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_live_lock_protects_the_runs_temporary_folder_whatever_its_pid() {
    // A run on another host of a shared file system: its process id means
    // nothing here (999999999 is no process on this host), only its lock
    // counts. The test process holds the lock in its place.
    let dir = scratch("cli", "remote");
    let out = dir.join("res");
    let foreign = dir.join(".res.tmp-999999999");
    std::fs::create_dir_all(&foreign).unwrap();
    let held = std::fs::File::create(lock_path(&out)).unwrap();
    held.try_lock().unwrap();
    let refused = bin("dp_solve")
        .args(["--quiet", "--grid", "17", "--theta", "0.1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_bad_input(&refused);
    assert!(
        foreign.is_dir(),
        "a live run's temporary folder was removed"
    );
    assert!(!out.exists());
    // Once that run has ended (its lock released), the next run cleans up.
    drop(held);
    let r = bin("dp_solve")
        .args(["--quiet", "--grid", "17", "--theta", "0.1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(out.join("COMPLETE").is_file());
    let names: Vec<String> = dir
        .read_dir()
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["res".to_string()]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dp_solve_reports_the_best_period_and_the_named_ones() {
    let dir = scratch("cli", "periodic");
    let out = dir.join("out");
    let mut args: Vec<String> = [
        "--quiet", "--grid", "17", "--theta", "0.1", "--theta", "0.3",
    ]
    .map(String::from)
    .to_vec();
    args.extend(["--max-period".into(), "6".into()]);
    for p in 1..=6 {
        args.extend(["--period".into(), p.to_string()]);
    }
    let r = bin("dp_solve")
        .args(&args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["max_period"], 6);
    for row in s["results"].as_array().unwrap() {
        let named = row["periodic"].as_array().unwrap();
        assert_eq!(named.len(), 6);
        // The best period is the argmin of the named periods 1..=6 (the
        // same recursion), and no schedule-only policy beats age-optimal.
        let (argmin, min) = named
            .iter()
            .map(|n| (n["period"].as_u64().unwrap(), n["cost"].as_f64().unwrap()))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        assert_eq!(row["periodic_best_period"].as_u64().unwrap(), argmin);
        assert_eq!(row["periodic_best_cost"].as_f64().unwrap(), min);
        let age = row["age_optimal_cost"].as_f64().unwrap();
        assert!(
            age <= min * (1.0 + 1e-12),
            "age-optimal {age} > periodic {min}"
        );
        let opt = row["optimal_cost"].as_f64().unwrap();
        let gap = row["gap_periodic_best"].as_f64().unwrap();
        assert!((gap - (min - opt) / opt).abs() < 1e-15);
        // Period 1 sends at every decision stage: rate K/(T+1) exactly.
        let k = 149.0 / 151.0;
        assert!((named[0]["rate"].as_f64().unwrap() - k).abs() < 1e-15);
    }
    // A period of 0 is refused before anything is written.
    let bad = bin("dp_solve")
        .args(["--period", "0", "--out"])
        .arg(out.with_file_name("bad"))
        .output()
        .unwrap();
    assert_bad_input(&bad);
    assert!(!dir.join("bad").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// One name, one rule: on the same lossy channel, `simulate` and
/// `dp_solve --loss` give the same Ψ and rate (within 3 standard errors)
/// for the paper's proxy, the loss-aware proxy and the channel's optimum.
#[test]
fn simulate_and_dp_solve_agree_for_every_named_policy_on_a_lossy_channel() {
    let d = scratch("cli", "lossy_names");
    let out = d.join("dp");
    let dp = bin("dp_solve")
        .args(["--loss", "0.3", "--theta", "0.3", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        dp.status.success(),
        "{}",
        String::from_utf8_lossy(&dp.stderr)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let row = &s["results"][0];
    for (policy, key) in [
        ("voip", "voip"),
        ("voip_loss_aware", "voip_loss_aware"),
        ("optimal", "optimal"),
    ] {
        let sim = bin("simulate")
            .args([
                "--policy", policy, "--theta", "0.3", "--loss", "0.3", "--acks", "--trials",
                "3000", "--json",
            ])
            .output()
            .unwrap();
        assert!(
            sim.status.success(),
            "{}",
            String::from_utf8_lossy(&sim.stderr)
        );
        let m: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
        assert_eq!(m["policy"], policy);
        assert_dp_within_3se(row, key, &m, policy);
    }
}

/// dp_solve's `<key>_cost` and `<key>_rate` (a summary row) are within 3
/// standard errors of a `simulate --json` record's.
fn assert_dp_within_3se(row: &serde_json::Value, key: &str, m: &serde_json::Value, label: &str) {
    for (what, se) in [("cost", "total_cost"), ("rate", "rate")] {
        let dp_v = row[format!("{key}_{what}")].as_f64().unwrap();
        let (mc, mc_se) = (
            m[se].as_f64().unwrap(),
            m[format!("{se}_se")].as_f64().unwrap(),
        );
        assert!(
            (dp_v - mc).abs() <= 3.0 * mc_se,
            "{label} {what}: DP {dp_v} vs simulate {mc} ± {mc_se}"
        );
    }
}

/// `simulate --policy optimal` takes dp_solve's grid and margin: with the
/// same ones it simulates the rule dp_solve valued (cost and rate within 3
/// se of the DP's), and a different margin makes a different rule.
#[test]
fn simulate_takes_dp_solves_grid_and_margin() {
    let grid = ["--grid", "33", "--margin", "3", "--theta", "0.3"];
    let (summary, m) = dp_and_simulate("sim_margin", &grid);
    assert!(
        summary.get("grade").is_none(),
        "a uniform run records no grade"
    );
    let other = simulate_optimal(&["--grid", "33", "--margin", "4", "--theta", "0.3"]);
    assert_ne!(m["rate"], other["rate"], "the margin reaches the rule");
}

/// The same on a graded grid (--grade, docs/graded.md): dp_solve records
/// the grade, `simulate` with the same flags simulates the rule dp_solve
/// valued (its DP cost and rate within 3 se), and the grade reaches that
/// rule.
#[test]
fn simulate_takes_dp_solves_grade() {
    let grid = ["--grid", "33", "--grade", "2", "--theta", "0.3"];
    let (summary, m) = dp_and_simulate("sim_grade", &grid);
    assert_eq!(summary["grade"], serde_json::json!(2.0));
    let uniform = simulate_optimal(&["--grid", "33", "--theta", "0.3"]);
    assert_ne!(m["rate"], uniform["rate"], "the grade reaches the rule");
}

/// With a singular weight, a graded dp_solve sizes its boxes by a pilot
/// Monte Carlo of VoIP and says so in the box report (docs/graded.md);
/// `simulate` with the same flags simulates the rule dp_solve valued. A
/// uniform run sizes them on the grid and has no such entry (its rate at
/// this grid is not accurate enough to compare: tests/singular.rs uses
/// 129 nodes).
#[test]
fn a_graded_singular_solve_reports_its_pilot() {
    let flags = [
        "--preset",
        "double_integrator",
        "--theta",
        "0.15",
        "--grid",
        "65",
    ];
    let graded: Vec<&str> = flags.iter().copied().chain(["--grade", "3"]).collect();
    let (summary, _) = dp_and_simulate("sim_pilot", &graded);
    let sizing = summary["results"][0]["box"]["sizing"]
        .as_str()
        .unwrap_or_default();
    assert!(sizing.contains("pilot Monte Carlo of VoIP"), "{summary}");
    // --grade 0 explicitly: a singular 2-D grid is graded by default.
    let uniform: Vec<&str> = flags.iter().copied().chain(["--grade", "0"]).collect();
    let uniform = dp_summary("nopilot", &uniform);
    let report = &uniform["results"][0]["box"];
    assert!(
        report["mass_leaving"].is_number() && report.get("sizing").is_none(),
        "{uniform}"
    );
}

/// `simulate --policy optimal --trials 3000 --json` with `extra`.
fn simulate_optimal(extra: &[&str]) -> serde_json::Value {
    let o = bin("simulate")
        .args(["--policy", "optimal", "--trials", "3000", "--json"])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// dp_solve and simulate of the optimum with the same grid flags: the
/// simulated cost and rate within 3 se of dp_solve's (one θ); returns
/// summary.json and the simulated record.
fn dp_and_simulate(name: &str, grid: &[&str]) -> (serde_json::Value, serde_json::Value) {
    let summary = dp_summary(name, grid);
    let row = summary["results"][0].clone();
    let m = simulate_optimal(grid);
    assert_dp_within_3se(&row, "optimal", &m, "optimal");
    (summary, m)
}

/// The summary.json of `dp_solve FLAGS --quiet --tables none`.
fn dp_summary(name: &str, flags: &[&str]) -> serde_json::Value {
    let out = scratch("cli", name).join("dp");
    let dp = bin("dp_solve")
        .args(flags)
        .args(["--quiet", "--tables", "none", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        dp.status.success(),
        "{}",
        String::from_utf8_lossy(&dp.stderr)
    );
    read_json(&out.join("summary.json"))
}

/// Without --grid and --grade, `simulate --policy optimal` on a
/// four-state preset solves on dp_solve's 4-D default grid (21 nodes,
/// graded 3; 65⁴ would not fit the memory limit): the same records as
/// with --grid 21 --grade 3, and other records than the uniform grid's.
#[test]
fn simulate_uses_the_four_dim_default_grid() {
    let run = |extra: &[&str]| {
        let o = bin("simulate")
            .args([
                "--preset",
                "batch_reactor",
                "--policy",
                "optimal",
                "--theta",
                "0.5",
                "--trials",
                "50",
                "--json",
            ])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        o.stdout
    };
    let default = run(&[]);
    assert_eq!(default, run(&["--grid", "21", "--grade", "3"]));
    assert_ne!(default, run(&["--grid", "21", "--grade", "0"]));
}

/// The .npy tables of one θ folder that exist.
fn npy_files(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".npy"))
        .collect();
    v.sort();
    v
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn dp_solve_tables_option_chooses_the_tables_and_their_dtype() {
    use ndarray::ArrayD;
    use ndarray_npy::read_npy;
    let dir = scratch("cli", "tables");
    let run = |name: &str, extra: &[&str]| {
        let out_dir = dir.join(name);
        let out = bin("dp_solve")
            .args([
                "--grid",
                "17",
                "--theta",
                "0.1",
                "--max-period",
                "3",
                "--quiet",
            ])
            .args(extra)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        (out_dir.join("theta_0.1"), out.stdout)
    };
    let (all, all_stdout) = run("all", &[]);
    let (explicit, _) = run("explicit", &["--tables", "all"]);
    let (dec, dec_stdout) = run("decisions", &["--tables", "decisions"]);
    let (none, _) = run("none", &["--tables", "none"]);
    let (f32_dir, _) = run("f32", &["--float32"]);
    assert_eq!(npy_files(&all), ["V.npy", "decision.npy", "rho.npy"]);
    assert_eq!(npy_files(&dec), ["decision.npy"]);
    assert!(npy_files(&none).is_empty());
    assert_eq!(npy_files(&f32_dir), ["V.npy", "decision.npy", "rho.npy"]);
    for d in [&all, &dec, &none, &f32_dir] {
        assert!(d.join("axes.npz").is_file() && d.join("meta.json").is_file());
    }
    // `--tables all` is the default, file for file and byte for byte.
    for f in ["V.npy", "rho.npy", "decision.npy", "axes.npz", "meta.json"] {
        assert_eq!(
            std::fs::read(all.join(f)).unwrap(),
            std::fs::read(explicit.join(f)).unwrap(),
            "{f}"
        );
    }
    // The tables written are those of the default run, the rest alike.
    assert_eq!(
        std::fs::read(all.join("decision.npy")).unwrap(),
        std::fs::read(dec.join("decision.npy")).unwrap()
    );
    assert_eq!(
        std::fs::read(all.join("decision.npy")).unwrap(),
        std::fs::read(f32_dir.join("decision.npy")).unwrap()
    );
    assert_eq!(
        std::fs::read(all.join("axes.npz")).unwrap(),
        std::fs::read(none.join("axes.npz")).unwrap()
    );
    assert_eq!(all_stdout, dec_stdout);
    // float32: each value of the float64 table rounded to f32.
    for f in ["V.npy", "rho.npy"] {
        let a: ArrayD<f64> = read_npy(all.join(f)).unwrap();
        let b: ArrayD<f32> = read_npy(f32_dir.join(f)).unwrap();
        assert_eq!(a.shape(), b.shape(), "{f}");
        assert!(
            a.iter()
                .zip(b.iter())
                .all(|(&x, &y)| (x as f32).to_bits() == y.to_bits()),
            "{f}"
        );
    }
    // meta.json says what was written only when it is not the default.
    let meta = |d: &std::path::Path| read_json(&d.join("meta.json"));
    assert!(meta(&all).get("tables").is_none());
    assert_eq!(
        meta(&dec)["tables"]["written"],
        serde_json::json!(["decision"])
    );
    assert_eq!(meta(&none)["tables"]["written"], serde_json::json!([]));
    assert_eq!(
        meta(&f32_dir)["tables"]["dtype"],
        serde_json::json!({"V": "float32", "rho": "float32", "decision": "uint8"})
    );
    let mut m = meta(&dec);
    m.as_object_mut().unwrap().remove("tables");
    m.as_object_mut().unwrap().remove("arrays");
    let mut a = meta(&all);
    a.as_object_mut().unwrap().remove("arrays");
    assert_eq!(m, a);
    // The results are the same.
    let results = |d: &std::path::Path| {
        read_json(&d.parent().unwrap().join("summary.json"))["results"].clone()
    };
    assert_eq!(results(&all), results(&none));
    assert_eq!(results(&all), results(&f32_dir));
}

#[test]
fn dp_solve_four_dimensional_tables() {
    use ndarray::ArrayD;
    use ndarray_npy::read_npy;
    let dir = scratch("cli", "four");
    let out_dir = dir.join("out");
    let out = bin("dp_solve")
        .args([
            "--preset",
            "batch_reactor",
            "--theta",
            "0.5",
            "--grid",
            "9",
            "--max-period",
            "2",
            "--tables",
            "decisions",
            "--quiet",
            "--out",
        ])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t = out_dir.join("theta_0.5");
    assert_eq!(npy_files(&t), ["decision.npy"]);
    let meta = read_json(&t.join("meta.json"));
    let k = meta["stages"].as_u64().unwrap() as usize;
    assert_eq!(meta["grid"], 9);
    // Without --grade a four-dimensional grid is graded (DEFAULT_GRADE_4D).
    assert_eq!(meta["grade"], 3.0);
    let d: ArrayD<u8> = read_npy(t.join("decision.npy")).unwrap();
    assert_eq!(d.shape(), [k, 9, 9, 9, 9]);
    assert!(d.iter().all(|&x| x <= 1) && d.iter().any(|&x| x == 1));
}

/// Without --grid a four-dimensional grid has DEFAULT_GRID_4D nodes a side
/// (the summary and meta.json say so); a 2-D one keeps DEFAULT_GRID.
#[test]
fn dp_solve_default_grid_follows_the_grid_dimension() {
    let dir = scratch("cli", "defgrid");
    // A short abstract 4-D problem (a 4-D plant at the default grid takes
    // about a minute).
    let four = dir.join("four.toml");
    std::fs::write(
        &four,
        "[trigger]\nA = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nW = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nM = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\nstages = 3\n",
    )
    .unwrap();
    let out_dir = dir.join("out");
    let out = bin("dp_solve")
        .args([
            "--theta",
            "0.5",
            "--max-period",
            "1",
            "--tables",
            "none",
            "--quiet",
        ])
        .arg("--config")
        .arg(&four)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = read_json(&out_dir.join("summary.json"));
    assert_eq!(summary["grid"], voi_solvers::dp::DEFAULT_GRID_4D);
    assert_eq!(
        read_json(&out_dir.join("theta_0.5/meta.json"))["grid"],
        voi_solvers::dp::DEFAULT_GRID_4D
    );
    let paper = dir.join("paper");
    let out = bin("dp_solve")
        .args([
            "--theta",
            "0.1",
            "--max-period",
            "1",
            "--tables",
            "none",
            "--quiet",
            "--out",
        ])
        .arg(&paper)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(
        read_json(&paper.join("summary.json"))["grid"],
        voi_solvers::dp::DEFAULT_GRID
    );
}

#[test]
fn dp_solve_bad_table_options_leave_no_output() {
    let dir = scratch("cli", "badtables");
    let out_dir = dir.join("out");
    let cases: &[(&[&str], &str)] = &[
        (
            &["--tables", "some"],
            "invalid value 'some' for '--tables <WHICH>'",
        ),
        (&["--tables"], "a value is required for '--tables <WHICH>'"),
        (
            &["--tables", "all", "--tables", "none"],
            "cannot be used multiple times",
        ),
        (&["--float32=yes"], "unexpected value 'yes' for '--float32'"),
        (
            &["--float32", "--tables", "decisions"],
            "--float32 with --tables decisions",
        ),
        (
            &["--float32", "--tables", "none"],
            "--float32 with --tables none",
        ),
        (
            &["--stationary", "--tables", "all"],
            "--tables with --stationary",
        ),
        (
            &["--stationary", "--float32"],
            "--float32 with --stationary",
        ),
    ];
    for (args, msg) in cases {
        let out = bin("dp_solve")
            .args(*args)
            .args(["--grid", "17", "--out"])
            .arg(&out_dir)
            .output()
            .unwrap();
        assert_bad_input(&out);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(msg), "{args:?}: {err}");
        assert!(!out_dir.exists(), "{args:?} left output");
    }
}

/// On a singular grid whose box the proxy's error leaves (cart_pole on
/// the uniform grid 9), dp_solve warns that VoIP's grid numbers may be far off, and
/// they are: Monte Carlo of the same rule sends at well under half the
/// grid's rate. Where the box holds VoIP's error (the paper preset's
/// definite weights), there is no such warning.
#[test]
fn dp_solve_warns_when_the_proxys_error_leaves_a_singular_box() {
    let dir = scratch("cli", "voip-box");
    let out = bin("dp_solve")
        .args([
            "--preset",
            "cart_pole",
            "--grid",
            "9",
            "--grade",
            "0",
            "--theta",
            "0.01",
            "--quiet",
        ])
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("VoIP's error reaches the edge of the grid's boxes"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("out/summary.json")).unwrap()).unwrap();
    let row = &summary["results"][0];
    assert!(row["box"]["voip_mass_leaving"].as_f64().unwrap() > 0.0);
    let grid_rate = row["voip_rate"].as_f64().unwrap();
    let sim = bin("simulate")
        .args([
            "--preset",
            "cart_pole",
            "--policy",
            "voip",
            "--theta",
            "0.01",
            "--trials",
            "400",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(sim.status.success());
    let v: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let mc_rate = v["rate"].as_f64().unwrap();
    assert!(
        mc_rate < 0.5 * grid_rate,
        "simulated VoIP rate {mc_rate} against the grid's {grid_rate}"
    );
    let out = bin("dp_solve")
        .args(["--theta", "0.3", "--quiet"])
        .arg("--out")
        .arg(dir.join("paper"))
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(!String::from_utf8_lossy(&out.stderr).contains("VoIP's error"));
}

/// A table the allocator refuses is an error, not an abort: under a 2 GiB
/// address-space limit (`ulimit -v`), dp_solve on the double integrator
/// at grid 2001 (about 3.3 GiB of value tables, within --max-memory) exits
/// with status 1 and one line saying how many bytes it could not get, and
/// leaves no output. (On a machine with less than that available, the
/// check against the available memory refuses it first: status 1 too.)
#[test]
fn a_refused_allocation_is_exit_status_1_with_one_line() {
    let dir = scratch("cli", "oom");
    let _ = std::fs::remove_dir_all(&dir);
    let exe = env!("CARGO_BIN_EXE_dp_solve");
    let script = format!(
        "ulimit -v 2097152 && exec '{exe}' --preset double_integrator --theta 1e-3 --grid 2001 --grade 0 --tables none --max-memory 1099511627776 --quiet --out '{}'",
        dir.display()
    );
    let out = Command::new("sh").arg("-c").arg(&script).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "stderr: {err}");
    assert!(
        err.starts_with("error: could not allocate ") || err.contains("of memory available"),
        "{err}"
    );
    assert!(!err.contains("panicked") && !err.contains("memory allocation of"));
    assert!(!dir.exists(), "output folder created");
}

/// A run that would take far longer than --max-hours is refused at once
/// with the estimate of a pilot (10⁸ trials of the paper take minutes on
/// any machine; the limit here is 0.36 s), and trials whose results would
/// not fit in memory are refused before anything runs.
#[test]
fn an_absurd_run_is_refused_with_its_estimate() {
    let out = bin("simulate")
        .args([
            "--policy",
            "voip",
            "--theta",
            "0.3",
            "--trials",
            "100000000",
            "--max-hours",
            "0.0001",
        ])
        .output()
        .unwrap();
    assert_bad_input(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("the run would take about") && err.contains("a pilot of"),
        "{err}"
    );
    let out = bin("simulate")
        .args(["--policy", "always", "--trials", "18446744073709551615"])
        .output()
        .unwrap();
    assert_bad_input(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("GiB of per-trial results"), "{err}");
    let out = bin("simulate")
        .args(["--policy", "always", "--max-hours", "0"])
        .output()
        .unwrap();
    assert_bad_input(&out);
}
