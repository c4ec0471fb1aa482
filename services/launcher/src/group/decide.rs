//! The supervisor's decisions, as pure functions of what it knows (times, the policy, a
//! member's restarts): whether a heartbeat is late, whether the launcher itself stalled, and
//! what follows a member's death or hang. `Supervisor` does the process handling around them
//! (`try_wait`, `kill`, spawning); the decisions are tested here without processes.

use minslip_messages::ServiceId;
use minslip_rig::{Restart, Supervision};

/// How long the launcher may go without running before the gap is taken for a stall of the
/// machine rather than the services' (see [`super::STALL_NS`]).
pub fn stalled(prev_ns: u64, now_ns: u64, stall_ns: u64) -> Option<u64> {
    let gap = now_ns.saturating_sub(prev_ns);
    (gap > stall_ns).then_some(gap)
}

/// The age of a heartbeat past its timeout, ms (None: on time).
pub fn late(now_ns: u64, last_beat_ns: u64, timeout_ns: u64) -> Option<f64> {
    let age = now_ns.saturating_sub(last_beat_ns);
    (age > timeout_ns).then_some(age as f64 / 1e6)
}

/// What follows a member's death or hang.
#[derive(Debug, Clone, PartialEq)]
pub enum After {
    /// Start it again at this time (after the backoff).
    Restart {
        /// When, ns.
        at_ns: u64,
    },
    /// Give up on it and go on without it (a side service: nothing on the loop waits for it).
    Retire {
        /// Why no restart.
        why: String,
    },
    /// Give up on it and end the run (a loop service).
    Fail {
        /// Why no restart.
        why: String,
    },
}

/// What follows the failure at `now_ns` of `service`, restarted `restarts` times so far,
/// under `policy`.
pub fn after_failure(
    policy: &Supervision,
    service: ServiceId,
    restarts: u32,
    now_ns: u64,
) -> After {
    if policy.restart == Restart::OnFailure && restarts < policy.max_restarts {
        return After::Restart {
            at_ns: now_ns + (policy.backoff_ms * 1e6) as u64,
        };
    }
    let why = match policy.restart {
        Restart::Never => "restart policy never".to_string(),
        Restart::OnFailure => format!(
            "max restarts reached ({restarts} of {})",
            policy.max_restarts
        ),
    };
    if service.is_realtime() {
        After::Fail { why }
    } else {
        After::Retire { why }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(restart: Restart) -> Supervision {
        Supervision {
            restart,
            max_restarts: 3,
            backoff_ms: 100.0,
            heartbeat_timeout_ticks: 200,
        }
    }

    #[test]
    fn a_heartbeat_is_late_only_past_its_timeout() {
        assert_eq!(late(1_000_000_000, 800_000_000, 200_000_000), None);
        assert_eq!(
            late(1_000_000_001, 800_000_000, 200_000_000),
            Some(200.000001)
        );
        // A beat stamped after "now" (taken in another turn) is not late.
        assert_eq!(late(5, 10, 0), None);
        assert_eq!(stalled(0, 20_000_000, 20_000_000), None);
        assert_eq!(stalled(0, 20_000_001, 20_000_000), Some(20_000_001));
        assert_eq!(stalled(10, 5, 1), None);
    }

    #[test]
    fn restarts_until_the_policy_says_stop_then_fail_or_retire() {
        let p = policy(Restart::OnFailure);
        for n in 0..3 {
            assert_eq!(
                after_failure(&p, ServiceId::MszaSolver, n, 1_000),
                After::Restart {
                    at_ns: 1_000 + 100_000_000
                }
            );
        }
        let why = "max restarts reached (3 of 3)".to_string();
        assert_eq!(
            after_failure(&p, ServiceId::MszaSolver, 3, 0),
            After::Fail { why: why.clone() }
        );
        // The mapper is off the loop's path: the run goes on without it.
        assert_eq!(
            after_failure(&p, ServiceId::TerrainMapper, 3, 0),
            After::Retire { why }
        );
        let never = policy(Restart::Never);
        assert_eq!(
            after_failure(&never, ServiceId::ActuatorEmulator, 0, 0),
            After::Fail {
                why: "restart policy never".into()
            }
        );
        assert_eq!(
            after_failure(&never, ServiceId::TerrainMapper, 0, 0),
            After::Retire {
                why: "restart policy never".into()
            }
        );
    }
}
