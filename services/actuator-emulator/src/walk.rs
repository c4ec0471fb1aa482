//! The walk as the emulator sees it: per step, each foot's true slip, the peak internal
//! force, the smallest stability margin and the pose at the step's end, filed under the step
//! the applied setpoints say is in progress (their `walk` and `step`, the solver's gait
//! planner's). Nothing is allocated per tick: the records are preallocated at start
//! ([`STEPS_KEPT`]), for a walker with a frame drive only.

use minslip_emulator::Emulator;
use minslip_math::MAX_LEGS;
use minslip_messages::setpoints::walk;
use minslip_node::walk_stats::{STEPS_KEPT, StepTruth};

/// One step's figures as they accumulate.
#[derive(Debug, Clone, Copy)]
struct Acc {
    index: u32,
    ticks: u64,
    slip0: [f64; MAX_LEGS],
    slip: [f64; MAX_LEGS],
    force_max_n: f64,
    margin_min_m: f64,
    pose: [f64; 6],
}

/// The steps seen so far.
#[derive(Debug, Default)]
pub struct WalkTruth {
    n: usize,
    current: Option<Acc>,
    done: Vec<Acc>,
    /// Steps seen but not kept (beyond [`STEPS_KEPT`]).
    pub unrecorded: u64,
}

impl WalkTruth {
    /// The records of `emu`'s walk: room for [`STEPS_KEPT`] steps when it has a drive.
    pub fn new(emu: &Emulator, n: usize) -> Self {
        Self {
            n,
            current: None,
            done: Vec::with_capacity(if emu.has_drive() { STEPS_KEPT } else { 0 }),
            unrecorded: 0,
        }
    }

    /// After a physics tick whose setpoints said `walk` phase and `step`.
    pub fn on_tick(&mut self, emu: &Emulator, phase: u8, step: u32) {
        let walking = (walk::LIFT..=walk::LEVEL).contains(&phase);
        if self.current.is_some_and(|c| !walking || c.index != step) {
            self.close();
        }
        if !walking {
            return;
        }
        let n = self.n;
        let c = self.current.get_or_insert_with(|| {
            let mut slip0 = [0.0; MAX_LEGS];
            for (i, s) in slip0.iter_mut().enumerate().take(n) {
                *s = emu.contact(i).slip_path_m;
            }
            Acc {
                index: step,
                ticks: 0,
                slip0,
                slip: [0.0; MAX_LEGS],
                force_max_n: 0.0,
                margin_min_m: f64::INFINITY,
                pose: [0.0; 6],
            }
        });
        c.ticks += 1;
        for i in 0..n {
            c.slip[i] = emu.contact(i).slip_path_m - c.slip0[i];
        }
        c.force_max_n = c.force_max_n.max(emu.internal_force_n());
        c.margin_min_m = c.margin_min_m.min(emu.stability_margin_m());
        let (a, p) = (emu.attitude(), emu.position());
        c.pose = [a.pitch_rad, a.roll_rad, p.x, p.y, p.z, emu.drive_m()];
    }

    fn close(&mut self) {
        let Some(c) = self.current.take() else { return };
        if self.done.len() < self.done.capacity() {
            self.done.push(c);
        } else {
            self.unrecorded += 1;
        }
    }

    /// The steps, the one in progress included (for the statistics at the end).
    pub fn steps(&self) -> Vec<StepTruth> {
        self.done
            .iter()
            .chain(&self.current)
            .map(|c| StepTruth {
                index: c.index,
                ticks: c.ticks,
                slip_m: c.slip[..self.n].to_vec(),
                internal_force_n_max: c.force_max_n,
                margin_min_m: c.margin_min_m,
                pitch_rad: c.pose[0],
                roll_rad: c.pose[1],
                body_m: [c.pose[2], c.pose[3], c.pose[4]],
                drive_m: c.pose[5],
            })
            .collect()
    }
}
