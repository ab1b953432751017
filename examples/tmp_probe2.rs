use colift::control::{Controller, InputBounds, Mpc, MpcSettings};
use colift::lti::c2d;
use colift::model::{paper_linear, Params};
fn main() {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let mut m = Mpc::new(
        "mpc",
        &sys,
        &InputBounds::study(2),
        MpcSettings::study(5, 1.0),
    )
    .unwrap();
    let mut u = [0.0; 2];
    let x = [0.0, 0., 0., 0., 0., 0., 4.5, 3.5, 0., 0.];
    let r = [0.0, 0., 0., 0., 0., 0., 2., 2., 0., 0.];
    let mut best = u64::MAX;
    for _ in 0..2000 {
        m.reset();
        let t = std::time::Instant::now();
        std::hint::black_box(m.step(&x, &r, &mut u));
        best = best.min(t.elapsed().as_nanos() as u64);
    }
    println!("best {best}");
}
