//! The front door of a solve (`voi_solvers::report`): the checks of
//! `plan` refuse what they must before a grid is built, and `report`
//! returns the numbers of the pipeline it stands in front of (`compare`,
//! `best_period`, `discretisation_error`, the stationary solver) with its
//! quality report.

use voi::problem::TriggerSpec;
use voi_solvers::report::{Mode, LARGER_BOX};
use voi_solvers::{
    best_period, compare, discretisation_error, dp, plan, report, stationary, Model, PolicyId,
    ReportOptions, SolveParams, SolverError,
};

fn scalar(stages: i64) -> Model {
    Model::Abstract(
        TriggerSpec {
            a: vec![vec![1.0]],
            w: vec![vec![1.0]],
            m: vec![vec![1.0]],
            stages,
            eta0_cov: None,
        }
        .check()
        .unwrap(),
    )
}

fn params(grid: usize) -> SolveParams {
    SolveParams {
        grid,
        ..SolveParams::default()
    }
}

fn finite() -> Mode {
    Mode::FiniteHorizon { box_check: true }
}

#[test]
fn plan_refuses_a_delay_beyond_the_horizon_and_a_bad_theta() {
    let sys = voi::preset("paper").unwrap();
    let late = sys.with_delay(sys.horizon() + 1);
    let model = Model::Plant(voi::NcsProblem::new(&late).unwrap());
    let err = plan(&model, &[0.1], params(33), None, None, finite()).unwrap_err();
    assert_eq!(
        err,
        SolverError::DelayExceedsHorizon {
            delay: sys.horizon() + 1,
            horizon: sys.horizon()
        }
    );
    assert!(err.is_input_error());
    let ok = scalar(20);
    for bad in [vec![], vec![0.1, f64::NAN]] {
        let e = plan(&ok, &bad, params(33), None, None, finite()).unwrap_err();
        assert!(e.is_input_error(), "{e}");
    }
}

#[test]
fn plan_finds_the_grids_dimension_and_defaults() {
    // A 2-D problem whose second coordinate no stage weight sees (A
    // diagonal, M = diag(1, 0)): the grids are 1-D (MODEL.md §5b).
    let tp = TriggerSpec {
        a: vec![vec![0.9, 0.0], vec![0.0, 0.5]],
        w: vec![vec![1.0, 0.0], vec![0.0, 1.0]],
        m: vec![vec![1.0, 0.0], vec![0.0, 0.0]],
        stages: 20,
        eta0_cov: None,
    }
    .check()
    .unwrap();
    let model = Model::Abstract(tp);
    let p = plan(&model, &[0.5, 2.0], params(0), None, None, finite()).unwrap();
    assert_eq!((p.grid_dim, p.reduced_to), (1, Some(1)));
    assert_eq!(p.opts.grid(), dp::default_grid(1));
    assert_eq!(p.nodes(), p.opts.grid() as u64);
    assert_eq!(p.stages, 20);
    // The stationary solver has one stage and no reduction.
    let s = plan(&scalar(20), &[0.5], params(0), None, None, Mode::Stationary).unwrap();
    assert_eq!((s.stages, s.grid_dim, s.reduced_to), (1, 1, None));
}

#[test]
fn plan_memory_refuses_exactly_beyond_the_limit() {
    let p = plan(&scalar(50), &[0.5], params(33), None, None, finite()).unwrap();
    let needed = p.check_memory(0).unwrap();
    assert!(needed > 0);
    let at = |limit: u64| {
        let q = plan(
            &scalar(50),
            &[0.5],
            SolveParams {
                max_memory: limit,
                ..params(33)
            },
            None,
            None,
            finite(),
        )
        .unwrap();
        q.check_memory(1000)
    };
    assert_eq!(at(needed + 1000).unwrap(), needed + 1000);
    assert!(matches!(
        at(needed + 999),
        Err(SolverError::MemoryLimit { .. })
    ));
}

#[test]
fn report_returns_the_pipelines_numbers_with_an_exact_box_on_a_definite_problem() {
    let model = scalar(40);
    let theta = 2.0;
    let p = plan(&model, &[theta], params(65), None, None, finite()).unwrap();
    let ropts = ReportOptions {
        periods: vec![3],
        max_period: 8,
        box_tolerance: None,
        tuned: false,
        fitted: false,
        extra: Vec::new(),
    };
    let r = report(&model, theta, &ropts, &p.opts, None).unwrap();
    let t = model.target();
    let ids = [
        PolicyId::Optimal,
        PolicyId::Voip,
        PolicyId::Aoi,
        PolicyId::AgeOptimal,
        PolicyId::periodic(3),
    ];
    let cmp = compare(&t, theta, &ids, &p.opts).unwrap();
    for id in ids {
        assert_eq!(
            r.metrics(id).unwrap(),
            cmp.metrics(id).unwrap(),
            "{}",
            id.label()
        );
    }
    let (bp, bm) = best_period(&t, theta, 8).unwrap().unwrap();
    assert_eq!((r.best_period.0, r.best_period.1), (bp, bm));
    let d = discretisation_error(&t, theta, &p.opts, r.backward_cost).unwrap();
    assert_eq!(r.discretisation, d);
    assert_eq!(r.backward_cost, cmp.backward_cost(&t).unwrap());
    // Definite weight: the box is exact, nothing else is reported.
    let json = serde_json::to_value(&r.boxes).unwrap();
    assert_eq!(json.as_object().unwrap().len(), 1, "{json}");
    assert!(r.boxes.model.starts_with("exact"), "{}", r.boxes.model);
    // No policy beats the optimum beyond the resolution, so no warning.
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    // The gap is (cost − optimum)/optimum of the same numbers.
    let voip = r.metrics(PolicyId::Voip).unwrap();
    let o = cmp.optimal_cost().unwrap();
    assert_eq!(r.gap(&voip), (voip.total_cost - o) / o);
    // A policy the report did not value is an error, not a panic.
    assert!(r.metrics(PolicyId::Never).is_err());
}

#[test]
fn report_measures_singular_boxes_and_refuses_beyond_the_box_tolerance() {
    // The double integrator's stage weights are singular (docs/singular.md).
    let ncs = voi::NcsProblem::new(&voi::preset("double_integrator").unwrap()).unwrap();
    let model = Model::Plant(ncs);
    let theta = 0.5;
    let p = plan(&model, &[theta], params(33), None, Some(0.0), finite()).unwrap();
    let mut ropts = ReportOptions {
        periods: vec![],
        max_period: 4,
        box_tolerance: None,
        tuned: false,
        fitted: false,
        extra: Vec::new(),
    };
    let r = report(&model, theta, &ropts, &p.opts, None).unwrap();
    let b = &r.boxes;
    assert!(b.singular_stages.unwrap() > 0);
    let larger = b.larger_box.unwrap();
    assert_eq!(larger.scale, LARGER_BOX);
    assert!(larger.grid > p.opts.grid(), "same spacing, wider box");
    assert_eq!(larger.change, (larger.optimal_cost - r.backward_cost).abs());
    assert!(b.mass_leaving.unwrap() >= 0.0 && b.value_bound.unwrap() >= 0.0);
    // The refusal: any positive change beyond a tolerance below it.
    let worst = larger.change.max(b.value_bound.unwrap());
    assert!(worst > 0.0);
    ropts.box_tolerance = Some(0.5 * worst / r.backward_cost.abs());
    let e = report(&model, theta, &ropts, &p.opts, None).unwrap_err();
    assert!(
        matches!(e, SolverError::BoxTolerance { worst: w, .. } if w == worst),
        "{e}"
    );
    assert!(e.is_input_error());
    ropts.box_tolerance = Some(2.0 * worst / r.backward_cost.abs());
    assert!(report(&model, theta, &ropts, &p.opts, None).is_ok());
}

#[test]
fn stationary_report_adds_the_plants_constant() {
    let model = scalar(10);
    let opts = SolveParams::default().check().unwrap();
    let r = model.solve_stationary(0.5, &opts).unwrap();
    let tp = model.stationary_problem().unwrap().0;
    let direct = stationary::solve_stationary(&tp, 0.5, &opts, 1e-9, 200_000).unwrap();
    assert_eq!(r.average_cost, direct.average_cost);
    assert!(r.lower <= r.average_cost && r.average_cost <= r.upper);
    // A plant: the constant of its stationary reduction is added.
    let sys = voi::preset("paper").unwrap();
    let plant = Model::Plant(voi::NcsProblem::new(&sys).unwrap());
    let (tp, c) = plant.stationary_problem().unwrap();
    let red = voi::problem::stationary_reduction(&sys).unwrap();
    assert_eq!(c, red.constant);
    let r = plant.solve_stationary(0.5, &opts).unwrap();
    let direct = stationary::solve_stationary(&tp, 0.5, &opts, 1e-9, 200_000).unwrap();
    assert_eq!(r.average_cost, direct.average_cost + c);
    assert!(c > 0.0);
}

#[test]
fn the_observer_is_told_of_every_stage_with_its_decision_tables_share() {
    use std::sync::{Arc, Mutex};
    // A 2-D definite problem: one backward pass of K stages.
    let model = Model::Abstract(
        TriggerSpec {
            a: vec![vec![1.0, 0.1], vec![0.0, 0.9]],
            w: vec![vec![1.0, 0.0], vec![0.0, 0.5]],
            m: vec![vec![1.0, 0.2], vec![0.2, 0.6]],
            stages: 8,
            eta0_cov: None,
        }
        .check()
        .unwrap(),
    );
    let seen: Arc<Mutex<Vec<dp::StageEvent>>> = Arc::default();
    let s = seen.clone();
    let observer = dp::Observer::new(move |e| s.lock().unwrap().push(*e));
    let opts = params(33).check().unwrap();
    let ropts = ReportOptions {
        max_period: 2,
        ..Default::default()
    };
    let r = report(&model, 1.5, &ropts, &opts, Some(observer)).unwrap();
    let events = seen.lock().unwrap().clone();
    // Only the optimum's solve is observed (not the coarse-grid estimate).
    let sol = r.solution();
    let k = sol.stages();
    assert_eq!(events.len(), k);
    for (i, e) in events.iter().enumerate() {
        assert_eq!((e.stage, e.done, e.total), (k - 1 - i, i + 1, k));
        let t = sol.stage_tables(e.stage);
        assert_eq!(e.nodes, t.decision.len());
        let sends = t.decision.iter().filter(|&&d| d == 1).count();
        assert_eq!(
            e.send_share,
            sends as f64 / e.nodes as f64,
            "stage {}",
            e.stage
        );
    }
    assert!(events.windows(2).all(|w| w[0].elapsed <= w[1].elapsed));
    // Observing does not change a number.
    let plain = report(&model, 1.5, &ropts, &opts, None).unwrap();
    assert_eq!(plain.optimal_cost(), r.optimal_cost());
}

#[test]
fn summary_keys_derive_from_every_policys_name() {
    // A lossy scalar problem with the tuned proxy: every policy of the
    // report appears under keys made from its name, with its own figures.
    let model = scalar(30).with_loss(0.2).unwrap().into_owned();
    let ropts = ReportOptions {
        periods: vec![2],
        max_period: 6,
        box_tolerance: None,
        tuned: true,
        fitted: false,
        extra: Vec::new(),
    };
    let opts = params(33).check().unwrap();
    let r = report(&model, 1.0, &ropts, &opts, None).unwrap();
    let f = r.keyed_figures();
    let num = |k: &str| {
        f.get(k)
            .and_then(|v| v.as_f64())
            .unwrap_or_else(|| panic!("{k}"))
    };
    let o = r.optimal_cost();
    let mut named = 0;
    for c in &r.comparison.results {
        if matches!(c.policy, PolicyId::Periodic { .. }) {
            assert!(!f.contains_key("periodic_cost"));
            continue;
        }
        let n = c.policy.name();
        assert_eq!(num(&format!("{n}_cost")), c.metrics.total_cost, "{n}");
        assert_eq!(num(&format!("{n}_rate")), c.metrics.rate, "{n}");
        assert_eq!(num(&format!("{n}_mse")), c.metrics.mse, "{n}");
        if c.policy != PolicyId::Optimal {
            assert_eq!(
                num(&format!("gap_{n}")),
                (c.metrics.total_cost - o) / o,
                "{n}"
            );
        }
        named += 1;
    }
    // optimal, voip, aoi, age_optimal, voip_tuned, voip_loss_aware.
    assert_eq!(named, 6);
    assert!(!f.contains_key("gap_optimal"));
    assert_eq!(num("periodic_best_cost"), r.best_period.1.total_cost);
    assert_eq!(num("periodic_best_period"), r.best_period.0 as f64);
    let t = r
        .comparison
        .get(PolicyId::VoipTuned)
        .unwrap()
        .tuned
        .unwrap();
    assert_eq!(num("voip_tuned_threshold"), t.threshold);
    assert!(f["voip_tuned_search"]["valuations"].as_u64().unwrap() > 0);
}

/// The report's options are checked before any work: the default is a
/// valid search (it used to be max_period = 0, refused only after the
/// whole comparison had been solved), and a bad option is refused before
/// the optimum's first stage (an observer counts the stages it sees).
#[test]
fn report_options_are_checked_before_the_solve() {
    assert_eq!(
        ReportOptions::default().max_period,
        voi_solvers::DEFAULT_MAX_PERIOD
    );
    assert!(ReportOptions::default().check().is_ok());
    let model = scalar(20);
    let p = plan(&model, &[0.5], params(33), None, None, finite()).unwrap();
    let seen = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let observer = {
        let seen = seen.clone();
        dp::Observer::new(move |_| {
            seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
    };
    let bad = [
        ReportOptions {
            max_period: 0,
            ..ReportOptions::default()
        },
        ReportOptions {
            periods: vec![3, 0],
            ..ReportOptions::default()
        },
        ReportOptions {
            box_tolerance: Some(f64::NAN),
            ..ReportOptions::default()
        },
    ];
    for ropts in &bad {
        let e = report(&model, 0.5, ropts, &p.opts, Some(observer.clone())).unwrap_err();
        assert!(
            matches!(e, SolverError::Core(voi::Error::InvalidParameter { .. })),
            "{e}"
        );
    }
    assert_eq!(
        seen.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "a stage was solved"
    );
    // The default runs, and the observer does see the solve.
    report(
        &model,
        0.5,
        &ReportOptions::default(),
        &p.opts,
        Some(observer),
    )
    .unwrap();
    assert!(seen.load(std::sync::atomic::Ordering::Relaxed) > 0);
}
