//! How every stage takes an attitude command: the one rule, in one place, for the solver
//! (what it plans to) and the foot estimator (its tilt axis).
//!
//! A command supersedes the one in force when it was issued no earlier (the newest issue time
//! wins, so the launcher's re-send of its scenario command every 50 ms never undoes a newer
//! command, and a restarted stage that hears several publishers' last commands at once takes
//! the newest). A peer's clock is trusted only so far: a command dated more than
//! [`MAX_AHEAD_NS`] after the receiving stage's own clock is refused and counted, so no
//! publisher can date a command into the future and lock every later one out. The decision is
//! in the stage's output (its `command_id`), which a replay applies as recorded.

use minslip_messages::attitude_command::AttitudeCommand;

/// How far a command's issue time may be ahead of the receiving stage's clock, ns.
pub const MAX_AHEAD_NS: u64 = 50_000_000;

/// What a stage does with a command it receives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    /// It is the command in force now.
    Taken,
    /// Issued before the one in force: kept out.
    Older,
    /// Dated more than [`MAX_AHEAD_NS`] after `now`: refused (and counted by the stage).
    Future,
}

/// What `c`, received at `now_ns`, does against the command in force `current`.
pub fn offer(current: &AttitudeCommand, c: &AttitudeCommand, now_ns: u64) -> Offer {
    if c.issued_ns > now_ns.saturating_add(MAX_AHEAD_NS) {
        Offer::Future
    } else if c.issued_ns >= current.issued_ns {
        Offer::Taken
    } else {
        Offer::Older
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(command_id: u64, issued_ns: u64) -> AttitudeCommand {
        AttitudeCommand {
            command_id,
            issued_ns,
            ..AttitudeCommand::default()
        }
    }

    #[test]
    fn the_newest_wins_but_never_one_from_the_future() {
        let now = 10_000_000_000;
        let held = at(1, now - 1_000_000);
        assert_eq!(offer(&held, &at(2, now - 500_000), now), Offer::Taken);
        // A re-send of an older command does not undo the one in force.
        assert_eq!(offer(&held, &at(0, now - 2_000_000), now), Offer::Older);
        // Dated 1000 s ahead: refused, whatever it would supersede.
        assert_eq!(
            offer(&held, &at(9, now + 1_000_000_000_000), now),
            Offer::Future
        );
        // Within the margin (clocks of one host, a publisher a little ahead): taken.
        assert_eq!(offer(&held, &at(3, now + MAX_AHEAD_NS), now), Offer::Taken);
        assert_eq!(
            offer(&held, &at(4, now + MAX_AHEAD_NS + 1), now),
            Offer::Future
        );
        // Near the end of the clock's range, no overflow.
        assert_eq!(offer(&held, &at(5, u64::MAX), u64::MAX - 1), Offer::Taken);
    }
}
