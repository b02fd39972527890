//! `reproduce` on a `[channel_study]` spec: the outputs exist and decode,
//! the exact lossy DP agrees with Monte Carlo on that channel, and a sweep
//! split into shards merges into the single run byte for byte.

use crate::common::{assert_drawn, ok, reproduce, scratch};
use std::path::{Path, PathBuf};
use std::process::Command;

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/channel_quick.toml");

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

#[test]
fn channel_study_outputs_and_lossy_dp_matches_monte_carlo() {
    let d = scratch("channel", "single");
    let out = d.join("out");
    run_spec(&out, None);
    for f in [
        "summary.json",
        "channel_study.csv",
        "REPORT.md",
        "loss.png",
        "loss.svg",
        "random_delay.png",
        "spec.toml",
        "COMPLETE",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    for png in ["loss.png", "random_delay.png"] {
        assert_drawn(&out.join(png), 800, 400);
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let rows = s["rows"].as_array().unwrap();
    // 2 loss cells × 6 policies + 1 pmf × 4 policies.
    assert_eq!(rows.len(), 16);
    let names = |kind: &str| -> Vec<String> {
        let mut v: Vec<String> = rows
            .iter()
            .filter(|r| r["kind"] == kind)
            .map(|r| r["policy"].as_str().unwrap().to_string())
            .collect();
        v.sort();
        v.dedup();
        v
    };
    // One name, one rule: the paper's proxy and its variants apart.
    assert_eq!(
        names("loss"),
        [
            "age_optimal",
            "aoi",
            "optimal",
            "periodic",
            "voip",
            "voip_loss_aware"
        ]
    );
    assert_eq!(
        names("delay"),
        ["optimal", "periodic", "voip", "voip_avg_delay"]
    );
    for r in rows
        .iter()
        .filter(|r| r["kind"] == "loss" && r["mc_reliable"] == true)
    {
        let z = r["z_total"].as_f64().unwrap();
        assert!(z <= 3.0, "{}: DP vs MC {z} se", r["channel"]);
        // The lossy DP's problem is exact: the paired model error has
        // mean zero, and pairing makes it sharper than DP − MC.
        let e = &r["model_error"];
        let (m, se) = (e["mean"].as_f64().unwrap(), e["se"].as_f64().unwrap());
        assert!(
            m.abs() <= 3.0 * se,
            "{} {}: exact model off by {m} ± {se}",
            r["channel"],
            r["policy"]
        );
        assert!(
            se <= r["mc"]["total_cost"]["se"].as_f64().unwrap(),
            "{}",
            r["policy"]
        );
    }
    // Under a random delay the paired error agrees with DP − MC (the DP
    // is the model's expectation up to its grid error) within their
    // combined noise.
    for r in rows.iter().filter(|r| r["kind"] == "delay") {
        let e = r["model_error"]["mean"].as_f64().unwrap();
        let dp = r["dp"]["total_cost"].as_f64().unwrap();
        let mc = &r["mc"]["total_cost"];
        let diff = dp - mc["mean"].as_f64().unwrap();
        let se = mc["se"].as_f64().unwrap();
        assert!(
            (diff - e).abs() <= 4.0 * se + 2e-3 * dp,
            "{}: DP − MC {diff} vs paired {e}",
            r["policy"]
        );
    }
    // Loss 0 is the paper's channel: its rows equal the lossless DP
    // (dp_solve on the same grid gives the same optimal cost).
    let dp = d.join("dp");
    ok(&Command::new(env!("CARGO_BIN_EXE_dp_solve"))
        .args(["--theta", "0.3", "--grid", "33", "--quiet", "--out"])
        .arg(&dp)
        .output()
        .unwrap());
    let dps: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dp.join("summary.json")).unwrap()).unwrap();
    let opt0 = rows
        .iter()
        .find(|r| r["kind"] == "loss" && r["parameter"] == 0.0 && r["policy"] == "optimal")
        .unwrap();
    let a = opt0["dp"]["total_cost"].as_f64().unwrap();
    let b = dps["results"][0]["optimal_cost"].as_f64().unwrap();
    // The channel study reports the evaluation of the optimal policy, the
    // solve its value: equal to the discretisation level.
    assert!((a - b).abs() <= 1e-3 * b, "{a} vs {b}");
}

#[test]
fn channel_study_shards_merge_into_the_single_run_byte_for_byte() {
    let d = scratch("channel", "shards");
    let single = d.join("single");
    run_spec(&single, None);
    let parts: Vec<PathBuf> = (1..=2).map(|i| d.join(format!("part{i}"))).collect();
    for (i, p) in parts.iter().enumerate() {
        run_spec(p, Some(&format!("{}/2", i + 1)));
        assert!(p.join("shard.json").is_file());
    }
    let merged = d.join("merged");
    let mut a: Vec<&std::ffi::OsStr> =
        vec!["--out".as_ref(), merged.as_os_str(), "--merge".as_ref()];
    // Shards may be given in any order.
    a.push(parts[1].as_os_str());
    a.push(parts[0].as_os_str());
    ok(&reproduce(&a));
    for f in [
        "summary.json",
        "channel_study.csv",
        "REPORT.md",
        "spec.toml",
    ] {
        assert_eq!(
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
            "{f} differs"
        );
    }
    // A missing shard is refused, with no output.
    let bad = d.join("bad");
    let o = reproduce(&[
        "--out".as_ref(),
        bad.as_os_str(),
        "--merge".as_ref(),
        parts[0].as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("missing"), "{err}");
    assert!(!bad.exists());
    // A shard whose index or cells were altered is refused.
    let forged = d.join("forged");
    std::fs::create_dir_all(&forged).unwrap();
    for f in ["shard.json", "COMPLETE"] {
        std::fs::copy(parts[1].join(f), forged.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(forged.join("shard.json")).unwrap();
    std::fs::write(
        forged.join("shard.json"),
        text.replace("\"index\": 2", "\"index\": 1"),
    )
    .unwrap();
    let o = reproduce(&[
        "--out".as_ref(),
        bad.as_os_str(),
        "--merge".as_ref(),
        parts[0].as_os_str(),
        forged.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("given twice") || err.contains("exactly its part"),
        "{err}"
    );
    assert!(!bad.exists());
    // The paper experiment refuses --shard with a reason.
    let o = reproduce(&[
        "--out".as_ref(),
        bad.as_os_str(),
        "--shard".as_ref(),
        "1/2".as_ref(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!bad.exists());
}
