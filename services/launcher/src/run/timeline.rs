//! The scenario played against the loop's clock: attitude commands and injected faults, each
//! when its time comes.

use minslip_messages::ServiceId;
use minslip_messages::attitude_command::{AttitudeCommand, source};
use minslip_messages::fault::{Fault, kind};
use minslip_rig::scenario::{FaultKind, Scenario};

/// What is due now.
#[derive(Debug, Clone, PartialEq)]
pub enum Due {
    /// Publish this attitude command.
    Command(AttitudeCommand),
    /// Publish this fault (the services apply it).
    Fault(Fault),
    /// Send this signal to this service (kill, stop).
    Signal(ServiceId, i32),
}

/// The scenario's timeline.
#[derive(Debug)]
pub struct Timeline<'a> {
    scenario: &'a Scenario,
    next_cmd: usize,
    next_fault: usize,
    fault_id: u64,
    /// The last command published (re-sent to late joiners).
    pub last_command: Option<AttitudeCommand>,
}

impl<'a> Timeline<'a> {
    /// The timeline of `scenario`, nothing played yet.
    pub fn new(scenario: &'a Scenario) -> Self {
        Self {
            scenario,
            next_cmd: 0,
            next_fault: 0,
            fault_id: 0,
            last_command: None,
        }
    }

    /// The next thing due `elapsed_s` after the start (`now_ns` on the clock), with what to
    /// say of it in the supervision events (`fault:<kind>`, what it aims at) when a fault.
    pub fn next_due(
        &mut self,
        elapsed_s: f64,
        now_ns: u64,
    ) -> Option<(Due, Option<(crate::group::EventKind, String)>)> {
        let s = self.scenario;
        if let Some(c) = s
            .commands
            .get(self.next_cmd)
            .filter(|c| c.at_s <= elapsed_s)
        {
            self.next_cmd += 1;
            let cmd = AttitudeCommand {
                command_id: self.next_cmd as u64,
                issued_ns: now_ns,
                pitch_rad: c.pitch_rad,
                roll_rad: c.roll_rad,
                source: source::SCENARIO,
                steps: c.steps,
            };
            self.last_command = Some(cmd);
            return Some((Due::Command(cmd), None));
        }
        let f = s
            .faults
            .get(self.next_fault)
            .filter(|f| f.at_s <= elapsed_s)?;
        self.next_fault += 1;
        let (name, what) = f.kind.describe();
        let event = Some((crate::group::EventKind::Fault(name), what));
        let due = match &f.kind {
            FaultKind::Kill { service } => Due::Signal(*service, libc::SIGKILL),
            FaultKind::Stop { service } => Due::Signal(*service, libc::SIGSTOP),
            k => {
                self.fault_id += 1;
                let (kind, target, count, value) = message(k);
                Due::Fault(Fault {
                    fault_id: self.fault_id,
                    kind,
                    target,
                    count,
                    _pad: 0,
                    value,
                })
            }
        };
        Some((due, event))
    }
}

/// The fault message of `k` (kind, target, count, value).
fn message(k: &FaultKind) -> (u32, u32, u32, f64) {
    match k {
        FaultKind::StallActuator { leg } => (kind::STALL_ACTUATOR, *leg as u32, 0, 0.0),
        FaultKind::UnstallActuator { leg } => (kind::UNSTALL, *leg as u32, 0, 0.0),
        FaultKind::DropFrames { count } => (kind::DROP_FRAMES, 0, *count, 0.0),
        FaultKind::Nan { field, count } => (kind::NAN_FIELD, *field, *count, 0.0),
        FaultKind::Delay {
            service,
            count,
            delay_us,
        } => (kind::DELAY, service.code().0, *count, *delay_us),
        // Signals, not messages (handled by the caller).
        FaultKind::Kill { .. } | FaultKind::Stop { .. } => (0, 0, 0, 0.0),
    }
}
