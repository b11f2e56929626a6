//! The sensor frames' clock as the controller judges it (safety invariant I6): each frame's
//! `time_us` against the last accepted one. A repeat is a resend (answered alike, nothing
//! changes); an older stamp is refused, unless the clock keeps going back, which is taken as a
//! restarted host clock; a step forward is the time to integrate over, and one longer than the
//! link timeout is a link loss.

/// Consecutive sensor frames older than the last accepted one after which the controller takes
/// the host's clock as restarted: it follows the new clock and, in flight, enters the link-loss
/// failsafe (it lost track of how long it flew on stale data).
pub const TIME_RESYNC_FRAMES: u32 = 5;
/// Repeats of one stamp after which the host's clock is taken as stuck (a host resends a frame
/// at most 5 times): the frames are flown as fresh ones, a frame interval apart, and in flight
/// the link-loss failsafe begins (a stuck clock froze the motors for as long as it lasted).
pub const STUCK_AFTER_REPEATS: u32 = 8;

/// What a frame's stamp means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stamp {
    /// The same stamp as the last frame: a resend.
    Resend,
    /// Older than the last frame: refused, nothing changes.
    Stale,
    /// A new frame, `gap_s` after the last (`INFINITY` after a resynchronisation; 0 for the
    /// first frame).
    Fresh {
        /// Time since the last accepted frame, s.
        gap_s: f32,
    },
    /// The same stamp again and again: the host's clock is stuck. The frame is flown as if it
    /// came `gap_s` (the last interval) after the last one.
    Stuck {
        /// The last interval between fresh frames, s.
        gap_s: f32,
    },
}

/// The clock's state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameClock {
    last_time_us: Option<u64>,
    stale_in_row: u32,
    repeats_in_row: u32,
    last_gap_s: f32,
}

impl FrameClock {
    /// Judges a frame's stamp and, if it is fresh, takes it as the last.
    pub fn judge(&mut self, time_us: u64) -> Stamp {
        let gap_s = match self.last_time_us {
            Some(t) if t == time_us => {
                self.repeats_in_row = self.repeats_in_row.saturating_add(1);
                if self.repeats_in_row < STUCK_AFTER_REPEATS {
                    return Stamp::Resend;
                }
                return Stamp::Stuck {
                    gap_s: self.last_gap_s,
                };
            }
            Some(t) if time_us > t => (time_us - t) as f32 * 1e-6,
            Some(_) => {
                self.stale_in_row = self.stale_in_row.saturating_add(1);
                if self.stale_in_row < TIME_RESYNC_FRAMES {
                    return Stamp::Stale;
                }
                f32::INFINITY
            }
            None => 0.0,
        };
        self.stale_in_row = 0;
        self.repeats_in_row = 0;
        self.last_time_us = Some(time_us);
        if gap_s.is_finite() && gap_s > 0.0 {
            self.last_gap_s = gap_s;
        }
        Stamp::Fresh { gap_s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_are_judged_as_documented() {
        let mut c = FrameClock::default();
        assert_eq!(c.judge(1_000), Stamp::Fresh { gap_s: 0.0 });
        assert_eq!(c.judge(1_000), Stamp::Resend);
        assert_eq!(c.judge(5_000), Stamp::Fresh { gap_s: 0.004 });
        for _ in 1..TIME_RESYNC_FRAMES {
            assert_eq!(c.judge(2_000), Stamp::Stale);
        }
        assert_eq!(
            c.judge(2_000),
            Stamp::Fresh {
                gap_s: f32::INFINITY
            }
        );
        assert_eq!(c.judge(6_000), Stamp::Fresh { gap_s: 0.004 });
        // A stuck clock: resends first, then frames a frame interval apart.
        for _ in 1..STUCK_AFTER_REPEATS {
            assert_eq!(c.judge(6_000), Stamp::Resend);
        }
        assert_eq!(c.judge(6_000), Stamp::Stuck { gap_s: 0.004 });
        assert_eq!(c.judge(6_000), Stamp::Stuck { gap_s: 0.004 });
        assert_eq!(c.judge(10_000), Stamp::Fresh { gap_s: 0.004 });
    }
}
