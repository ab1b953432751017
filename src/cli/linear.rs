//! `colift model` and `colift lqr`: the study's linear model and its LQR, printed for a
//! person (rounded, aligned) or with `--json` at full precision for MATLAB or
//! python-control (every number in serde_json's shortest round-trip form, so it reads back
//! to the same `f64`; matrices as arrays of rows: `jsondecode` in MATLAB and `numpy.array`
//! in Python give the matrix).

use super::{input, internal, Failure};
use colift::control::dlqr;
use colift::lti::{c2d, UncontrollableMode};
use colift::model::{paper_linear, Params, StateLayout};
use colift::Real;
use nalgebra::{Complex, DMatrix};
use serde::Serialize;

/// `value` as pretty JSON on stdout; a reader that closed the pipe (`| head`) ends it quietly.
fn print_json(value: &impl Serialize) -> Result<(), Failure> {
    use std::io::Write;
    let text = serde_json::to_string_pretty(value).map_err(internal)?;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(internal(e)),
        _ => Ok(()),
    }
}

/// A matrix as its rows.
fn rows(m: &DMatrix<Real>) -> Vec<Vec<Real>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// A complex number as `{ "re": .., "im": .. }`.
#[derive(Serialize)]
struct Cplx {
    re: Real,
    im: Real,
}

impl From<&Complex<Real>> for Cplx {
    fn from(c: &Complex<Real>) -> Self {
        Cplx { re: c.re, im: c.im }
    }
}

fn cplx(v: &[Complex<Real>]) -> Vec<Cplx> {
    v.iter().map(Cplx::from).collect()
}

/// An uncontrollable mode in the JSON form.
#[derive(Serialize)]
struct ModeJson {
    eigenvalue: Cplx,
    multiplicity: usize,
    /// `Re l < 0` (continuous) or `|l| < 1` (discrete).
    stable: bool,
    /// `w` with `w^H [A - l I, B] = 0`, by state.
    direction: Vec<Cplx>,
    /// The states whose entries of `w` are at least a third of the largest, largest first.
    dominant_states: Vec<String>,
    /// `sigma_min([A - l I, B]) / max(1, sigma_max([A, B]))`.
    residual: Real,
}

/// The states that dominate `w`: entries of at least a third of the largest, largest first.
fn dominant(w: &[Complex<Real>], names: &[String]) -> Vec<(String, Complex<Real>)> {
    let big = w.iter().map(|v| v.norm()).fold(0.0, Real::max);
    let mut d: Vec<(String, Complex<Real>)> = w
        .iter()
        .zip(names)
        .filter(|(v, _)| v.norm() >= big / 3.0)
        .map(|(v, n)| (n.clone(), *v))
        .collect();
    d.sort_by(|x, y| y.1.norm().total_cmp(&x.1.norm()));
    d
}

fn mode_json(m: &UncontrollableMode, names: &[String], stable: bool) -> ModeJson {
    ModeJson {
        eigenvalue: (&m.eigenvalue).into(),
        multiplicity: m.multiplicity,
        stable,
        direction: cplx(&m.direction),
        dominant_states: dominant(&m.direction, names)
            .into_iter()
            .map(|d| d.0)
            .collect(),
        residual: m.residual,
    }
}

#[derive(Serialize)]
struct ModelJson {
    model: &'static str,
    states: Vec<String>,
    inputs: Vec<String>,
    ts: Real,
    a_sys: Vec<Vec<Real>>,
    b_sys: Vec<Vec<Real>>,
    a_d: Vec<Vec<Real>>,
    b_d: Vec<Vec<Real>>,
    eigenvalues_sys: Vec<Cplx>,
    eigenvalues_d: Vec<Cplx>,
    controllability_rank: usize,
    uncontrollable_modes_sys: Vec<ModeJson>,
    uncontrollable_modes_d: Vec<ModeJson>,
    /// Every uncontrollable mode stable, in both models.
    stabilizable: bool,
}

fn matrix(name: &str, m: &DMatrix<Real>) -> String {
    let mut s = format!("{name} ({}x{}):\n", m.nrows(), m.ncols());
    for row in m.row_iter() {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>11.5}")).collect();
        s.push_str(&format!("  {}\n", cells.join(" ")));
    }
    s
}

fn complex(c: &Complex<Real>) -> String {
    format!(
        "{:>10.6} {} {:.6}i   |.| = {:.6}",
        c.re,
        if c.im < 0.0 { '-' } else { '+' },
        c.im.abs(),
        c.norm()
    )
}

/// A complex number short: `-0.25 + 3.8756i`, `0.95`.
fn short(c: &Complex<Real>) -> String {
    if c.im.abs() < 1e-12 {
        format!("{:.4}", c.re)
    } else {
        format!(
            "{:.4} {} {:.4}i",
            c.re,
            if c.im < 0.0 { '-' } else { '+' },
            c.im.abs()
        )
    }
}

/// The uncontrollable modes for a person: one line per mode, a complex pair once.
fn describe_modes(
    modes: &[UncontrollableMode],
    names: &[String],
    stable: impl Fn(&Complex<Real>) -> bool,
    stable_rule: &str,
) -> String {
    let mut s = String::new();
    for m in modes.iter().filter(|m| m.eigenvalue.im >= 0.0) {
        let l = m.eigenvalue;
        let pair = if l.im > 0.0 {
            format!("{} (and its conjugate)", short(&l))
        } else {
            short(&l)
        };
        let terms: Vec<String> = dominant(&m.direction, names)
            .iter()
            .map(|(n, v)| {
                if v.im.abs() < 1e-3 * v.norm() {
                    format!("{:+.3} {n}", v.re)
                } else {
                    format!("({}) {n}", short(v))
                }
            })
            .collect();
        s.push_str(&format!(
            "  l = {pair}: {} ({stable_rule}); w'x ~ {} (PBH: sigma_min [A - lI, B] = {:.1e} relative)\n",
            if stable(&l) { "stable" } else { "UNSTABLE" },
            terms.join(" "),
            m.residual
        ));
    }
    s
}

pub(super) fn model(ts: Real, json: bool) -> Result<(), Failure> {
    let sys = paper_linear(&Params::study()).map_err(input)?;
    let d = c2d(&sys, ts).map_err(input)?;
    let layout = StateLayout::new(2);
    let names = layout.state_names();
    let modes_sys = sys.uncontrollable_modes().map_err(internal)?;
    let modes_d = d.uncontrollable_modes().map_err(internal)?;
    let stable_sys = |l: &Complex<Real>| l.re < 0.0;
    let stable_d = |l: &Complex<Real>| l.norm() < 1.0;
    let stabilizable = modes_sys.iter().all(|m| stable_sys(&m.eigenvalue))
        && modes_d.iter().all(|m| stable_d(&m.eigenvalue));
    let poles_sys = sys.try_poles().map_err(internal)?;
    let poles_d = d.try_poles().map_err(internal)?;
    let rank = sys.try_controllability_rank().map_err(internal)?;
    if json {
        let out = ModelJson {
            model: "the study's linear model (Table I parameters), x' = A_sys x + B_sys U; ZOH: x+ = A_d x + B_d U",
            states: names.clone(),
            inputs: layout.input_names(),
            ts,
            a_sys: rows(&sys.a),
            b_sys: rows(&sys.b),
            a_d: rows(&d.a),
            b_d: rows(&d.b),
            eigenvalues_sys: cplx(&poles_sys),
            eigenvalues_d: cplx(&poles_d),
            controllability_rank: rank,
            uncontrollable_modes_sys: modes_sys
                .iter()
                .map(|m| mode_json(m, &names, stable_sys(&m.eigenvalue)))
                .collect(),
            uncontrollable_modes_d: modes_d
                .iter()
                .map(|m| mode_json(m, &names, stable_d(&m.eigenvalue)))
                .collect(),
            stabilizable,
        };
        return print_json(&out);
    }
    println!(
        "The study's linear model (Table I parameters), state order [{}], U = [F1, F2]\n",
        names.join(", ")
    );
    print!("{}\n{}", matrix("A_sys", &sys.a), matrix("B_sys", &sys.b));
    println!("\nZOH at Ts = {ts} s:");
    print!("{}\n{}", matrix("A_d", &d.a), matrix("B_d", &d.b));
    println!("\nEigenvalues of A_sys:");
    poles_sys.iter().for_each(|p| println!("  {}", complex(p)));
    println!("Eigenvalues of A_d:");
    poles_d.iter().for_each(|p| println!("  {}", complex(p)));
    println!("Controllability rank: {rank} of {}", sys.a.nrows());
    let count: usize = modes_sys.iter().map(|m| m.multiplicity).sum();
    if count > 0 {
        println!(
            "Uncontrollable modes (PBH test: w' [A - lI, B] = 0; w'x moves as the mode whatever the input), {count} of A_sys:"
        );
        print!(
            "{}",
            describe_modes(&modes_sys, &names, stable_sys, "Re l < 0")
        );
        println!("and of A_d at Ts = {ts} s:");
        print!("{}", describe_modes(&modes_d, &names, stable_d, "|l| < 1"));
        println!(
            "{}",
            if stabilizable {
                "Every uncontrollable mode is stable: the model is stabilizable, so the LQR exists."
            } else {
                "An uncontrollable mode is unstable: the model is not stabilizable."
            }
        );
    }
    Ok(())
}

#[derive(Serialize)]
struct LqrJson {
    model: &'static str,
    states: Vec<String>,
    inputs: Vec<String>,
    ts: Real,
    /// `Q = q I`.
    q: Real,
    /// `R = r I`.
    r: Real,
    /// `U = -K (X - X_ref)`.
    k: Vec<Vec<Real>>,
    /// The Riccati solution.
    p: Vec<Vec<Real>>,
    closed_loop_poles: Vec<Cplx>,
    riccati_residual: Real,
    doubling_steps: usize,
}

pub(super) fn lqr(ts: Real, q: Real, r: Real, json: bool) -> Result<(), Failure> {
    let d = c2d(&paper_linear(&Params::study()).map_err(input)?, ts).map_err(input)?;
    let lqr = dlqr(
        &d,
        &(DMatrix::identity(10, 10) * q),
        &(DMatrix::identity(2, 2) * r),
    )
    .map_err(input)?;
    // Nothing non-finite is printed as a result.
    if !(lqr.residual.is_finite() && lqr.k.iter().all(|v| v.is_finite())) {
        return Err(internal(anyhow::anyhow!(
            "the LQR at Ts = {ts} s, Q = {q} I, R = {r} I came out non-finite (Riccati residual {}); try weights nearer 1",
            lqr.residual
        )));
    }
    if json {
        let layout = StateLayout::new(2);
        let out = LqrJson {
            model: "discrete LQR on the study's linear model (ZOH), minimizing sum X'QX + U'RU",
            states: layout.state_names(),
            inputs: layout.input_names(),
            ts,
            q,
            r,
            k: rows(&lqr.k),
            p: rows(&lqr.p),
            closed_loop_poles: cplx(&lqr.closed_loop_poles),
            riccati_residual: lqr.residual,
            doubling_steps: lqr.iterations,
        };
        return print_json(&out);
    }
    println!("Discrete LQR on the study's model, Ts = {ts} s, Q = {q} I, R = {r} I\n");
    print!("{}", matrix("K", &lqr.k));
    println!("\nClosed-loop poles (eig(A_d - B_d K)):");
    lqr.closed_loop_poles
        .iter()
        .for_each(|p| println!("  {}", complex(p)));
    println!(
        "\nRiccati residual (relative): {:.3e} after {} doubling steps",
        lqr.residual, lqr.iterations
    );
    Ok(())
}
