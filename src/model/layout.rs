//! The one table of state and input names that CSV, JSON and plots all use.

/// What a state or input component is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Ball position on the beam, m.
    BallPosition,
    /// Altitude of drone `i` (0-based), m.
    Altitude(usize),
    /// Cable angle of drone `i`, rad.
    CableAngle(usize),
}

/// Index map of the study's state vector for `n` drones:
/// `[x', z', phi', x, z, phi]` with `z` and `phi` of length `n`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateLayout {
    /// Number of drones.
    pub n_drones: usize,
}

impl StateLayout {
    /// StateLayout for `n_drones` drones.
    pub fn new(n_drones: usize) -> Self {
        StateLayout { n_drones }
    }

    /// Number of positions (generalized coordinates) `1 + 2n`.
    pub fn n_positions(&self) -> usize {
        1 + 2 * self.n_drones
    }

    /// Number of states `2 (1 + 2n)`.
    pub fn n_states(&self) -> usize {
        2 * self.n_positions()
    }

    /// Number of inputs (one lift per drone).
    pub fn n_inputs(&self) -> usize {
        self.n_drones
    }

    /// Position index of a quantity inside the block of positions.
    fn offset(&self, q: Quantity) -> usize {
        match q {
            Quantity::BallPosition => 0,
            Quantity::Altitude(i) => 1 + i,
            Quantity::CableAngle(i) => 1 + self.n_drones + i,
        }
    }

    /// State index of a position.
    pub fn position(&self, q: Quantity) -> usize {
        self.n_positions() + self.offset(q)
    }

    /// State index of a rate.
    pub fn rate(&self, q: Quantity) -> usize {
        self.offset(q)
    }

    /// Quantities in reading order: `x, z1.., phi1..`.
    pub fn quantities(&self) -> Vec<Quantity> {
        let mut q = vec![Quantity::BallPosition];
        q.extend((0..self.n_drones).map(Quantity::Altitude));
        q.extend((0..self.n_drones).map(Quantity::CableAngle));
        q
    }

    /// Short name of a position: `x`, `z1`, `phi1`.
    pub fn name(q: Quantity) -> String {
        match q {
            Quantity::BallPosition => "x".into(),
            Quantity::Altitude(i) => format!("z{}", i + 1),
            Quantity::CableAngle(i) => format!("phi{}", i + 1),
        }
    }

    /// Unit of a position.
    pub fn unit(q: Quantity) -> &'static str {
        match q {
            Quantity::CableAngle(_) => "rad",
            _ => "m",
        }
    }

    /// Names of the states in state order (`x_dot, z1_dot, .., x, z1, ..`).
    pub fn state_names(&self) -> Vec<String> {
        let qs = self.quantities();
        let mut names: Vec<String> = qs
            .iter()
            .map(|&q| format!("{}_dot", Self::name(q)))
            .collect();
        names.extend(qs.iter().map(|&q| Self::name(q)));
        names
    }

    /// Names of the inputs: `F1, F2, ..`.
    pub fn input_names(&self) -> Vec<String> {
        (1..=self.n_drones).map(|i| format!("F{i}")).collect()
    }

    /// State indices in the order people read (positions, then rates), paired with names.
    pub fn reading_order(&self) -> Vec<(String, usize)> {
        let qs = self.quantities();
        let mut cols: Vec<(String, usize)> = qs
            .iter()
            .map(|&q| (Self::name(q), self.position(q)))
            .collect();
        cols.extend(
            qs.iter()
                .map(|&q| (format!("{}_dot", Self::name(q)), self.rate(q))),
        );
        cols
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn study_order_matches_design() {
        let l = StateLayout::new(2);
        assert_eq!(
            l.state_names(),
            [
                "x_dot", "z1_dot", "z2_dot", "phi1_dot", "phi2_dot", "x", "z1", "z2", "phi1",
                "phi2"
            ]
        );
        assert_eq!(l.position(Quantity::BallPosition), 5);
        assert_eq!(l.position(Quantity::Altitude(1)), 7);
        let read: Vec<_> = l.reading_order().into_iter().map(|(n, _)| n).collect();
        assert_eq!(read[..6], ["x", "z1", "z2", "phi1", "phi2", "x_dot"]);
    }
}
