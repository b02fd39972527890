//! docs/errors.md is a test table: every row's command is run and must
//! give the documented exit status and exactly the documented message,
//! with no output folder left behind for a refused input.

use std::path::Path;
use std::process::Command;

/// Splits a Markdown table row on `|` not escaped as `\|`.
fn cells(row: &str) -> Vec<String> {
    let inner = row.trim().trim_start_matches('|').trim_end_matches('|');
    let mut out = vec![String::new()];
    let mut prev = ' ';
    for c in inner.chars() {
        if c == '|' && prev != '\\' {
            out.push(String::new());
        } else if c == '|' {
            out.last_mut().unwrap().pop();
            out.last_mut().unwrap().push('|');
        } else {
            out.last_mut().unwrap().push(c);
        }
        prev = c;
    }
    out.into_iter().map(|s| s.trim().to_string()).collect()
}

fn exe(name: &str) -> &'static str {
    match name {
        "dp_solve" => env!("CARGO_BIN_EXE_dp_solve"),
        "simulate" => env!("CARGO_BIN_EXE_simulate"),
        "reproduce" => env!("CARGO_BIN_EXE_reproduce"),
        "certify" => env!("CARGO_BIN_EXE_certify"),
        other => panic!("docs/errors.md names an unknown binary {other}"),
    }
}

#[test]
fn every_documented_error_is_the_actual_one() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let doc = std::fs::read_to_string(root.join("docs/errors.md")).unwrap();
    let scratch = std::env::temp_dir().join(format!("voi-errors-doc-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    let rows: Vec<Vec<String>> = doc
        .lines()
        .filter(|l| l.starts_with("| "))
        .skip(1)
        .map(cells)
        .collect();
    assert!(rows.len() >= 30, "only {} rows", rows.len());
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 5, "row {i}: {r:?}");
        let out = scratch.join(format!("out{i}"));
        let cmd = r[1]
            .trim_matches('`')
            .replace("OUT", &out.display().to_string());
        let mut words = cmd.split_whitespace();
        let bin = words.next().unwrap();
        let result = Command::new(exe(bin))
            .args(words)
            .current_dir(root)
            .output()
            .unwrap();
        let want_code: i32 = r[2].parse().unwrap();
        let want = r[3].trim_start_matches("`` ").trim_end_matches(" ``");
        let got = String::from_utf8_lossy(&result.stderr);
        assert_eq!(
            result.status.code(),
            Some(want_code),
            "{}: `{cmd}`: {got}",
            r[0]
        );
        // A run that only warns documents its first warning (it may warn
        // of more than one thing); a refusal is exactly one line.
        let got = if want_code == 0 {
            got.lines().next().unwrap_or_default().to_string()
        } else {
            got.trim_end().to_string()
        };
        assert_eq!(got, want, "{}: `{cmd}`", r[0]);
        if want_code != 0 {
            assert!(!out.exists(), "{}: output folder created", r[0]);
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
}
