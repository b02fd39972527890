//! The exact DP under acknowledged i.i.d. packet loss (docs/channel.md):
//! closed forms, the lossless limit, optimality, and agreement with a Monte
//! Carlo run on the lossy channel of the simulator within three standard
//! errors.

use crate::common;
use crate::common::{assert_dp_matches_mc, entries, scalar_system};
use std::sync::atomic::AtomicBool;
use voi::linalg::{trace_prod, Matrix};
use voi::montecarlo::{run_with_channel, Channel, Loss, McConfig};
use voi::policy::{Aoi, Periodic, Voip};
use voi::{NcsProblem, TriggerProblem};
use voi_solvers::{age, dp, SolveOptions};

fn lossy(ncs: &NcsProblem, p: f64) -> NcsProblem {
    ncs.with_loss(p).unwrap()
}

/// Always sending (θ < 0) under loss p, by a forward covariance recursion
/// independent of the solver's backward tails: C_0 = Cov(η_0),
/// C_{k+1} = p A C_k A' + W (a failed send keeps the error), and
/// E Σ_k [θ + p η_k'M_kη_k], E Σ_k p η_k'Eη_k.
fn always_send(tp: &TriggerProblem, theta: f64) -> (f64, f64) {
    let p = tp.loss();
    let mut c: Matrix = tp.eta0_cov().clone();
    let (mut cost, mut mse) = (0.0, 0.0);
    for k in 0..tp.stages() {
        cost += theta + p * trace_prod(tp.m(k), &c);
        mse += p * trace_prod(tp.mse_weight(), &c);
        c = (tp.a() * &c * tp.a().transpose()) * faer::Scale(p) + tp.w();
    }
    (cost, mse)
}

#[test]
fn always_sending_under_loss_matches_the_covariance_recursion() {
    let paper = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let scalar = NcsProblem::new(&scalar_system()).unwrap();
    for (ncs, p) in [(&paper, 0.3), (&scalar, 0.5), (&paper, 0.05)] {
        let tp = ncs.trigger.with_loss(p).unwrap();
        let theta = -0.2;
        let (cost, mse) = always_send(&tp, theta);
        let opts = SolveOptions::default();
        let sol = dp::solve(&tp, theta, &opts).unwrap();
        let tol = 1e-9 * cost.abs();
        assert!(
            (sol.expected_cost - cost).abs() <= tol,
            "p {p}: solve {} vs closed form {cost}",
            sol.expected_cost
        );
        let voip = Voip::new(&tp, theta).unwrap();
        let ev = voi_solvers::evaluate(&tp, theta, &voip, &opts).unwrap();
        assert!((ev.cost - cost).abs() <= tol, "voip {} vs {cost}", ev.cost);
        assert!(
            (ev.mse_part - mse).abs() <= 1e-9 * mse.abs(),
            "mse {} vs {mse}",
            ev.mse_part
        );
        assert!((ev.sends - tp.stages() as f64).abs() <= 1e-9 * tp.stages() as f64);
    }
}

#[test]
fn a_vanishing_loss_gives_the_lossless_solution() {
    // The lossy recursion (quadratic tails, two projections) is a different
    // code path from the lossless one; as p → 0 it must converge to it
    // with a finite slope: J(p) = J(0) + p J'(0) + O(p²). Any offset ε
    // between the two paths would show as a difference quotient ε/p that
    // changes a hundredfold between p = 1e-6 and p = 1e-8, so the
    // quotients must agree with each other, not just be small (measured:
    // to about 1e-6 of the slope; asserted to 2e-5).
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let opts = SolveOptions::default();
    let theta = 0.3;
    let exact = dp::solve(&ncs.trigger, theta, &opts).unwrap();
    let voip0 = voi_solvers::evaluate(
        &ncs.trigger,
        theta,
        &Voip::new(&ncs.trigger, theta).unwrap(),
        &opts,
    )
    .unwrap();
    let quotients = |p: f64| {
        let tp = ncs.trigger.with_loss(p).unwrap();
        let sol = dp::solve(&tp, theta, &opts).unwrap();
        let ev = voi_solvers::evaluate(&tp, theta, &Voip::new(&tp, theta).unwrap(), &opts).unwrap();
        [
            (sol.expected_cost - exact.expected_cost) / p,
            (ev.cost - voip0.cost) / p,
            (ev.sends - voip0.sends) / p,
            (ev.mse_part - voip0.mse_part) / p,
        ]
    };
    let (q6, q8) = (quotients(1e-6), quotients(1e-8));
    eprintln!("difference quotients at p = 1e-6: {q6:?}, at 1e-8: {q8:?}");
    let names = ["optimal cost", "voip cost", "voip sends", "voip mse"];
    for i in 0..4 {
        let scale = q6[i].abs().max(q8[i].abs()).max(1.0);
        assert!(
            (q6[i] - q8[i]).abs() <= 2e-5 * scale,
            "{}: dJ/dp {} at p = 1e-6 but {} at 1e-8",
            names[i],
            q6[i],
            q8[i]
        );
    }
    // Losing packets costs: the optimum's slope is positive.
    assert!(q6[0] > 0.0, "optimal slope {}", q6[0]);
}

#[test]
fn under_loss_the_optimum_beats_every_policy_and_loss_costs() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let opts = SolveOptions::default();
    let theta = 0.3;
    let mut last = dp::solve(&ncs.trigger, theta, &opts).unwrap().expected_cost;
    for p in [0.1, 0.3, 0.5] {
        let tp = ncs.trigger.with_loss(p).unwrap();
        let opt = dp::solve(&tp, theta, &opts).unwrap().expected_cost;
        // More loss never helps.
        assert!(opt >= last, "p {p}: {opt} < {last}");
        last = opt;
        let (age_ev, _) = age::age_optimal(&tp, theta).unwrap();
        let voip = Voip::new(&tp, theta).unwrap();
        let aoi = Aoi::new(&tp, theta).unwrap();
        let per = Periodic::new(3, 0).unwrap();
        let voip_c = voi_solvers::evaluate(&tp, theta, &voip, &opts)
            .unwrap()
            .cost;
        let aoi_c = voi_solvers::evaluate(&tp, theta, &aoi, &opts).unwrap().cost;
        let per_c = voi_solvers::evaluate(&tp, theta, &per, &opts).unwrap().cost;
        for (name, c) in [("voip", voip_c), ("age-optimal", age_ev.cost)] {
            assert!(opt <= c * (1.0 + 1e-6), "p {p}: optimal {opt} > {name} {c}");
        }
        for (name, c) in [("aoi", aoi_c), ("periodic", per_c)] {
            assert!(
                age_ev.cost <= c * (1.0 + 1e-12),
                "p {p}: age-optimal {} > {name} {c}",
                age_ev.cost
            );
        }
    }
}

fn check(ncs: &NcsProblem, p: f64, theta: f64, trials: usize, seed: u64) {
    let lossy = lossy(ncs, p);
    // Every named policy on the lossy channel: the paper's proxy and the
    // loss-aware one, too.
    let mut ids = common::FIVE.to_vec();
    ids.push(voi_solvers::PolicyId::VoipLossAware);
    let cmp = voi_solvers::compare(
        &voi_solvers::Target::Plant(&lossy),
        theta,
        &ids,
        &voi_solvers::SolveOptions::default(),
    )
    .unwrap();
    let channel = Channel {
        delay: vec![(ncs.system.delay(), 1.0)],
        loss: Loss::Bernoulli(p),
        acks: true,
    };
    let mc = run_with_channel(
        &lossy,
        &entries(&cmp),
        &McConfig {
            trials,
            seed,
            trace_trial: None,
        },
        &channel,
        &AtomicBool::new(false),
    )
    .unwrap();
    assert_dp_matches_mc(&cmp, &mc.reports, &format!("p {p}"));
}

#[test]
fn paper_preset_lossy_dp_matches_monte_carlo_with_acks() {
    let ncs = NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    check(&ncs, 0.3, 0.3, 2000, 21);
    check(&ncs, 0.1, 0.06, 2000, 22);
}

#[test]
fn scalar_lossy_dp_matches_monte_carlo_with_acks() {
    let ncs = NcsProblem::new(&scalar_system()).unwrap();
    check(&ncs, 0.4, 1.0, 4000, 23);
}

/// A loss of 1e-300 changes no number beyond rounding, but it sends the
/// solve down the lossy path, which has none of the lossless path's
/// shortcuts (no skipped nodes, no support-restricted or folded blur, no
/// halved crossing search): the two must agree, in 1, 2 and 3 dimensions.
#[test]
fn the_lossless_shortcuts_agree_with_the_plain_recursion() {
    let three = voi::config::parse_system(include_str!("../benches/three_dim.toml")).unwrap();
    let cases = [
        (NcsProblem::new(&scalar_system()).unwrap(), 1.0, 65),
        (
            NcsProblem::new(&voi::preset("paper").unwrap()).unwrap(),
            0.3,
            65,
        ),
        (NcsProblem::new(&three).unwrap(), 0.3, 17),
    ];
    for (ncs, theta, grid) in cases {
        let opts = SolveOptions::on_grid(grid).unwrap();
        let fast = dp::solve(&ncs.trigger, theta, &opts).unwrap();
        let plain = dp::solve(&ncs.trigger.with_loss(1e-300).unwrap(), theta, &opts).unwrap();
        let n = ncs.trigger.n();
        let rel = (fast.expected_cost - plain.expected_cost).abs() / plain.expected_cost;
        assert!(
            rel < 1e-12,
            "n = {n}: {} vs {}",
            fast.expected_cost,
            plain.expected_cost
        );
        for k in [0, fast.stages() / 2] {
            let (a, b) = (&fast.g[k], &plain.g[k]);
            let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = a
                .iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(
                err <= 1e-12 * scale,
                "n = {n}, stage {k}: G differs by {err:e} of {scale}"
            );
        }
    }
}
