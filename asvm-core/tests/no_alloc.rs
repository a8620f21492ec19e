//! Evaluation and parsing never allocate: a counting global allocator watches them. (The
//! stronger, compile-time proof is the thumbv7em build, which has no allocator at all.)
// A global allocator can only be written with `unsafe`; it forwards to `System` unchanged.
#![allow(unsafe_code)]
mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use asvm_core::Evaluation;
use common::*;

struct Counting;

thread_local! {
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations<R>(f: impl FnOnce() -> R) -> (usize, R) {
    let before = COUNT.with(|c| c.get());
    let r = f();
    (COUNT.with(|c| c.get()) - before, r)
}

#[test]
fn the_counter_sees_an_allocation() {
    let (n, v) = allocations(|| vec![1u8, 2, 3]);
    assert_eq!(v.len(), 3);
    assert_eq!(n, 1);
}

#[test]
fn evaluation_and_parsing_do_not_allocate() {
    let m64: M3<f64> = random_model(9, 3, 3);
    let m: M3<f32> = m64.convert();
    let mut buf = vec![0u8; M3::<f32>::MAX_BYTES];
    let len = m.to_bytes(&mut buf).unwrap();
    let mut out = Evaluation::default();
    let points: Vec<[f32; 3]> = (0..1000).map(|i| [i as f32 * 0.003 - 1.5, 0.2, -0.4]).collect();
    let (n, ok) = allocations(|| {
        let mut ok = true;
        for x in &points {
            ok &= m.evaluate_into(x, &mut out).is_ok();
            ok &= m64.evaluate(&x.map(f64::from)).is_ok();
        }
        let parsed = M3::<f32>::from_bytes(&buf[..len]);
        ok &= parsed.is_ok();
        let mut again = [0u8; 8192];
        ok &= parsed.map(|p| p.to_bytes(&mut again).is_ok()).unwrap_or(false);
        ok
    });
    assert!(ok);
    assert_eq!(n, 0, "evaluation, parsing or encoding allocated {n} times");
}
