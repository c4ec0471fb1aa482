//! The run's turn loop: plays the scenario's commands and faults against the loop's clock,
//! supervises the group turn by turn and shows the progress line.

use super::*;

/// Plays a run's scenario against a started group.
pub(super) struct Player<'a, T> {
    pub(super) t: &'a T,
    pub(super) opts: &'a RunOptions,
    pub(super) stop: &'a AtomicBool,
    pub(super) show_progress: bool,
    /// The loop's first tick.
    pub(super) start_ns: u64,
}

impl<T: Connect> Player<'_, T> {
    /// Sends START, then the scenario's commands, faults and signals on time, supervising
    /// the group, until the run's duration or a stop; the group's failure, if it failed.
    pub(super) fn play(
        &mut self,
        sup: &mut Supervisor,
        status: &mut T::Subscriber<Status>,
        outcome: &mut Outcome,
    ) -> Result<Option<crate::group::Failure>> {
        let (opts, start_ns) = (self.opts, self.start_ns);
        let mut commands = self.t.publisher::<AttitudeCommand>()?;
        let mut control = self.t.publisher::<Control>()?;
        let mut faults = self.t.publisher::<Fault>()?;
        let start = Control {
            command: command::START,
            _pad: 0,
            at_ns: start_ns,
        };
        control.publish(&start)?;
        let tty = self.show_progress && {
            // SAFETY: isatty on our own stderr.
            unsafe { libc::isatty(2) == 1 }
        };
        let mut timeline = Timeline::new(&opts.scenario);
        let mut next_refresh = 0u64;
        let mut last_progress = f64::NEG_INFINITY;
        let mut err = std::io::stderr();
        let failure = loop {
            let now = monotonic_ns();
            // Late joiners (restarted services) get START and the command in force: the
            // topics keep their last sample, delivered when the publisher next sends.
            if now >= next_refresh {
                control.publish(&start)?;
                if let Some(c) = &timeline.last_command {
                    commands.publish(c)?;
                    outcome.launcher_published.commands += 1;
                }
                next_refresh = now + REFRESH_NS;
            }
            let elapsed = now.saturating_sub(start_ns) as f64 / 1e9;
            if now >= start_ns && elapsed >= opts.duration_s {
                break None;
            }
            if self.stop.load(Ordering::SeqCst) {
                outcome.interrupted = true;
                break None;
            }
            while let Some((due, event)) = timeline.next_due(elapsed, now) {
                match due {
                    Due::Command(c) => {
                        commands.publish(&c)?;
                        outcome.launcher_published.commands += 1;
                    }
                    Due::Fault(f) => {
                        faults.publish(&f)?;
                        outcome.launcher_published.faults += 1;
                    }
                    Due::Signal(s, sig) => sup.signal(s, sig),
                }
                if let Some((kind, what)) = event {
                    sup.report.events.push(crate::group::Event {
                        at_s: elapsed,
                        service: what.clone(),
                        event: kind,
                        detail: what,
                    });
                }
            }
            if outcome.memory.is_none() && elapsed >= memory::GroupMemory::due_at_s(opts.duration_s)
            {
                let members = sup.members().iter().map(|m| (m.id.name(), m.child.id()));
                outcome.memory = Some(memory::GroupMemory::sample(elapsed, members));
            }
            if let Some(f) = sup.turn(now, elapsed, status)? {
                break Some(f);
            }
            if self.show_progress && elapsed - last_progress >= if tty { 0.25 } else { 5.0 } {
                progress(&mut err, tty, elapsed.max(0.0), opts.duration_s, sup)?;
                last_progress = elapsed;
            }
            std::thread::sleep(Duration::from_millis(2));
        };
        if tty {
            writeln!(err)?;
        }
        Ok(failure)
    }
}

fn progress(
    w: &mut impl Write,
    tty: bool,
    elapsed: f64,
    total: f64,
    sup: &Supervisor,
) -> std::io::Result<()> {
    let actuator = sup.members().iter().find(|m| m.id.is_actuator_side());
    let ticks = actuator.map_or(0, |m| m.status.processed);
    let alive: String = sup
        .members()
        .iter()
        .map(|m| {
            if m.status.state == minslip_messages::status::state::RUNNING {
                '+'
            } else {
                '.'
            }
        })
        .collect();
    let line = format!("[{elapsed:6.1} / {total:.1} s] ticks {ticks:>7}  services {alive}");
    if tty {
        write!(w, "\r{line}")
    } else {
        writeln!(w, "{line}")
    }?;
    w.flush()
}
