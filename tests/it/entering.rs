//! The QP solver's normalized entering rule ([`colift::qp::Entering::Normalized`]) against
//! the default on every fig5 QP solved cold: the same first input to 1e-8 N, the KKT
//! conditions to 1e-9, fewer iterations on the run's first step.

use colift::control::{Controller, InputBounds, Mpc, MpcSettings, StepStatus};
use colift::lti::c2d;
use colift::model::{paper_linear, Params, StateLayout};
use colift::qp::Entering;
use colift::scenario::{builtin, PlantKind};

#[test]
fn the_normalized_rule_solves_every_fig5_qp_cold_as_the_default_in_fewer_first_iterations() {
    let mut sc = builtin("fig5").unwrap();
    sc.plant = PlantKind::Discrete;
    let states: Vec<(Vec<f64>, Vec<f64>)> = sc.execute().unwrap()[0]
        .1
        .samples
        .iter()
        .map(|s| (s.x.clone(), s.x_ref.clone()))
        .collect();
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let settings = MpcSettings::study(StateLayout::new(2), 1.0);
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
