//! The values of a described sample, read from and written to its bytes
//! through the description's offsets: what the JSON messages and the CSV
//! rows are made of.

use nbeam_shared::abi::{Described, FieldDesc, Scalar};

/// One element of a field: a scalar, or one entry of an array field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Element {
    /// A `u32` or `u64`.
    Integer(u64),
    Float(f64),
}

/// Element `i` of field `f` in `bytes` (a sample as laid out in memory).
pub fn element(f: &FieldDesc, i: usize, bytes: &[u8]) -> Element {
    let at = f.offset + i * f.kind.scalar.size();
    match f.kind.scalar {
        Scalar::U32 => Element::Integer(u64::from(u32::from_ne_bytes(word(bytes, at)))),
        Scalar::U64 => Element::Integer(u64::from_ne_bytes(word(bytes, at))),
        Scalar::F64 => Element::Float(f64::from_ne_bytes(word(bytes, at))),
    }
}

/// The `N` bytes at `at`: a fixed-size read, as cheap as a field access.
fn word<const N: usize>(bytes: &[u8], at: usize) -> [u8; N] {
    let mut w = [0; N];
    w.copy_from_slice(&bytes[at..at + N]);
    w
}

/// The elements of field `f` (one for a scalar).
pub fn elements<'a>(f: &'a FieldDesc, bytes: &'a [u8]) -> impl Iterator<Item = Element> + 'a {
    (0..f.kind.len.max(1)).map(move |i| element(f, i, bytes))
}

/// Store `e` as element `i` of field `f`; `None` when `e` is not of the
/// field's scalar type or a `u32` field's integer is out of range.
pub fn store(f: &FieldDesc, i: usize, e: Element, bytes: &mut [u8]) -> Option<()> {
    let at = f.offset + i * f.kind.scalar.size();
    let mut put = |b: &[u8]| bytes[at..at + b.len()].copy_from_slice(b);
    match (f.kind.scalar, e) {
        (Scalar::U32, Element::Integer(n)) => put(&u32::try_from(n).ok()?.to_ne_bytes()),
        (Scalar::U64, Element::Integer(n)) => put(&n.to_ne_bytes()),
        (Scalar::F64, Element::Float(x)) => put(&x.to_ne_bytes()),
        _ => return None,
    }
    Some(())
}

/// A sample of all-zero bytes (padding included), to store fields into.
pub fn zeroed<T: Described>() -> T {
    assert_eq!(
        T::DESC.size,
        core::mem::size_of::<T>(),
        "{}",
        T::DESC.type_name
    );
    // SAFETY: a described type is a `#[repr(C)]` struct of u32, u64 and f64
    // fields (see `Described::as_bytes`), for which all-zero bytes are a
    // valid value.
    unsafe { core::mem::zeroed() }
}

/// The bytes of a described sample, to store its fields into.
pub fn bytes_mut<T: Described>(sample: &mut T) -> &mut [u8] {
    // SAFETY: as in `Described::as_bytes`, and every bit pattern of u32,
    // u64 and f64 is a valid value, so any bytes stored leave a valid `T`.
    unsafe {
        core::slice::from_raw_parts_mut((sample as *mut T).cast::<u8>(), core::mem::size_of::<T>())
    }
}
