//! Shared test helpers: a tiny deterministic RNG, padded column-major matrices whose padding
//! holds a sentinel, and flag characters.
#![allow(dead_code)]

use std::ffi::c_char;

/// Padding value: a NaN with a recognisable payload. Reading it poisons results (so "not read"
/// is checked), and comparing bits checks "not written".
pub const SENTINEL: f64 = f64::from_bits(0x7ff8_dead_beef_0001);

/// Sentinel for `f32` arrays.
pub const SENTINEL32: f32 = f32::from_bits(0x7fc0_beef);

/// xorshift64*: deterministic values from a proptest-chosen seed.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// A column-major `rows x cols` matrix stored with leading dimension `ld >= rows`; rows
/// `rows..ld` of every column are padding filled with [`SENTINEL`].
#[derive(Clone, Debug)]
pub struct Padded {
    pub rows: usize,
    pub cols: usize,
    pub ld: usize,
    pub data: Vec<f64>,
}

impl Padded {
    /// Random entries in [-1, 1), `pad` extra rows of sentinel. `ld` is at least 1 (BLAS
    /// requires `ld >= max(1, rows)`).
    pub fn random(rng: &mut Rng, rows: usize, cols: usize, pad: usize) -> Self {
        let ld = (rows + pad).max(1);
        let mut data = vec![SENTINEL; ld * cols];
        for j in 0..cols {
            for i in 0..rows {
                data[i + j * ld] = rng.uniform();
            }
        }
        Padded {
            rows,
            cols,
            ld,
            data,
        }
    }
    pub fn filled(rows: usize, cols: usize, pad: usize, v: f64) -> Self {
        let ld = (rows + pad).max(1);
        let mut data = vec![SENTINEL; ld * cols];
        for j in 0..cols {
            for i in 0..rows {
                data[i + j * ld] = v;
            }
        }
        Padded {
            rows,
            cols,
            ld,
            data,
        }
    }
    pub fn from_fn(rows: usize, cols: usize, pad: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        let mut p = Self::filled(rows, cols, pad, 0.0);
        for j in 0..cols {
            for i in 0..rows {
                p.data[i + j * p.ld] = f(i, j);
            }
        }
        p
    }
    pub fn at(&self, i: usize, j: usize) -> f64 {
        assert!(i < self.rows && j < self.cols);
        self.data[i + j * self.ld]
    }
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        assert!(i < self.rows && j < self.cols);
        self.data[i + j * self.ld] = v;
    }
    pub fn ld_i32(&self) -> i32 {
        self.ld as i32
    }
    /// Every padding slot still holds the sentinel, bit for bit.
    pub fn padding_intact(&self) -> bool {
        (0..self.cols).all(|j| {
            (self.rows..self.ld).all(|i| self.data[i + j * self.ld].to_bits() == SENTINEL.to_bits())
        })
    }
}

/// The flag as a Fortran character, in upper or lower case.
pub fn ch(c: u8, lower: bool) -> c_char {
    (if lower { c.to_ascii_lowercase() } else { c }) as c_char
}

/// `|a - b| <= tol * scale`, treating exact equality (including both infinite) as equal.
pub fn close(a: f64, b: f64, tol: f64, scale: f64) -> bool {
    a == b || (a - b).abs() <= tol * scale.max(1e-300)
}

/// Random symmetric matrix (full storage, both triangles) as a dense `Vec<Vec<f64>>`.
pub fn random_symmetric(rng: &mut Rng, n: usize) -> Vec<Vec<f64>> {
    let mut a = vec![vec![0.0; n]; n];
    for j in 0..n {
        for i in 0..=j {
            let v = rng.uniform();
            a[i][j] = v;
            a[j][i] = v;
        }
    }
    a
}
