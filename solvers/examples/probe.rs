fn main() {
    let ncs = voi::NcsProblem::new(&voi::preset("paper").unwrap()).unwrap();
    let tp = &ncs.trigger;
    for k in [0usize, 100, 140, 146, 148] {
        println!("M_{k} = {:?}", voi::linalg::to_rows(tp.m(k)));
    }
    for grid in [129usize, 257, 513] {
        for theta in [0.06, 0.3] {
            let mut opts = voi_solvers::SolveOptions::default();
            opts.grid = grid;
            let p = voi_solvers::dp::prepare(tp, theta, &opts).unwrap();
            let voip = voi::policy::Voip::new(tp, theta).unwrap();
            let t0 = std::time::Instant::now();
            let sol = voi_solvers::solve(tp, theta, &opts).unwrap();
            let t1 = t0.elapsed();
            let ev = voi_solvers::evaluate(tp, theta, &sol.policy(), &opts).unwrap();
            let evp = voi_solvers::evaluate(tp, theta, &voip, &opts).unwrap();
            let m = ncs.metrics(theta, ev.cost, ev.sends, ev.mse_part);
            let mp = ncs.metrics(theta, evp.cost, evp.sends, evp.mse_part);
            println!("grid {grid} theta {theta}: half {:?} h {:?} taps {} solve {:?} | opt psi {:.6} rate {:.5} mse {:.6} | voip psi {:.6} rate {:.5} mse {:.6}", p.grids[0].grid.half, p.grids[0].grid.h, p.grids[0].blur.taps(), t1, m.total_cost, m.rate, m.mse, mp.total_cost, mp.rate, mp.mse);
        }
    }
}
