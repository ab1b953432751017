//! Terse aligned terminal tables.

use std::fmt;

/// A table of text cells; numbers right-aligned, text left-aligned.
#[derive(Debug, Clone, Default)]
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column titles.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        Table {
            header: header.into_iter().map(Into::into).collect(),
            rows: vec![],
        }
    }

    /// Appends a row.
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) {
        self.rows.push(cells.into_iter().map(Into::into).collect());
    }

    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        // A `|` inside a cell would end it: escape it, and size the columns after escaping.
        let escape = |cells: &[String]| -> Vec<String> {
            cells.iter().map(|c| c.replace('|', "\\|")).collect()
        };
        let header = escape(&self.header);
        let rows: Vec<Vec<String>> = self.rows.iter().map(|r| escape(r)).collect();
        let w = widths(&header, &rows);
        let line = |cells: &[String]| {
            let c: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(i, c)| format!("{c:<width$}", width = w[i]))
                .collect();
            format!("| {} |\n", c.join(" | "))
        };
        let mut s = line(&header);
        s.push_str(&format!(
            "|{}|\n",
            w.iter()
                .map(|&n| "-".repeat(n + 2))
                .collect::<Vec<_>>()
                .join("|")
        ));
        for r in &rows {
            s.push_str(&line(r));
        }
        s
    }
}

/// Width of each column: its widest cell, header included.
fn widths(header: &[String], rows: &[Vec<String>]) -> Vec<usize> {
    let mut w: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (i, c) in r.iter().enumerate() {
            if i < w.len() {
                w[i] = w[i].max(c.chars().count());
            }
        }
    }
    w
}

fn numeric(s: &str) -> bool {
    let t = s.trim_start_matches(['-', '+']);
    !t.is_empty() && t.chars().next().is_some_and(|c| c.is_ascii_digit())
}

impl fmt::Display for Table {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let w = widths(&self.header, &self.rows);
        let render = |f: &mut fmt::Formatter<'_>, cells: &[String]| -> fmt::Result {
            let parts: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    if numeric(c) {
                        format!("{c:>width$}", width = w[i])
                    } else {
                        format!("{c:<width$}", width = w[i])
                    }
                })
                .collect();
            writeln!(f, "{}", parts.join("  ").trim_end())
        };
        render(f, &self.header)?;
        writeln!(
            f,
            "{}",
            w.iter()
                .map(|&n| "-".repeat(n))
                .collect::<Vec<_>>()
                .join("  ")
        )?;
        for r in &self.rows {
            render(f, r)?;
        }
        Ok(())
    }
}

/// Columns of a run's figures in the terminal and Markdown tables, for `n_drones` drones:
/// first fall, number of falls, peak `|x|` and when, each drone's force range, whether a
/// force left its bounds, the final tracking error.
pub fn run_columns(n_drones: usize) -> Vec<String> {
    let mut c: Vec<String> = ["1st fall s", "falls", "peak|x| m", "at s"]
        .map(String::from)
        .to_vec();
    for i in 1..=n_drones {
        c.extend([format!("F{i} min"), format!("F{i} max")]);
    }
    c.extend(["F out", "track err m"].map(String::from));
    c
}

/// A run's figures under [`run_columns`].
pub fn metric_cells(m: &super::Metrics) -> Vec<String> {
    let mut cells = vec![
        m.first_crossing.map_or("-".into(), |t| format!("{t:.2}")),
        m.crossings.len().to_string(),
        format!("{:.3}", m.peak_ball.value),
        format!("{:.2}", m.peak_ball.t),
    ];
    for r in &m.input_range {
        cells.extend([format!("{:.1}", r[0]), format!("{:.1}", r[1])]);
    }
    cells.push(if m.input_bounds_exceeded { "yes" } else { "no" }.into());
    cells.push(format!("{:.2e}", m.final_tracking_error));
    cells
}
