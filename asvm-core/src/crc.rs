//! CRC-32/ISO-HDLC, the workspace's one CRC-32: the zlib / PNG / Ethernet CRC (reflected
//! polynomial 0xEDB88320, init and final XOR 0xFFFFFFFF, input and output reflected; check value
//! of `"123456789"` = 0xCBF43926).
//!
//! It guards the model file ([`crate::format`]: the 4-byte CRC after the body), the flash
//! transfer of a model image (`firmware-sim`: the `FlashBegin` / `FlashEnd` image CRC, folded in
//! segment by segment as they arrive) and the firmware's slot metadata records.
//!
//! `no_std`, allocation-free, never panics: a 1 KiB table built at compile time, one lookup per
//! byte. [`Crc32`] computes incrementally; [`crc32`] is the one-shot form.

/// The table of the reflected polynomial 0xEDB88320, one entry per byte value.
static TABLE: [u32; 256] = table();

const fn table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { (c >> 1) ^ 0xEDB8_8320 } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

/// An incremental CRC-32/ISO-HDLC: [`Crc32::new`], [`Crc32::update`] with the bytes in any
/// number of pieces, then [`Crc32::finish`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crc32(u32);

impl Default for Crc32 {
    fn default() -> Self {
        Self::new()
    }
}

impl Crc32 {
    /// A fresh CRC (nothing folded in yet).
    #[must_use]
    pub const fn new() -> Self {
        Crc32(0xFFFF_FFFF)
    }

    /// Folds in `data`.
    pub fn update(&mut self, data: &[u8]) {
        let mut c = self.0;
        for &b in data {
            c = TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
        }
        self.0 = c;
    }

    /// The CRC of everything folded in so far (the state is unchanged: more may follow).
    #[must_use]
    pub const fn finish(&self) -> u32 {
        !self.0
    }

    /// The CRC of `data`.
    #[must_use]
    pub fn of(data: &[u8]) -> u32 {
        let mut c = Crc32::new();
        c.update(data);
        c.finish()
    }
}

/// CRC-32/ISO-HDLC of `bytes` (as `zlib.crc32`).
#[must_use]
pub fn crc32(bytes: &[u8]) -> u32 {
    Crc32::of(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The catalogue's check value and other values computed independently (Python
    /// `zlib.crc32`).
    #[test]
    fn known_values() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"a"), 0xE8B7_BE43);
        assert_eq!(crc32(b"The quick brown fox jumps over the lazy dog"), 0x414F_A339);
        assert_eq!(crc32(&[0u8; 32]), 0x190A_55AD);
        assert_eq!(crc32(&[0xFFu8; 32]), 0xFF6C_AB0B);
    }

    #[test]
    fn pieces_give_the_whole() {
        let data: [u8; 300] = core::array::from_fn(|i| (i * 7 + 3) as u8);
        let whole = crc32(&data);
        for cut in [0, 1, 61, 122, 299, 300] {
            let mut c = Crc32::new();
            c.update(&data[..cut]);
            c.update(&data[cut..]);
            assert_eq!(c.finish(), whole, "cut at {cut}");
        }
        let mut c = Crc32::default();
        c.update(b"1234");
        assert_eq!(c.finish(), crc32(b"1234"));
        c.update(b"56789");
        assert_eq!(c.finish(), 0xCBF4_3926);
    }

    /// The table matches the bit-by-bit definition.
    #[test]
    fn table_is_the_bitwise_crc() {
        let bitwise = |data: &[u8]| {
            let mut c = 0xFFFF_FFFFu32;
            for b in data {
                c ^= u32::from(*b);
                for _ in 0..8 {
                    c = if c & 1 != 0 { (c >> 1) ^ 0xEDB8_8320 } else { c >> 1 };
                }
            }
            !c
        };
        for n in 0..=255u8 {
            let d = [n, n.wrapping_mul(31), 0xA5 ^ n];
            assert_eq!(crc32(&d), bitwise(&d), "{d:?}");
        }
    }
}
