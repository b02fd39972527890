//! Every validation rule of the system model has a test that matches its
//! error variant.

use voi::config::{parse_config, parse_system};
use voi::model::{paper_spec, SystemSpec};
use voi::Error;

fn spec() -> SystemSpec {
    paper_spec()
}

/// The paper spec with one of its PSD-checked matrices replaced.
fn with_psd_field(field: &str, m: Vec<Vec<f64>>) -> SystemSpec {
    let mut sp = spec();
    match field {
        "W" => sp.w = m,
        "Q" => sp.q = m,
        "Qf" => sp.qf = Some(m),
        _ => sp.r0 = Some(m),
    }
    sp
}

#[test]
fn paper_toml_equals_preset() {
    let text = r#"
[system]
A = [[1.15, 0.0], [0.0, 1.1]]
B = [[0.1, 0.0], [0.0, 0.1]]
W = [[0.001, 0.0], [0.0, 0.0001]]
Q = [[1.0, 0.0], [0.0, 1.0]]
R = [[1.0, 0.0], [0.0, 1.0]]
Qf = [[1.0, 0.0], [0.0, 1.0]]
R0 = [[0.0, 0.0], [0.0, 0.0]]
delay = 2
horizon = 150
"#;
    let s = parse_system(text).unwrap();
    assert_eq!(s.spec(), spec().check().unwrap().spec());
}

#[test]
fn qf_defaults_to_q_and_r0_to_zero() {
    let mut sp = spec();
    sp.q = vec![vec![2.0, 0.0], vec![0.0, 3.0]];
    sp.qf = None;
    sp.r0 = None;
    let s = sp.check().unwrap();
    assert_eq!(voi::linalg::to_rows(s.qf()), sp.q);
    assert_eq!(voi::linalg::max_abs(s.r0()), 0.0);
}

#[test]
fn wrong_shape() {
    let mut sp = spec();
    sp.w = vec![vec![1.0]];
    assert!(matches!(sp.check(), Err(Error::Shape { ref field, .. }) if field == "W"));
    let mut sp = spec();
    sp.a = vec![vec![1.0, 0.0]];
    assert!(matches!(sp.check(), Err(Error::Shape { ref field, .. }) if field == "A"));
    let mut sp = spec();
    sp.r = vec![vec![1.0]];
    assert!(matches!(sp.check(), Err(Error::Shape { ref field, .. }) if field == "R"));
}

#[test]
fn ragged_and_empty() {
    let mut sp = spec();
    sp.q = vec![vec![1.0, 0.0], vec![0.0]];
    assert!(matches!(sp.check(), Err(Error::Ragged { ref field, row: 1, .. }) if field == "Q"));
    let mut sp = spec();
    sp.b = vec![];
    assert!(matches!(sp.check(), Err(Error::EmptyMatrix { ref field }) if field == "B"));
}

#[test]
fn non_finite_entries() {
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut sp = spec();
        sp.a[1][0] = v;
        assert!(
            matches!(sp.check(), Err(Error::NonFinite { ref field, row: 1, col: 0, .. }) if field == "A")
        );
    }
    // And through TOML, where nan and inf are legal literals.
    let text =
        "[system]\nA=[[nan]]\nB=[[1.0]]\nW=[[1.0]]\nQ=[[1.0]]\nR=[[1.0]]\ndelay=0\nhorizon=3\n";
    assert!(matches!(parse_config(text), Err(Error::NonFinite { .. })));
}

#[test]
fn non_symmetric_covariances_and_weights() {
    for field in ["W", "Q", "Qf", "R0"] {
        let sp = with_psd_field(field, vec![vec![1.0, 0.5], vec![0.0, 1.0]]);
        assert!(
            matches!(sp.check(), Err(Error::NotSymmetric { field: ref f, .. }) if f == field),
            "{field}"
        );
    }
}

#[test]
fn indefinite_covariances_and_weights() {
    for field in ["W", "Q", "Qf", "R0"] {
        let sp = with_psd_field(field, vec![vec![1.0, 0.0], vec![0.0, -0.5]]);
        assert!(
            matches!(sp.check(), Err(Error::NotPsd { field: ref f, .. }) if f == field),
            "{field}"
        );
    }
}

#[test]
fn r_must_be_positive_definite() {
    let mut sp = spec();
    sp.r = vec![vec![1.0, 0.0], vec![0.0, 0.0]];
    assert!(
        matches!(sp.check(), Err(Error::NotPositiveDefinite { ref field, .. }) if field == "R")
    );
}

#[test]
fn delay_and_horizon_rules() {
    let mut sp = spec();
    sp.delay = -1;
    assert_eq!(sp.check().unwrap_err(), Error::NegativeDelay(-1));
    let mut sp = spec();
    sp.horizon = 0;
    assert_eq!(sp.check().unwrap_err(), Error::BadHorizon(0));
    // τ > T is accepted (a warning for binaries): no decision can matter.
    let mut sp = spec();
    sp.delay = 200;
    let s = sp.check().unwrap();
    assert!(s.delay_exceeds_horizon());
    assert_eq!(s.stages(), 0);
}

#[test]
fn unknown_keys_list_the_allowed_ones() {
    let text = "[system]\nA=[[1.0]]\nB=[[1.0]]\nW=[[1.0]]\nQ=[[1.0]]\nR=[[1.0]]\ndelay=0\nhorizon=3\nfoo=1\n";
    match parse_config(text) {
        Err(Error::Toml { message, line, .. }) => {
            assert!(
                message.contains("foo") && message.contains("horizon"),
                "{message}"
            );
            assert_eq!(line, 9);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn syntax_errors_give_line_and_column() {
    let text = "[system]\nA = [[1.0]] junk\nB = 1\n";
    match parse_config(text) {
        Err(Error::Toml { line, column, .. }) => {
            assert_eq!(line, 2);
            assert!(column >= 1);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn wrong_types_are_toml_errors() {
    let text = "[system]\nA=[[1.0]]\nB=[[1.0]]\nW=[[1.0]]\nQ=[[1.0]]\nR=[[1.0]]\ndelay=\"two\"\nhorizon=3\n";
    assert!(matches!(
        parse_config(text),
        Err(Error::Toml { line: 7, .. })
    ));
}

#[test]
fn config_needs_exactly_one_table() {
    assert!(matches!(parse_config(""), Err(Error::ConfigStructure(_))));
    let both = "[system]\nA=[[1.0]]\nB=[[1.0]]\nW=[[1.0]]\nQ=[[1.0]]\nR=[[1.0]]\ndelay=0\nhorizon=3\n[trigger]\nA=[[1.0]]\nW=[[1.0]]\nM=[[1.0]]\nstages=3\n";
    assert!(matches!(parse_config(both), Err(Error::ConfigStructure(_))));
}

#[test]
fn unknown_preset() {
    assert!(matches!(
        voi::preset("nope"),
        Err(Error::UnknownPreset { .. })
    ));
}

#[test]
fn trigger_table_rules() {
    let ok = "[trigger]\nA=[[1.0]]\nW=[[1.0]]\nM=[[1.0]]\nstages=2000\n";
    assert!(parse_config(ok).is_ok());
    let bad = "[trigger]\nA=[[1.0]]\nW=[[1.0]]\nM=[[-1.0]]\nstages=20\n";
    assert!(matches!(parse_config(bad), Err(Error::NotPsd { ref field, .. }) if field == "M"));
    let bad = "[trigger]\nA=[[1.0]]\nW=[[1.0]]\nM=[[1.0]]\nstages=0\n";
    assert!(
        matches!(parse_config(bad), Err(Error::InvalidParameter { ref name, .. }) if name == "stages")
    );
}

#[test]
fn policy_parameter_rules() {
    use voi_solvers::{build, PolicyId, SolveOptions};
    let tp = voi::NcsProblem::new(&voi::preset("paper").unwrap())
        .unwrap()
        .trigger;
    let opts = SolveOptions::default();
    let name_of = |e: voi_solvers::SolverError| match e {
        voi_solvers::SolverError::Core(Error::InvalidParameter { name, .. }) => name,
        other => panic!("{other}"),
    };
    let voip = PolicyId::parse("voip", 1, 0).unwrap();
    assert!(voip.needs_theta());
    assert_eq!(
        name_of(build(&tp, voip, f64::NAN, &opts).unwrap_err()),
        "theta"
    );
    for (period, offset, bad) in [(0, 0, "period"), (3, 3, "offset")] {
        let id = PolicyId::parse("periodic", period, offset).unwrap();
        assert!(!id.needs_theta());
        assert_eq!(name_of(build(&tp, id, 0.0, &opts).unwrap_err()), bad);
    }
    let e = PolicyId::parse("bogus", 1, 0).unwrap_err().to_string();
    assert!(e.contains("unknown policy; allowed: optimal, voip"), "{e}");
    // Every policy parses back from its name, and the names are distinct.
    let all = PolicyId::all(2, 1);
    for &id in &all {
        assert_eq!(PolicyId::parse(id.name(), 2, 1).unwrap(), id);
        assert_eq!(all.iter().filter(|o| o.name() == id.name()).count(), 1);
    }
}
