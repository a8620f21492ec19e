//! Little-endian field access on byte buffers that never panics.
//!
//! Every message view names its fields as byte ranges (`mod field`) and reads them through these
//! helpers. A read past the end of the buffer gives zero bytes and a write past the end does
//! nothing, so even an unchecked view of a short buffer cannot panic; the views' `new_checked`
//! makes sure that never happens in practice.

/// A byte range inside a frame's data.
pub type Field = core::ops::Range<usize>;

/// `W` bytes starting at `at`, zero-filled where the buffer is shorter.
#[inline]
pub(crate) fn read<const W: usize>(buf: &[u8], at: usize) -> [u8; W] {
    let mut out = [0u8; W];
    if let Some(src) = buf.get(at..) {
        for (dst, s) in out.iter_mut().zip(src) {
            *dst = *s;
        }
    }
    out
}

/// Write `bytes` starting at `at`, dropping whatever does not fit.
#[inline]
pub(crate) fn write<const W: usize>(buf: &mut [u8], at: usize, bytes: [u8; W]) {
    if let Some(dst) = buf.get_mut(at..) {
        for (d, s) in dst.iter_mut().zip(bytes) {
            *d = s;
        }
    }
}

#[inline]
pub(crate) fn get_u8(buf: &[u8], field: Field) -> u8 {
    read::<1>(buf, field.start)[0]
}
#[inline]
pub(crate) fn get_u16(buf: &[u8], field: Field) -> u16 {
    u16::from_le_bytes(read(buf, field.start))
}
#[inline]
pub(crate) fn get_i16(buf: &[u8], field: Field) -> i16 {
    i16::from_le_bytes(read(buf, field.start))
}
#[inline]
pub(crate) fn get_u32(buf: &[u8], field: Field) -> u32 {
    u32::from_le_bytes(read(buf, field.start))
}
#[inline]
pub(crate) fn get_i32(buf: &[u8], field: Field) -> i32 {
    i32::from_le_bytes(read(buf, field.start))
}
#[inline]
pub(crate) fn set_u8(buf: &mut [u8], field: Field, v: u8) {
    write(buf, field.start, [v]);
}
#[inline]
pub(crate) fn set_u16(buf: &mut [u8], field: Field, v: u16) {
    write(buf, field.start, v.to_le_bytes());
}
#[inline]
pub(crate) fn set_i16(buf: &mut [u8], field: Field, v: i16) {
    write(buf, field.start, v.to_le_bytes());
}
#[inline]
pub(crate) fn set_u32(buf: &mut [u8], field: Field, v: u32) {
    write(buf, field.start, v.to_le_bytes());
}
#[inline]
pub(crate) fn set_i32(buf: &mut [u8], field: Field, v: i32) {
    write(buf, field.start, v.to_le_bytes());
}

/// True if every byte of `buf` in `field` (as far as it exists) is zero.
#[inline]
pub(crate) fn all_zero(buf: &[u8], field: Field) -> bool {
    buf.get(field).is_none_or(|s| s.iter().all(|b| *b == 0))
}

/// Zero the bytes of `field` (as far as they exist).
#[inline]
pub(crate) fn zero(buf: &mut [u8], field: Field) {
    if let Some(s) = buf.get_mut(field) {
        s.iter_mut().for_each(|b| *b = 0);
    }
}
