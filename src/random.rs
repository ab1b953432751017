//! Reproducible random streams, addressed by `(seed, sample, stream name)`.
//!
//! Every random number colift draws (turbulence, sensor noise, drawn parameters) comes from
//! a [`Stream`] opened by [`Stream::new`]`(seed, sample, name)`. The generator is
//! Philox4x32-10 (Salmon, Moraes, Dror, Shaw, "Parallel random numbers: as easy as 1, 2,
//! 3", SC 2011), a counter-based generator: block `j` of a stream is the keyed bijection
//!
//! ```text
//! out_j = philox_k(c_j),  c_j = (j mod 2^32, j div 2^32, sample mod 2^32, sample div 2^32),
//! k     = (seed, name) mixed into 64 bits,
//! ```
//!
//! so a stream depends only on its address, never on the order in which samples, threads
//! or shards draw: sample 17 of a campaign is the same on one core, on eight, or on the
//! fifth shard of a cluster run. Uniforms take the top 53 bits of a 64-bit word; normals are
//! Box-Muller pairs (both values used). Bit-for-bit repeatable on one machine; across
//! machines, as repeatable as the platform's `ln`, `sin` and `cos`.

use std::f64::consts::TAU;

const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

/// Philox4x32 with 10 rounds: the block of 4 words for `counter` under `key`.
pub fn philox4x32_10(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = counter;
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k[0] = k[0].wrapping_add(W0);
            k[1] = k[1].wrapping_add(W1);
        }
        let p0 = u64::from(M0) * u64::from(c[0]);
        let p1 = u64::from(M1) * u64::from(c[2]);
        let (hi0, lo0) = ((p0 >> 32) as u32, p0 as u32);
        let (hi1, lo1) = ((p1 >> 32) as u32, p1 as u32);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
    }
    c
}

/// SplitMix64's finalizer: a bijection of `u64` with full avalanche.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a of a stream name, then mixed.
fn name_hash(name: &str) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    mix64(h)
}

/// One reproducible random stream (see the module documentation).
#[derive(Debug, Clone)]
pub struct Stream {
    key: [u32; 2],
    sample: u64,
    block: u64,
    words: [u32; 4],
    used: usize,
    spare_normal: Option<f64>,
}

impl Stream {
    /// The stream named `name` of sample `sample` in a campaign seeded `seed`.
    pub fn new(seed: u64, sample: u64, name: &str) -> Self {
        let k = mix64(seed ^ name_hash(name)).wrapping_add(seed.rotate_left(17));
        Stream {
            key: [k as u32, (k >> 32) as u32],
            sample,
            block: 0,
            words: [0; 4],
            used: 4,
            spare_normal: None,
        }
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        if self.used == 4 {
            let b = self.block;
            let s = self.sample;
            self.words = philox4x32_10(
                [b as u32, (b >> 32) as u32, s as u32, (s >> 32) as u32],
                self.key,
            );
            self.block = self.block.wrapping_add(1);
            self.used = 0;
        }
        let w = self.words[self.used];
        self.used += 1;
        w
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let lo = u64::from(self.next_u32());
        let hi = u64::from(self.next_u32());
        (hi << 32) | lo
    }

    /// Uniform on the open interval (0, 1): `(top 53 bits + 1/2) / 2^53`.
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box-Muller; the pair's second value is kept for the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let theta = TAU * self.uniform();
        self.spare_normal = Some(r * theta.sin());
        r * theta.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known-answer vectors of the Random123 distribution (kat_vectors, philox4x32 10 rounds).
    #[test]
    fn philox_known_answers() {
        assert_eq!(
            philox4x32_10([0; 4], [0; 2]),
            [0x6627_e8d5, 0xe169_c58d, 0xbc57_ac4c, 0x9b00_dbd8]
        );
        assert_eq!(
            philox4x32_10([u32::MAX; 4], [u32::MAX; 2]),
            [0x408f_276d, 0x41c8_3b0e, 0xa20b_c7c6, 0x6d54_51fd]
        );
        assert_eq!(
            philox4x32_10(
                [0x243f_6a88, 0x85a3_08d3, 0x1319_8a2e, 0x0370_7344],
                [0xa409_3822, 0x299f_31d0]
            ),
            [0xd16c_fe09, 0x94fd_cceb, 0x5001_e420, 0x2412_6ea1]
        );
    }

    #[test]
    fn a_stream_depends_only_on_its_address() {
        let draw = |seed, sample, name| {
            let mut s = Stream::new(seed, sample, name);
            (0..9).map(|_| s.normal()).collect::<Vec<_>>()
        };
        assert_eq!(draw(7, 3, "wind"), draw(7, 3, "wind"));
        assert_ne!(draw(7, 3, "wind"), draw(7, 4, "wind"));
        assert_ne!(draw(7, 3, "wind"), draw(8, 3, "wind"));
        assert_ne!(draw(7, 3, "wind"), draw(7, 3, "noise"));
    }

    /// Mean and variance of 200,000 normals within 5 standard errors (a false alarm has
    /// probability below 1e-6 per moment), and uniforms strictly inside (0, 1).
    #[test]
    fn moments_of_the_normal_and_uniform() {
        let n = 200_000;
        let mut s = Stream::new(20261213, 0, "moments");
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let z = s.normal();
            sum += z;
            sum2 += z * z;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!(mean.abs() < 5.0 / (n as f64).sqrt(), "mean {mean}");
        assert!(
            (var - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(),
            "variance {var}"
        );
        let mut u = Stream::new(1, 2, "u");
        let (mut lo, mut hi, mut total) = (1.0f64, 0.0f64, 0.0);
        for _ in 0..n {
            let x = u.uniform();
            lo = lo.min(x);
            hi = hi.max(x);
            total += x;
        }
        assert!(lo > 0.0 && hi < 1.0);
        assert!((total / n as f64 - 0.5).abs() < 5.0 * (1.0 / 12.0 / n as f64).sqrt());
    }
}
