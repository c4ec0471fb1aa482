//! Sequence numbers from a peer, classified: the next one, a gap of lost samples, a jump (a
//! peer that restarted or a hostile number), a duplicate, or one that goes back (reordered).
//! Counters built from them saturate and never trust a peer's arithmetic: one sample with
//! tick 2^63, or 200 copies of one, is one jump or 199 duplicates, not billions lost.

/// A step larger than this many samples, forward or back, is a jump (a peer that restarted,
/// a reset, or garbage): counted once, not as that many losses, and the sequence goes on from
/// it (so one hostile number cannot make every later sample look old).
pub const MAX_GAP: u64 = 100_000;

/// What one sequence number was, relative to the last one accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqClass {
    /// The first one seen.
    First,
    /// The next one.
    Next,
    /// `n` samples (at most [`MAX_GAP`]) were lost before it.
    Gap(u64),
    /// Forward or back by more than [`MAX_GAP`]: the sequence restarted or is not to be
    /// trusted.
    Jump,
    /// The same as the last one.
    Duplicate,
    /// Older than the last one (by at most [`MAX_GAP`]).
    Reordered,
}

impl SeqClass {
    /// Whether the sample moves the sequence forward (and should be used).
    pub fn is_new(self) -> bool {
        matches!(
            self,
            SeqClass::First | SeqClass::Next | SeqClass::Gap(_) | SeqClass::Jump
        )
    }
}

/// Counts of a peer's sequence numbers by class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqCounts {
    /// Samples lost in gaps (each gap at most [`MAX_GAP`]).
    pub lost: u64,
    /// Jumps.
    pub jumps: u64,
    /// Duplicates.
    pub duplicates: u64,
    /// Samples older than the last one.
    pub reordered: u64,
}

/// Tracks one peer's sequence numbers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqTracker {
    last: Option<u64>,
    /// The counts so far.
    pub counts: SeqCounts,
}

impl SeqTracker {
    /// Classifies `seq` of a never-wrapping 64-bit sequence (ticks) and counts it; only new
    /// samples move the tracker forward.
    pub fn observe(&mut self, seq: u64) -> SeqClass {
        let class = match self.last {
            None => SeqClass::First,
            Some(l) if seq == l => SeqClass::Duplicate,
            Some(l) if seq < l && l - seq <= MAX_GAP => SeqClass::Reordered,
            Some(l) if seq < l => SeqClass::Jump,
            Some(l) => classify_forward(seq - l),
        };
        self.count(class, seq);
        class
    }

    /// Classifies `seq` of a 32-bit sequence that wraps (a UDP frame counter): forward means
    /// less than 2^31 ahead, modulo 2^32.
    pub fn observe_wrapping(&mut self, seq: u32) -> SeqClass {
        let class = match self.last {
            None => SeqClass::First,
            Some(l) => {
                let d = seq.wrapping_sub(l as u32);
                if d == 0 {
                    SeqClass::Duplicate
                } else if d >= 1 << 31 {
                    if u64::from(d.wrapping_neg()) <= MAX_GAP {
                        SeqClass::Reordered
                    } else {
                        SeqClass::Jump
                    }
                } else {
                    classify_forward(u64::from(d))
                }
            }
        };
        self.count(class, u64::from(seq));
        class
    }

    fn count(&mut self, class: SeqClass, seq: u64) {
        let c = &mut self.counts;
        match class {
            SeqClass::Gap(n) => c.lost = c.lost.saturating_add(n),
            SeqClass::Jump => c.jumps = c.jumps.saturating_add(1),
            SeqClass::Duplicate => c.duplicates = c.duplicates.saturating_add(1),
            SeqClass::Reordered => c.reordered = c.reordered.saturating_add(1),
            SeqClass::First | SeqClass::Next => {}
        }
        if class.is_new() {
            self.last = Some(seq);
        }
    }

    /// The last new sequence number.
    pub fn last(&self) -> Option<u64> {
        self.last
    }

    /// Takes `seq` as the sequence's new position whatever it is (a receiver that refused a
    /// run of old samples decides the peer restarted), counted as a jump.
    pub fn resync(&mut self, seq: u64) {
        self.counts.jumps = self.counts.jumps.saturating_add(1);
        self.last = Some(seq);
    }
}

fn classify_forward(d: u64) -> SeqClass {
    match d {
        1 => SeqClass::Next,
        d if d - 1 <= MAX_GAP => SeqClass::Gap(d - 1),
        _ => SeqClass::Jump,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds `seqs` to a fresh tracker; checks the classes and the counts.
    fn check(seqs: &[u64], want: &[SeqClass], counts: SeqCounts) {
        let mut t = SeqTracker::default();
        let got: Vec<SeqClass> = seqs.iter().map(|s| t.observe(*s)).collect();
        assert_eq!(got, want, "{seqs:?}");
        assert_eq!(t.counts, counts, "{seqs:?}");
    }

    #[test]
    fn ticks_are_classified_and_counts_stay_sane() {
        use SeqClass::*;
        let none = SeqCounts::default();
        check(&[5, 6, 7], &[First, Next, Next], none);
        check(&[5, 8], &[First, Gap(2)], SeqCounts { lost: 2, ..none });
        check(
            &[5, 5, 5, 6],
            &[First, Duplicate, Duplicate, Next],
            SeqCounts {
                duplicates: 2,
                ..none
            },
        );
        check(
            &[5, 7, 6, 8],
            &[First, Gap(1), Reordered, Next],
            SeqCounts {
                lost: 1,
                reordered: 1,
                ..none
            },
        );
        // A hostile tick far ahead is one jump, and the sequence goes on from it; coming back
        // from it is a jump too (a restart), not a stream of reordered samples.
        check(
            &[5, 1 << 63, (1 << 63) + 1, 6, 7],
            &[First, Jump, Next, Jump, Next],
            SeqCounts { jumps: 2, ..none },
        );
        check(
            &[u64::MAX, 0],
            &[First, Jump],
            SeqCounts { jumps: 1, ..none },
        );
    }

    #[test]
    fn wrapping_frame_counters() {
        let mut t = SeqTracker::default();
        for s in [u32::MAX - 1, u32::MAX, 0, 1] {
            assert!(t.observe_wrapping(s).is_new());
        }
        assert_eq!(t.counts, SeqCounts::default());
        assert_eq!(t.observe_wrapping(4), SeqClass::Gap(2));
        assert_eq!(t.observe_wrapping(4), SeqClass::Duplicate);
        assert_eq!(t.observe_wrapping(3), SeqClass::Reordered);
        // 200 copies of one frame: 199 duplicates, nothing lost.
        let mut t = SeqTracker::default();
        for _ in 0..200 {
            t.observe_wrapping(77);
        }
        assert_eq!(t.counts.duplicates, 199);
        assert_eq!(t.counts.lost, 0);
    }
}
