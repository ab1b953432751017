//! The QP solver's normalized entering rule ([`colift::qp::Entering::Normalized`]) and its
//! cold starts ([`colift::qp::ColdStart`]) against the defaults on every fig5 QP solved
//! cold: the same first input, the KKT conditions to 1e-9, fewer iterations on the run's
//! first step.

use super::support::fig5_states;
use colift::control::{Controller, InputBounds, Mpc, MpcSettings, StepStatus};
use colift::lti::c2d;
use colift::model::{paper_linear, Params, StateLayout};
use colift::qp::Entering;

#[test]
fn the_normalized_rule_solves_every_fig5_qp_cold_as_the_default_in_fewer_first_iterations() {
    let states = fig5_states();
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let mut settings = MpcSettings::study(StateLayout::new(2), 1.0);
    settings.qp.cold_start = colift::qp::ColdStart::Empty;
    let build = || Mpc::new("mpc", &sys, &InputBounds::study(2), settings.clone()).unwrap();
    let (mut plain, mut normalized) = (build(), build());
    normalized.set_entering(Entering::Normalized);
    let (mut up, mut un) = ([0.0; 2], [0.0; 2]);
    let (mut du, mut kkt, mut first) = (0.0f64, 0.0f64, (0, 0));
    for (k, (x, r)) in states.iter().enumerate() {
        plain.reset();
        normalized.reset();
        let ip = plain.step(x, r, &mut up);
        let inn = normalized.step(x, r, &mut un);
        assert_eq!(ip.status, StepStatus::Solved, "step {k}");
        assert_eq!(inn.status, StepStatus::Solved, "step {k}");
        du = du.max((up[0] - un[0]).abs()).max((up[1] - un[1]).abs());
        let (z, l) = normalized.last_solution(x, r);
        kkt = kkt.max(normalized.qp(x, r).kkt(&z, &l).max());
        if k == 0 {
            first = (ip.iterations, inn.iterations);
        }
    }
    // Measured (`cargo bench --bench steps -- iterations normalized`): the first step 28 -> 22.
    assert!(du <= 1e-8, "U0 differs by {du:e}");
    assert!(kkt <= 1e-9, "KKT residual {kkt:e}");
    assert!(
        first.1 < first.0,
        "first step {} against {}",
        first.1,
        first.0
    );
}

/// `ColdStart::Bulk` (two rows entering together) against `ColdStart::Empty` on the 250 fig5
/// QPs, each solved cold, under both entering rules: the same status, `U_0` to 1e-9 N, the
/// same bounds of every multiplier (the same active set), KKT residuals to 1e-9, and on the
/// run's first step fewer iterations (measured, `cargo test --release --test it cold_start --
/// --nocapture`: 28 -> 18, normalized 22 -> 16); also warm in run order (the run's worst step
/// is its first).
#[test]
fn the_bulk_cold_start_solves_every_fig5_qp_as_the_empty_start_in_fewer_first_iterations() {
    use colift::qp::ColdStart;
    let states = fig5_states();
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    for rule in [Entering::MostViolated, Entering::Normalized] {
        let build = |c: ColdStart| {
            let mut settings = MpcSettings::study(StateLayout::new(2), 1.0);
            settings.qp.cold_start = c;
            let mut m = Mpc::new("mpc", &sys, &InputBounds::study(2), settings).unwrap();
            m.set_entering(rule);
            m
        };
        let (mut empty, mut bulk) = (build(ColdStart::Empty), build(ColdStart::Bulk));
        let (mut ue, mut ub) = ([0.0; 2], [0.0; 2]);
        let (mut du, mut kkt, mut sums, mut first) = (0.0f64, 0.0f64, (0, 0), (0, 0));
        for (k, (x, r)) in states.iter().enumerate() {
            empty.reset();
            bulk.reset();
            let ie = empty.step(x, r, &mut ue);
            let ib = bulk.step(x, r, &mut ub);
            assert_eq!(ie.status, StepStatus::Solved, "{rule:?} step {k}");
            assert_eq!(ib.status, StepStatus::Solved, "{rule:?} step {k}");
            du = du.max((ue[0] - ub[0]).abs()).max((ue[1] - ub[1]).abs());
            let (z, l) = bulk.last_solution(x, r);
            kkt = kkt.max(bulk.qp(x, r).kkt(&z, &l).max());
            let (le, lb) = (empty.last_solution(x, r).1, l);
            for i in 0..le.len() {
                // The same active set: each multiplier at 0, at its weight or between, alike.
                let w = bulk.qp(x, r).row_weight[i];
                let at = |v: f64| (v > 1e-9, v < w - 1e-9);
                assert_eq!(
                    at(le[i]),
                    at(lb[i]),
                    "{rule:?} step {k} row {i}: {} {}",
                    le[i],
                    lb[i]
                );
            }
            sums = (sums.0 + ie.iterations, sums.1 + ib.iterations);
            if k == 0 {
                first = (ie.iterations, ib.iterations);
            }
        }
        let (mut we, mut wb) = (build(ColdStart::Empty), build(ColdStart::Bulk));
        let (mut worst_e, mut worst_b) = (0, 0);
        for (x, r) in &states {
            worst_e = worst_e.max(we.step(x, r, &mut ue).iterations);
            worst_b = worst_b.max(wb.step(x, r, &mut ub).iterations);
        }
        eprintln!(
            "{rule:?}: U0 {du:e} N, KKT {kkt:e}; cold: first step {} -> {}, sum {} -> {}; warm run worst {worst_e} -> {worst_b}",
            first.0, first.1, sums.0, sums.1
        );
        assert!(du <= 1e-9, "{rule:?}: U0 differs by {du:e}");
        assert!(kkt <= 1e-9, "{rule:?}: KKT residual {kkt:e}");
        assert!(
            first.1 < first.0,
            "{rule:?}: first step {} against {}",
            first.1,
            first.0
        );
        assert!(
            worst_b < worst_e,
            "{rule:?}: worst warm {worst_b} against {worst_e}"
        );
    }
}
