//! The memory map (`memory.x` reserves the same numbers; a test reads it).
//!
//! The STM32G474RE's 512 KB of flash in dual-bank mode (option bit DBANK = 1, the factory
//! setting): two banks of 256 KB in 2 KB pages, programmed in 64-bit double words. Bank 1
//! (0x0800_0000) holds the program and its constants, bank 2 (0x0804_0000) the model store. The
//! G4 reads one bank while it erases or programs the other (read-while-write, RM0440 §3.3.8), so
//! the control interrupt, whose code and constants are all in bank 1, runs on while a model page
//! in bank 2 is erased (up to 24.5 ms) or a double word programmed (up to 91 µs). Only a read of
//! bank 2 itself stalls until the operation ends: the flash adapter reads it only while its
//! queue is empty ([`crate::flash_queue`], [`crate::hold`]).
//!
//! Model area (bank 2, offsets from [`MODEL_AREA`]):
//!
//! ```text
//! offset   size    what
//! 0x00000  32 KB   slot A image (the first SLOT_LEN bytes used)
//! 0x08000  32 KB   slot B image
//! 0x10000   2 KB   slot A metadata page
//! 0x10800   2 KB   slot B metadata page
//! 0x11000          end (68 KB); the rest of bank 2 is free
//! ```
//!
//! RAM: SRAM1 (80 KB), SRAM2 (16 KB) and the CCM SRAM's data alias (32 KB at 0x2001_8000) are
//! contiguous: one 128 KB region. Nothing uses DMA (the FDCAN has its own message RAM), so the
//! CCM SRAM's lack of DMA access does not matter.

use asvm_firmware::can::msg::flash::Slot;
use asvm_firmware::flash::Region;

use crate::profile::SLOT_LEN;

/// Start of the flash (bank 1).
pub const FLASH_BASE: u32 = 0x0800_0000;
/// Bytes of one bank in dual-bank mode.
pub const BANK_LEN: u32 = 256 * 1024;
/// Start of bank 2: the model area.
pub const MODEL_AREA: u32 = FLASH_BASE + BANK_LEN;
/// Erase page (dual-bank mode).
pub const PAGE: usize = 2048;
/// Programming unit: one 64-bit double word (with its ECC byte).
pub const DOUBLE_WORD: usize = 8;
/// The window reserved for each slot's image.
pub const IMAGE_WINDOW: usize = 32 * 1024;
/// Slot A's image, from the model area's start.
pub const IMAGE_A: usize = 0;
/// Slot B's image.
pub const IMAGE_B: usize = IMAGE_WINDOW;
/// Slot A's metadata page.
pub const META_A: usize = 2 * IMAGE_WINDOW;
/// Slot B's metadata page.
pub const META_B: usize = META_A + PAGE;
/// Bytes of the model area.
pub const MODEL_AREA_LEN: usize = META_B + PAGE;
/// RAM: SRAM1 + SRAM2 + CCM SRAM (data alias), contiguous.
pub const RAM_BASE: u32 = 0x2000_0000;
/// Bytes of RAM.
pub const RAM_LEN: usize = 128 * 1024;
/// Bytes of flash.
pub const FLASH_LEN: usize = 512 * 1024;

const _: () = assert!(SLOT_LEN <= IMAGE_WINDOW && SLOT_LEN.is_multiple_of(PAGE));
const _: () = assert!(IMAGE_WINDOW.is_multiple_of(PAGE) && MODEL_AREA_LEN <= BANK_LEN as usize);

/// Where a region of the store lies: (offset from [`MODEL_AREA`], length in bytes).
#[must_use]
pub const fn region_span(region: Region) -> (usize, usize) {
    match region {
        Region::Image(Slot::A) => (IMAGE_A, SLOT_LEN),
        Region::Image(Slot::B) => (IMAGE_B, SLOT_LEN),
        Region::Meta(Slot::A) => (META_A, PAGE),
        Region::Meta(Slot::B) => (META_B, PAGE),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `ORIGIN` and `LENGTH` of a region of `memory.x`, in bytes.
    fn memory_x(name: &str) -> (u64, u64) {
        let text = include_str!("../memory.x");
        let line = text
            .lines()
            .map(str::trim)
            .find(|l| l.split_whitespace().next() == Some(name) && l.contains("ORIGIN"))
            .unwrap_or_else(|| panic!("memory.x has no region {name}"));
        let field = |key: &str| -> u64 {
            let rest = &line[line.find(key).unwrap() + key.len()..];
            let v = rest.trim_start_matches([' ', '=']).split([',', ' ']).next().unwrap();
            if let Some(k) = v.strip_suffix('K') {
                k.parse::<u64>().unwrap() * 1024
            } else {
                u64::from_str_radix(v.trim_start_matches("0x"), 16).unwrap()
            }
        };
        (field("ORIGIN"), field("LENGTH"))
    }

    #[test]
    fn memory_x_reserves_what_the_adapter_uses() {
        assert_eq!(memory_x("FLASH"), (u64::from(FLASH_BASE), u64::from(BANK_LEN)), "code is bank 1 exactly");
        assert_eq!(memory_x("MODELS"), (u64::from(MODEL_AREA), MODEL_AREA_LEN as u64));
        assert_eq!(memory_x("RAM"), (u64::from(RAM_BASE), RAM_LEN as u64));
    }

    #[test]
    fn regions_are_disjoint_page_aligned_and_inside_bank_2() {
        let spans =
            [Slot::A, Slot::B].into_iter().flat_map(|s| [region_span(Region::Image(s)), region_span(Region::Meta(s))]);
        let mut spans: Vec<(usize, usize)> = spans.collect();
        spans.sort_unstable();
        for w in spans.windows(2) {
            assert!(w[0].0 + w[0].1 <= w[1].0, "{w:?} overlap");
        }
        for (start, len) in spans {
            assert_eq!(start % PAGE, 0);
            assert_eq!(len % PAGE, 0);
            assert!(start + len <= MODEL_AREA_LEN);
        }
    }
}
