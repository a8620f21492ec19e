//! Building models where they live instead of on the stack: an empty [`Model`] written into
//! caller-provided memory ([`Model::init_in_place`], [`Model::boxed`] with feature `std`), and an
//! empty class appended to a model's class list without a class-sized temporary (what the
//! decoder of [`crate::reader`] uses). A `Model<f32, 3, 8, 2048, 8>` is 728 kB and one of its
//! classes 91 kB: `Box::new(Model::new(..))` or `classes.push(class)` would pass that through the
//! stack of the caller (certainly so in an unoptimised build).
//!
//! Every field is written through a raw pointer into the uninitialised memory; the fixed-capacity
//! vectors are written as empty vectors, whose element storage stays uninitialised: any optimised
//! build (opt-level 1, this workspace's dev and test profiles, and above) stores their length
//! only. At opt-level 0 the compiler may first build such an empty vector in a temporary of its
//! full size (M classes for `boxed`, a class's centres for an appended class).
#![allow(unsafe_code)]

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use heapless::Vec;

use crate::model::{BaseDsKind, Class, Label, Model};
use crate::scalar::Scalar;

impl<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize> Model<T, N, M, S, K> {
    /// Writes an empty model (no classes, as [`Model::new`]) into `slot` and returns it: for a
    /// model in a `static`, or in memory allocated by the caller, without building it on the
    /// stack first.
    pub fn init_in_place(slot: &mut MaybeUninit<Self>, epsilon: T, fade_radius: T) -> &mut Self {
        let p = slot.as_mut_ptr();
        // SAFETY: `p` points to memory valid for writes of a whole `Self` (it comes from a
        // `&mut MaybeUninit<Self>`); each field is written exactly once through `addr_of_mut!`,
        // which creates no reference to uninitialised data. After the three writes every field
        // of the struct is initialised (an empty `heapless::Vec` is its length alone: its element
        // storage is `MaybeUninit`), so the reference returned is to a valid `Self`.
        unsafe {
            addr_of_mut!((*p).epsilon).write(epsilon);
            addr_of_mut!((*p).fade_radius).write(fade_radius);
            addr_of_mut!((*p).classes).write(Vec::new());
            &mut *p
        }
    }

    /// An empty model on the heap (no classes, ε and the fade radius 0), allocated and
    /// initialised in place: the model never passes through the stack, whatever its capacity.
    /// [`Model::read_into`] then decodes a file into it.
    #[cfg(feature = "std")]
    #[must_use]
    pub fn boxed() -> alloc::boxed::Box<Self> {
        let mut b = alloc::boxed::Box::<Self>::new_uninit();
        Self::init_in_place(&mut b, T::ZERO, T::ZERO);
        // SAFETY: `init_in_place` initialised every field of the allocation.
        unsafe { b.assume_init() }
    }
}

/// Appends an empty class (empty label, zero vectors and matrices, precision 1, a linear base DS
/// without components) to `classes` and returns it; `None` if the list is full.
pub(crate) fn push_empty_class<T: Scalar, const N: usize, const M: usize, const S: usize, const K: usize>(
    classes: &mut Vec<Class<T, N, S, K>, M>,
) -> Option<&mut Class<T, N, S, K>> {
    let len = classes.len();
    let p: *mut Class<T, N, S, K> = classes.spare_capacity_mut().first_mut()?.as_mut_ptr();
    // SAFETY: `p` is the first unused element of the vector's storage: valid for writes, not
    // aliased (no reference to it exists; the borrow that produced it has ended). Every field of
    // `Class` (and of its `BaseDs`) is written once through `addr_of_mut!`; then the element is
    // fully initialised and `set_len(len + 1)` (≤ the capacity, since a spare slot existed) makes
    // it part of the vector.
    unsafe {
        addr_of_mut!((*p).label).write(Label::new());
        addr_of_mut!((*p).attractor).write([T::ZERO; N]);
        addr_of_mut!((*p).precision).write(T::ONE);
        addr_of_mut!((*p).bias).write(T::ZERO);
        addr_of_mut!((*p).gamma).write([T::ZERO; N]);
        addr_of_mut!((*p).curvature).write([[T::ZERO; N]; N]);
        addr_of_mut!((*p).centres).write(Vec::new());
        addr_of_mut!((*p).base.kind).write(BaseDsKind::Linear);
        addr_of_mut!((*p).base.p).write([[T::ZERO; N]; N]);
        addr_of_mut!((*p).base.components).write(Vec::new());
        classes.set_len(len + 1);
    }
    classes.last_mut()
}
