//! `reproduce` on a `[scale_study]` spec: the outputs exist, the figure
//! decodes, every measurement is a positive finite rate, the state memory
//! per loop is bounded, and shards merge in cell order.

use crate::common;
use crate::common::{assert_drawn, ok, scratch};
use std::path::PathBuf;

const QUICK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/specs/scale_quick.toml");

fn reproduce(args: &[&std::ffi::OsStr]) {
    ok(&common::reproduce(args));
}

fn rows(dir: &std::path::Path) -> Vec<serde_json::Value> {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    s["rows"].as_array().unwrap().clone()
}

#[test]
fn scale_study_measures_every_cell_and_merges_shards() {
    let d = scratch("scale", "run");
    let single = d.join("single");
    reproduce(&[
        "--spec".as_ref(),
        QUICK.as_ref(),
        "--out".as_ref(),
        single.as_os_str(),
    ]);
    for f in [
        "summary.json",
        "scale.csv",
        "scale.png",
        "scale.svg",
        "REPORT.md",
        "COMPLETE",
    ] {
        assert!(single.join(f).is_file(), "missing {f}");
    }
    assert_drawn(&single.join("scale.png"), 800, 600);
    let r = rows(&single);
    // 2 loop counts × 2 schedulers, in spec order.
    assert_eq!(r.len(), 4);
    let key: Vec<(u64, &str)> = r
        .iter()
        .map(|x| {
            (
                x["loops"].as_u64().unwrap(),
                x["scheduler"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        key,
        vec![
            (500, "voip"),
            (500, "price"),
            (5000, "voip"),
            (5000, "price")
        ]
    );
    for x in &r {
        let rate = x["loop_steps_per_second"].as_f64().unwrap();
        assert!(rate.is_finite() && rate > 0.0);
        let b = x["state_bytes_per_loop"].as_u64().unwrap();
        // η (2 doubles), an RNG state (4 words), the type index and the
        // accumulators: bounded, whatever N is.
        assert!((40..=200).contains(&b), "{b} bytes per loop");
        assert!(x["mean_cost"].as_f64().unwrap().is_finite());
    }
    // Shards: each part holds its cells, the merge puts them in order.
    let parts: Vec<PathBuf> = (1..=2).map(|i| d.join(format!("p{i}"))).collect();
    for (i, p) in parts.iter().enumerate() {
        let sh = format!("{}/2", i + 1);
        reproduce(&[
            "--spec".as_ref(),
            QUICK.as_ref(),
            "--shard".as_ref(),
            sh.as_ref(),
            "--out".as_ref(),
            p.as_os_str(),
        ]);
    }
    let merged = d.join("merged");
    reproduce(&[
        "--out".as_ref(),
        merged.as_os_str(),
        "--merge".as_ref(),
        parts[1].as_os_str(),
        parts[0].as_os_str(),
    ]);
    let m = rows(&merged);
    let mkey: Vec<(u64, String)> = m
        .iter()
        .map(|x| {
            (
                x["loops"].as_u64().unwrap(),
                x["scheduler"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let want: Vec<(u64, String)> = key.iter().map(|(n, s)| (*n, s.to_string())).collect();
    assert_eq!(mkey, want);
}
