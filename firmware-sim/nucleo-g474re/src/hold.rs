//! Back-pressure on the model flash: the base bus gives the firmware a flash frame only when the
//! flash is idle, and at most one per control cycle.
//!
//! The transfer is stop-and-wait (`docs/model-flash.md`): the host sends the next frame after the
//! status of the last one. Holding a `FlashBegin`/`FlashData`/`FlashEnd` frame back while the
//! worker still erases or programs ([`crate::flash_queue`]) delays that status, and so the host,
//! by at most one page erase (≤ 24.5 ms, well inside the host's acknowledgement timeout), while
//! every other frame passes at once. The firmware then never meets a full queue, and its reads of
//! the flash (the retry comparison, the check after `FlashEnd`) find the flash idle. The firmware
//! acts on one flash frame per cycle and drops further ones (`flash_deferred`): held frames come
//! out one per cycle, in their order, instead.

use asvm_firmware::can::ids::{FLASH_BEGIN, FLASH_DATA, FLASH_END};
use asvm_firmware::can::{BusError, CanFrame};
use heapless::Deque;

/// True for the frames the flash host sends to the controller.
#[must_use]
pub const fn is_flash_request(id: u16) -> bool {
    matches!(id, FLASH_BEGIN | FLASH_END | FLASH_DATA)
}

/// Flash frames waiting for the flash, up to `N`; more are dropped (counted), as a lost frame
/// the host sends again.
#[derive(Debug, Default)]
pub struct FlashHold<const N: usize> {
    held: Deque<CanFrame, N>,
    given: bool,
    dropped: u32,
}

impl<const N: usize> FlashHold<N> {
    /// Empty.
    #[must_use]
    pub const fn new() -> Self {
        FlashHold { held: Deque::new(), given: false, dropped: 0 }
    }

    /// A control cycle begins: one flash frame may go out again.
    pub fn new_cycle(&mut self) {
        self.given = false;
    }

    /// Flash frames dropped because `N` were held.
    #[must_use]
    pub const fn dropped(&self) -> u32 {
        self.dropped
    }

    /// Flash frames held now.
    #[must_use]
    pub fn held(&self) -> usize {
        self.held.len()
    }

    /// The next frame for the firmware: a held flash frame if the flash is idle (`flash_idle`) and
    /// none went out this cycle, else the next frame of `next` (the driver's queue), flash frames
    /// among them held back.
    ///
    /// # Errors
    /// Whatever `next` reports.
    pub fn receive(
        &mut self,
        flash_idle: bool,
        mut next: impl FnMut() -> Result<Option<CanFrame>, BusError>,
    ) -> Result<Option<CanFrame>, BusError> {
        let may_give = flash_idle && !self.given;
        if may_give {
            if let Some(f) = self.held.pop_front() {
                self.given = true;
                return Ok(Some(f));
            }
        }
        loop {
            let Some(frame) = next()? else { return Ok(None) };
            if !is_flash_request(frame.id()) {
                return Ok(Some(frame));
            }
            if may_give && !self.given {
                self.given = true;
                return Ok(Some(frame));
            }
            if self.held.push_back(frame).is_err() {
                self.dropped = self.dropped.saturating_add(1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use asvm_firmware::can::ids::{FEEDBACK_BASE, OBJECT_POSE};

    fn frame(id: u16, tag: u8) -> CanFrame {
        CanFrame::new_fd(id, &[tag; 12]).unwrap()
    }

    fn run(hold: &mut FlashHold<2>, idle: bool, queue: &mut Vec<CanFrame>) -> Vec<(u16, u8)> {
        let mut out = Vec::new();
        while let Some(f) = hold.receive(idle, || Ok((!queue.is_empty()).then(|| queue.remove(0)))).unwrap() {
            out.push((f.id(), f.data()[0]));
        }
        out
    }

    #[test]
    fn flash_frames_wait_for_the_flash_and_come_out_one_per_cycle_in_order() {
        let mut hold = FlashHold::<2>::new();
        let mut bus =
            vec![frame(FEEDBACK_BASE + 0x21, 1), frame(FLASH_DATA, 2), frame(OBJECT_POSE, 3), frame(FLASH_DATA, 4)];
        // Busy: everything but the flash frames passes.
        hold.new_cycle();
        assert_eq!(run(&mut hold, false, &mut bus), [(FEEDBACK_BASE + 0x21, 1), (OBJECT_POSE, 3)]);
        assert_eq!(hold.held(), 2);
        // A third while two are held: dropped.
        bus.push(frame(FLASH_END, 5));
        hold.new_cycle();
        assert_eq!(run(&mut hold, false, &mut bus), []);
        assert_eq!(hold.dropped(), 1);
        // Idle: the oldest held frame, one per cycle; a new flash frame joins the queue behind them.
        bus.push(frame(FLASH_BEGIN, 6));
        hold.new_cycle();
        assert_eq!(run(&mut hold, true, &mut bus), [(FLASH_DATA, 2)]);
        hold.new_cycle();
        assert_eq!(run(&mut hold, true, &mut bus), [(FLASH_DATA, 4)]);
        hold.new_cycle();
        assert_eq!(run(&mut hold, true, &mut bus), [(FLASH_BEGIN, 6)]);
        // Nothing held, idle: a flash frame passes at once, the second of the cycle waits.
        bus.extend([frame(FLASH_DATA, 7), frame(FLASH_DATA, 8), frame(FEEDBACK_BASE + 0x22, 9)]);
        hold.new_cycle();
        assert_eq!(run(&mut hold, true, &mut bus), [(FLASH_DATA, 7), (FEEDBACK_BASE + 0x22, 9)]);
        assert_eq!(hold.held(), 1);
    }

    #[test]
    fn bus_errors_pass_through() {
        let mut hold = FlashHold::<2>::new();
        assert_eq!(hold.receive(true, || Err(BusError::BusOff)), Err(BusError::BusOff));
    }
}
