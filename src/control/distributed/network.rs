//! The message layer: typed messages between neighbours on the beam, with latency and drops.
//!
//! Drones `1..M` sit on a line (DESIGN.md section 7); drone `i` talks to `i - 1` and
//! `i + 1` only. One exchange is two sweeps along the line: the left sweep sends
//! `L_i = L_(i-1) + e_i` from `i` to `i + 1` (entry by entry; a message's trailing
//! extrapolation limits by the minimum), and the right sweep passes the team sum `L_M` from
//! `i + 1` to `i` unchanged, so every drone ends with the same numbers, bit for bit, after
//! `2 (M - 1)` messages (a reduce, then a broadcast; until anything arrived from the right,
//! a drone uses its own `L_i`). Each link is a [`Link`] held by the receiver:
//!
//! * **drop**: message `j` on the link from `a` to `b` is lost when `u_j < drop`, `u_j` the
//!   `j`-th uniform of the stream `Stream::new(seed, 0, "dmpc-link-a-b")` (drones numbered
//!   from 1; one draw per message sent, whatever happens to it);
//! * **latency** `d` samples: a message sent at sample `t` is delivered at sample `t + d`
//!   (the last one sent at `t`, that is its final iteration); with latency the right sweep
//!   passes the right partial sums `R_i = e_i + R_(i+1)` instead of the team sum, and drone
//!   `i` sums `L_(i-1) + e_i + R_(i+1)`, its own contribution the current one;
//! * a missing message is replaced by the last one received of the same kind (without
//!   latency: the contributions at the plans, or at the candidates of a Jacobi line search;
//!   the other kind when none of this one arrived yet), shifted in time by its age
//!   (stage `k` of a prediction made `a` samples ago is stage `k - a` now; the last stage
//!   repeats), and the delivery says so ([`Delivery::Stale`]); before any message arrives
//!   the link delivers zeros ([`Delivery::Missing`]).
//!
//! The same links serve the synchronous scheduler and the threaded agents, so both give the
//! same numbers bit for bit.

use crate::random::Stream;
use crate::Real;
use serde::{Deserialize, Serialize};

/// Settings of the network.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSettings {
    /// Delay of every link, in samples (0 to [`MAX_LATENCY`]).
    #[serde(default)]
    pub latency: usize,
    /// Probability that a message is lost, per message and link (0 to 1).
    #[serde(default)]
    pub drop: Real,
    /// Seed of the drop streams.
    #[serde(default)]
    pub seed: u64,
}

/// Largest latency, samples.
pub const MAX_LATENCY: usize = 50;

impl Default for NetworkSettings {
    fn default() -> Self {
        NetworkSettings {
            latency: 0,
            drop: 0.0,
            seed: 0,
        }
    }
}

/// How a link delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// The message just sent (latency 0) or the one due now (latency `d`).
    Fresh,
    /// An older message, shifted by its age in samples.
    Stale,
    /// Nothing received yet: zeros.
    Missing,
}

/// The receiving end of one directed link.
#[derive(Debug, Clone)]
pub struct Link {
    drop: Real,
    latency: usize,
    stream: Stream,
    seed: u64,
    name: String,
    /// Per sample slot (`t mod (d + 1)`): the sample stamp and the last message sent then.
    line: Vec<(Option<u64>, Vec<Real>)>,
    /// Per kind of message (latency 0; with latency one kind): the last received and its
    /// sample.
    last: [Vec<Real>; 2],
    last_stamp: [Option<u64>; 2],
    stage: usize,
}

impl Link {
    /// The link from drone `from` to drone `to` (0-based) carrying `len` numbers in stages
    /// of `stage` numbers.
    pub fn new(
        settings: &NetworkSettings,
        from: usize,
        to: usize,
        len: usize,
        stage: usize,
    ) -> Self {
        let slots = if settings.latency == 0 {
            0
        } else {
            settings.latency + 1
        };
        Link {
            drop: settings.drop,
            latency: settings.latency,
            stream: Stream::new(settings.seed, 0, &stream_name(from, to)),
            seed: settings.seed,
            name: stream_name(from, to),
            line: (0..slots).map(|_| (None, vec![0.0; len])).collect(),
            last: [vec![0.0; len], vec![0.0; len]],
            last_stamp: [None, None],
            stage,
        }
    }

    /// Forgets every message and restarts the drop stream (a new run).
    pub fn reset(&mut self) {
        self.stream = Stream::new(self.seed, 0, &self.name);
        for s in &mut self.line {
            s.0 = None;
        }
        for l in &mut self.last {
            l.fill(0.0);
        }
        self.last_stamp = [None, None];
    }

    /// Its delay, samples.
    pub fn latency(&self) -> usize {
        self.latency
    }

    /// Whether the next message on this link is lost (one draw per message).
    pub fn draw_drop(&mut self) -> bool {
        self.drop > 0.0 && self.stream.uniform() < self.drop
    }

    /// Delivers at sample `t` the message `msg` of kind `kind` (0 or 1) sent now (`None`:
    /// lost) into `out`.
    pub fn deliver(
        &mut self,
        t: u64,
        msg: Option<&[Real]>,
        kind: usize,
        out: &mut [Real],
    ) -> Delivery {
        let mut fresh = false;
        let mut k = 0;
        if self.latency == 0 {
            k = kind.min(1);
            if let Some(m) = msg {
                self.last[k].copy_from_slice(m);
                self.last_stamp[k] = Some(t);
                fresh = true;
            } else if self.last_stamp[k].is_none() {
                k = 1 - k;
            }
        } else {
            let d = self.latency as u64;
            let slots = self.line.len() as u64;
            if let Some(m) = msg {
                let slot = &mut self.line[(t % slots) as usize];
                slot.0 = Some(t);
                slot.1.copy_from_slice(m);
            }
            if t >= d {
                let due = t - d;
                let slot = &self.line[(due % slots) as usize];
                if slot.0 == Some(due) && self.last_stamp[0].is_none_or(|s| s < due) {
                    self.last[0].copy_from_slice(&slot.1);
                    self.last_stamp[0] = Some(due);
                    fresh = true;
                }
            }
        }
        match self.last_stamp[k] {
            None => {
                out.fill(0.0);
                Delivery::Missing
            }
            Some(s) => {
                let age = (t - s) as usize;
                shift_stages(&self.last[k], age, self.stage, out);
                // With latency, every round of sample t gets the message due at t.
                let due = self.latency > 0 && s + self.latency as u64 == t;
                if fresh || due {
                    Delivery::Fresh
                } else {
                    Delivery::Stale
                }
            }
        }
    }
}

/// The name of the drop stream of the link from `from` to `to` (0-based; named from 1).
pub fn stream_name(from: usize, to: usize) -> String {
    format!("dmpc-link-{}-{}", from + 1, to + 1)
}

/// `out` = `v` moved `age` stages earlier, the last stage repeated; numbers after the last
/// whole stage (a message's scalars) are copied as they are.
pub fn shift_stages(v: &[Real], age: usize, stage: usize, out: &mut [Real]) {
    let stages = v.len() / stage.max(1);
    if age == 0 || stages == 0 {
        out.copy_from_slice(v);
        return;
    }
    for k in 0..stages {
        let src = (k + age).min(stages - 1);
        out[k * stage..(k + 1) * stage].copy_from_slice(&v[src * stage..(src + 1) * stage]);
    }
    out[stages * stage..].copy_from_slice(&v[stages * stage..]);
}

/// Message counts of one sample (or summed over a run).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Traffic {
    /// Messages sent.
    pub messages: u64,
    /// Payload bytes sent (8 per number plus a 16-byte header: sender, receiver, sample,
    /// iteration as 32-bit words).
    pub bytes: u64,
    /// Messages lost.
    pub dropped: u64,
    /// Deliveries that used an older message than the one due.
    pub stale: u64,
}

/// Header bytes of a message.
pub const HEADER_BYTES: u64 = 16;
