//! The random number generators the project uses, so runs stay reproducible.
//!
//! `Pcg64Mcg` is a named algorithm (128-bit multiplicative congruential generator with a
//! permuted output) whose stream does not change between crate versions: training,
//! in-process tournaments and a hosted match's starts draw from it, seeded by a recorded
//! `u64`. It is predictable from its seed, so the moves of a server seat in a match that
//! an agent plays draw from [`DrawRng`] instead: ChaCha20 keyed by a 256-bit secret.

use rand::{Rng, SeedableRng};

/// The project's seeded generator.
pub type TerritoryRng = rand_pcg::Pcg64Mcg;

/// A generator seeded from a recorded `u64` seed.
pub fn seeded(seed: u64) -> TerritoryRng {
    TerritoryRng::seed_from_u64(seed)
}

/// The key of a [`DrawRng`]: 256 bits.
pub type DrawSecret = [u8; 32];

/// The generator of a match's server seats: ChaCha20 (a cryptographic stream cipher, its
/// output unpredictable without the key), keyed by a [`DrawSecret`], from word 0.
pub type DrawRng = chacha20::ChaCha20Rng;

/// A [`DrawRng`] keyed by `secret`.
pub fn draws(secret: &DrawSecret) -> DrawRng {
    DrawRng::from_seed(*secret)
}

/// The key a reproducible match derives from its public seed (so anyone holding the seed
/// can compute its server seats' draws: such a match is never rated).
pub fn seed_secret(seed: u64) -> DrawSecret {
    let mut rng = seeded(seed ^ 0xD1B5_4A32_D192_ED03);
    let mut secret = [0u8; 32];
    for chunk in secret.chunks_mut(8) {
        chunk.copy_from_slice(&rng.next_u64().to_le_bytes());
    }
    secret
}

/// A uniform draw in `[0, 1)` with 53 bits of precision.
#[inline]
pub fn unit_f64<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform draw in `0..n` (`n > 0`), by Lemire's multiply-shift (bias below 2^-32 for
/// the small `n` used here).
#[inline]
pub fn below<R: Rng + ?Sized>(rng: &mut R, n: usize) -> usize {
    ((rng.next_u32() as u64 * n as u64) >> 32) as usize
}

/// Draws an index from a discrete distribution given by `probs` (which sum to 1 up to
/// rounding; the last index absorbs any rounding slack).
#[inline]
pub fn sample<R: Rng + ?Sized>(rng: &mut R, probs: &[f64]) -> usize {
    let u = unit_f64(rng);
    let mut acc = 0.0;
    let last = probs.len() - 1;
    for (i, p) in probs[..last].iter().enumerate() {
        acc += p;
        if u < acc {
            return i;
        }
    }
    last
}
