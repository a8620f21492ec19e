//! The host side of the model flash (`docs/can-protocol.md` §7): sends a signed image as
//! `FlashBegin`, `FlashData` segments and `FlashEnd`, stop-and-wait, each frame retried after
//! [`ACK_TIMEOUT`] up to [`RETRIES`] times, and follows the firmware's `NextSeq`. While the
//! firmware checks the image (phase Verifying, in slices between its control cycles: seconds for
//! a large model) the end is repeated after each acknowledgement timeout as a poll, answered
//! Verifying until the result comes. `asvm flash` runs it on SocketCAN; the lock-step tests run
//! it on the in-process bus.

use crate::can::message::Message;
use crate::can::msg::flash::{
    Crc32, FlashAction, FlashBeginRepr, FlashDataRepr, FlashEndRepr, FlashPhase, FlashReason, FlashStatusRepr, Slot,
    SEGMENT_PAYLOAD,
};
use crate::time::{Duration, Instant};

/// Time to wait for a `FlashStatus` before sending again.
pub const ACK_TIMEOUT: Duration = Duration::from_millis(50);
/// Resends of one frame before giving up.
pub const RETRIES: u32 = 3;

/// How a transfer ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlashOutcome {
    /// Verified and running from `slot`.
    Activated {
        /// The now active slot.
        slot: Option<Slot>,
    },
    /// Verified and stored, not activated (`VerifyOnly`).
    Verified,
    /// Refused by the firmware with `reason`, in `phase` (the old model keeps running).
    Refused {
        /// The reason code.
        reason: FlashReason,
        /// What the sender was doing.
        stage: Stage,
    },
    /// No answer after the retries.
    NoAnswer {
        /// What the sender was waiting for.
        stage: Stage,
    },
    /// The image cannot be sent (empty or more than 65 535 segments).
    BadImage,
}

/// The sender's stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// `FlashBegin` sent.
    Begin,
    /// Data segments.
    Data,
    /// `FlashEnd` sent.
    End,
    /// Verified; waiting for the switch at a cycle boundary.
    Activation,
}

/// What to do after [`FlashSender::step`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SenderStep {
    /// Transmit this message (base bus).
    Send(Message),
    /// Nothing to send now.
    Wait,
    /// Finished.
    Done(FlashOutcome),
}

/// Counters of a transfer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SenderStats {
    /// Frames sent, including resends.
    pub frames: u32,
    /// Resends after a timeout.
    pub resends: u32,
    /// `BadSequence` answers followed.
    pub resyncs: u32,
}

/// The stop-and-wait sender of one image.
#[derive(Clone, Debug)]
pub struct FlashSender<'a> {
    image: &'a [u8],
    crc: u32,
    action: FlashAction,
    format_version: u16,
    stage: Stage,
    next_seq: u16,
    last: Option<Message>,
    /// When the last frame went out (or the last answer came, while waiting).
    last_at: Instant,
    tries: u32,
    done: Option<FlashOutcome>,
    stats: SenderStats,
    ack_timeout: Duration,
}

impl<'a> FlashSender<'a> {
    /// A transfer of `image` (a signed model image) ending with `action`.
    #[must_use]
    pub fn new(image: &'a [u8], action: FlashAction) -> Self {
        let segments = image.len().div_ceil(SEGMENT_PAYLOAD);
        let bad = image.is_empty() || segments > usize::from(u16::MAX) || u32::try_from(image.len()).is_err();
        Self {
            image,
            crc: Crc32::of(image),
            action,
            format_version: asvm_core::format::FORMAT_VERSION,
            stage: Stage::Begin,
            next_seq: 0,
            last: None,
            last_at: Instant::ZERO,
            tries: 0,
            done: bad.then_some(FlashOutcome::BadImage),
            stats: SenderStats::default(),
            ack_timeout: ACK_TIMEOUT,
        }
    }

    /// Wait this long for each answer instead of [`ACK_TIMEOUT`] (a slow or emulated link); at
    /// least 1 µs.
    #[must_use]
    pub fn with_ack_timeout(mut self, timeout: Duration) -> Self {
        self.ack_timeout = timeout.max(Duration::from_micros(1));
        self
    }

    /// Announce another format version in `FlashBegin` (for refusal tests).
    #[must_use]
    pub fn with_format_version(mut self, v: u16) -> Self {
        self.format_version = v;
        self
    }

    /// Counters.
    #[must_use]
    pub fn stats(&self) -> SenderStats {
        self.stats
    }

    /// Segments already acknowledged.
    #[must_use]
    pub fn acknowledged(&self) -> u16 {
        self.next_seq
    }

    fn segments(&self) -> u16 {
        self.image.len().div_ceil(SEGMENT_PAYLOAD) as u16
    }

    fn data(&self, seq: u16) -> Option<Message> {
        let start = usize::from(seq) * SEGMENT_PAYLOAD;
        let end = (start + SEGMENT_PAYLOAD).min(self.image.len());
        FlashDataRepr::new(seq, self.image.get(start..end)?).map(Message::FlashData)
    }

    fn next_frame(&self) -> Option<Message> {
        match self.stage {
            Stage::Begin => Some(Message::FlashBegin(FlashBeginRepr {
                image_size: self.image.len() as u32,
                image_crc: self.crc,
                slot: None,
                resume: false,
                format_version: self.format_version,
            })),
            Stage::Data => self.data(self.next_seq),
            Stage::End => Some(Message::FlashEnd(FlashEndRepr {
                segment_count: self.segments(),
                image_crc: self.crc,
                action: self.action,
            })),
            Stage::Activation => None,
        }
    }

    fn finish(&mut self, outcome: FlashOutcome) -> SenderStep {
        self.done = Some(outcome);
        SenderStep::Done(outcome)
    }

    fn emit(&mut self, now: Instant) -> SenderStep {
        match self.next_frame() {
            Some(m) => {
                self.last = Some(m);
                self.last_at = now;
                self.tries = 0;
                self.stats.frames += 1;
                SenderStep::Send(m)
            }
            None => {
                self.last = None;
                self.last_at = now;
                self.tries = 0;
                SenderStep::Wait
            }
        }
    }

    /// Advance at `now` (any monotonic clock, the same on every call) with the `FlashStatus`
    /// just received, if any.
    pub fn step(&mut self, now: Instant, status: Option<&FlashStatusRepr>) -> SenderStep {
        if let Some(d) = self.done {
            return SenderStep::Done(d);
        }
        if let Some(st) = status {
            return self.on_status(now, st);
        }
        if self.last.is_none() && self.stage == Stage::Begin {
            return self.emit(now);
        }
        if now.saturating_duration_since(self.last_at) < self.ack_timeout {
            return SenderStep::Wait;
        }
        if self.tries >= RETRIES {
            let stage = self.stage;
            return self.finish(FlashOutcome::NoAnswer { stage });
        }
        self.tries += 1;
        self.last_at = now;
        match self.last {
            Some(m) => {
                self.stats.frames += 1;
                self.stats.resends += 1;
                SenderStep::Send(m)
            }
            None => SenderStep::Wait,
        }
    }

    fn on_status(&mut self, now: Instant, st: &FlashStatusRepr) -> SenderStep {
        let stage = self.stage;
        if st.reason == FlashReason::BadSequence && stage == Stage::Data {
            self.stats.resyncs += 1;
            self.next_seq = st.next_seq;
            return self.emit(now);
        }
        if st.reason != FlashReason::Ok {
            return self.finish(FlashOutcome::Refused { reason: st.reason, stage });
        }
        match stage {
            Stage::Begin | Stage::Data => {
                if stage == Stage::Data {
                    self.next_seq = st.next_seq;
                }
                self.stage = if self.next_seq >= self.segments() { Stage::End } else { Stage::Data };
                if st.phase != FlashPhase::Receiving {
                    return SenderStep::Wait; // a stray status (e.g. of an earlier session)
                }
                self.emit(now)
            }
            Stage::End | Stage::Activation => match (st.phase, self.action) {
                (FlashPhase::Activated, _) => self.finish(FlashOutcome::Activated { slot: st.active_slot }),
                (FlashPhase::Verifying, _) if stage == Stage::End => {
                    // Still checking: poll again (the end) after the acknowledgement timeout.
                    self.last_at = now;
                    self.tries = 0;
                    SenderStep::Wait
                }
                (FlashPhase::Verified, FlashAction::VerifyOnly) => self.finish(FlashOutcome::Verified),
                (FlashPhase::Verified, _) => {
                    self.stage = Stage::Activation;
                    self.emit(now)
                }
                (FlashPhase::Idle, FlashAction::Abort) => {
                    self.finish(FlashOutcome::Refused { reason: FlashReason::Aborted, stage })
                }
                _ => SenderStep::Wait,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const US: Duration = Duration::from_micros(1);

    #[test]
    fn a_frame_is_resent_after_the_ack_timeout_and_not_before() {
        let image = [7u8; 100];
        let mut s = FlashSender::new(&image, FlashAction::VerifyOnly);
        let t0 = Instant::from_millis(7);
        let SenderStep::Send(begin) = s.step(t0, None) else { panic!("no FlashBegin") };
        assert!(matches!(begin, Message::FlashBegin(_)));
        let mut sent = t0;
        for resend in 1..=RETRIES {
            assert_eq!(s.step(sent + ACK_TIMEOUT - US, None), SenderStep::Wait, "resend {resend} too early");
            sent = sent + ACK_TIMEOUT;
            assert_eq!(s.step(sent, None), SenderStep::Send(begin), "resend {resend}");
            assert_eq!(s.stats().resends, resend);
        }
        assert_eq!(s.step(sent + ACK_TIMEOUT - US, None), SenderStep::Wait);
        let done = SenderStep::Done(FlashOutcome::NoAnswer { stage: Stage::Begin });
        assert_eq!(s.step(sent + ACK_TIMEOUT, None), done);
        assert_eq!(s.step(Instant::MAX, None), done);
    }

    #[test]
    fn the_ack_timeout_is_settable_at_least_one_microsecond_and_a_clock_going_back_waits() {
        let image = [7u8; 100];
        let slow = Duration::from_secs(2);
        let mut s = FlashSender::new(&image, FlashAction::VerifyOnly).with_ack_timeout(slow);
        let t0 = Instant::from_micros(123);
        let SenderStep::Send(begin) = s.step(t0, None) else { panic!("no FlashBegin") };
        assert_eq!(s.step(t0 + ACK_TIMEOUT, None), SenderStep::Wait);
        assert_eq!(s.step(t0 + slow - US, None), SenderStep::Wait);
        // An earlier `now` (the clock went back) counts as no time passed.
        assert_eq!(s.step(Instant::ZERO, None), SenderStep::Wait);
        assert_eq!(s.step(t0 + slow, None), SenderStep::Send(begin));

        let mut s = FlashSender::new(&image, FlashAction::VerifyOnly).with_ack_timeout(Duration::ZERO);
        let SenderStep::Send(begin) = s.step(t0, None) else { panic!("no FlashBegin") };
        assert_eq!(s.step(t0, None), SenderStep::Wait);
        assert_eq!(s.step(t0 + US, None), SenderStep::Send(begin));
    }
}
