//! Command-line spellings of the library's plant, design-model and ball choices
//! (`--plant`, `--design`, `--ball`), each mapped onto the library type.

use colift::model::{Ball, Variant};
use colift::scenario::PlantKind;

/// `--plant`: which plant advances the state between samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantArg {
    /// The study's linear model, discretized: exact at the samples.
    Discrete,
    /// The study's continuous linear model, integrated exactly in sub-steps.
    #[value(alias = "continuous")]
    PaperLinear,
    /// The study's nonlinear model (beam kinetic mass twice, no closure), integrated.
    PaperNonlinear,
    /// The physical nonlinear model (true beam inertia, closed chain), integrated.
    Exact,
}

impl From<PlantArg> for PlantKind {
    fn from(p: PlantArg) -> Self {
        match p {
            PlantArg::Discrete => PlantKind::Discrete,
            PlantArg::PaperLinear => PlantKind::PaperLinear,
            PlantArg::PaperNonlinear => PlantKind::PaperNonlinear,
            PlantArg::Exact => PlantKind::Exact,
        }
    }
}

/// `--design`: the model the controllers are designed on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DesignArg {
    /// The study's model.
    Paper,
    /// The exact model's linearization.
    Exact,
}

impl From<DesignArg> for Variant {
    fn from(d: DesignArg) -> Self {
        match d {
            DesignArg::Paper => Variant::Paper,
            DesignArg::Exact => Variant::Exact,
        }
    }
}

/// `--ball`: how the ball of the nonlinear plants moves on the beam.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BallArg {
    /// A point mass sliding without friction (the study's ball).
    Sliding,
    /// A solid ball rolling without slipping.
    Rolling,
}

impl From<BallArg> for Ball {
    fn from(b: BallArg) -> Self {
        match b {
            BallArg::Sliding => Ball::Sliding,
            BallArg::Rolling => Ball::Rolling,
        }
    }
}
