//! Test support shared by the modules of this binary: a seeded generator, Clarabel's
//! settings and solve, and (in [`condensed`], shared with the benchmarks) the condensed
//! problems in Clarabel's standard form.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;

#[path = "../../benches/support/oracle.rs"]
pub mod condensed;
#[path = "../../benches/support/fig5.rs"]
mod fig5;
pub use fig5::fig5_states;

/// SplitMix64 (Steele, Lea and Flood 2014): a seeded generator for reproducible random
/// problems; `state += 0x9e3779b97f4a7c15`, then the output is the state mixed by two
/// xor-shift-multiplies and a final xor-shift.
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn bits(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`: the top 53 bits over `2^53`.
    pub fn unit(&mut self) -> f64 {
        (self.bits() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`: `lo + (hi - lo) u`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Log-uniform in `[lo, hi)`: `exp(ln lo + (ln hi - ln lo) u)`.
    pub fn log(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + (hi.ln() - lo.ln()) * self.unit()).exp()
    }

    /// Uniform integer in `lo..=hi`.
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        lo + ((hi - lo + 1) as f64 * self.unit()) as usize
    }

    /// An index below `n`: the 64 bits modulo `n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.bits() % n as u64) as usize
    }

    /// Uniform in `[-scale, scale)`: `scale (2u - 1)`.
    pub fn sym(&mut self, scale: f64) -> f64 {
        scale * (2.0 * self.unit() - 1.0)
    }

    /// An `r x c` matrix of [`Rng::sym`] entries, column by column.
    pub fn matrix(&mut self, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| self.sym(scale))
    }

    /// `n` [`Rng::sym`] values.
    pub fn vector(&mut self, n: usize, scale: f64) -> Vec<f64> {
        (0..n).map(|_| self.sym(scale)).collect()
    }

    /// `M M' + floor I` with `M` an `n x n` [`Rng::matrix`] of scale 1.
    pub fn spd(&mut self, n: usize, floor: f64) -> DMatrix<f64> {
        let m = self.matrix(n, n, 1.0);
        &m * m.transpose() + DMatrix::identity(n, n) * floor
    }
}

/// Clarabel on `min 1/2 w'Pw + q'w  s.t.  A w + s = b`, `s` in `cones`; panics unless it
/// ends `Solved` or `AlmostSolved`: the solution `w`.
pub fn clarabel_solve(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
    settings: DefaultSettings<f64>,
) -> Vec<f64> {
    let mut solver = DefaultSolver::new(p, q, a, b, cones, settings).expect("valid problem data");
    solver.solve();
    assert!(
        matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "Clarabel: {:?}",
        solver.solution.status
    );
    solver.solution.x.clone()
}

/// The generator is SplitMix64 value for value: its published first outputs from seed 0
/// (Vigna's reference `splitmix64.c`), and `unit` their top 53 bits.
#[test]
fn the_generator_is_splitmix64() {
    let mut rng = Rng(0);
    let want = [
        0xe220_a839_7b1d_cdaf,
        0x6e78_9e6a_a1b9_65f4,
        0x06c4_5d18_8009_454f,
    ];
    for w in want {
        assert_eq!(rng.bits(), w);
    }
    let mut rng = Rng(0);
    assert_eq!(rng.unit(), (want[0] >> 11) as f64 / 2f64.powi(53));
    assert_eq!(rng.below(10), (want[1] % 10) as usize);
}
