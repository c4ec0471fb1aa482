//! The recording's account in the report (`recording`): the log's size and rate, and per
//! recorded topic the samples its publishers sent against the records the log holds. A topic
//! with fewer records than published samples is a warning; a recording that holds nothing,
//! or that cannot be read back whole, fails the run.

use super::report::RunReport;
use minslip_messages::{ServiceId, TopicId};
use minslip_record::RecordOutcome;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Samples the launcher published itself on recorded topics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LauncherPublished {
    /// Attitude commands: the scenario's and every refresh of the one in force.
    pub commands: u64,
    /// Faults.
    pub faults: u64,
}

/// One recorded topic's account.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq, Default)]
pub struct TopicRecording {
    /// Samples this run's own publishers sent (over every incarnation of a restarted one).
    pub published: u64,
    /// Records of it in the log.
    pub recorded: u64,
    /// Published samples the log does not have: `published - recorded` when positive.
    pub dropped: u64,
    /// Records from publishers outside the run (a ground station, a script, a zenoh bridge):
    /// `recorded - published` when positive.
    pub external: u64,
}

/// The report's `recording`.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct RecordingReport {
    /// The log.
    pub file: String,
    /// Its size, bytes.
    pub bytes: u64,
    /// Records in it.
    pub records: u64,
    /// Bytes recorded per second of the run.
    pub bytes_per_s: f64,
    /// Per recorded topic, by name.
    pub topics: BTreeMap<String, TopicRecording>,
    /// Connections between the recorder and a publisher that could not be made: the
    /// recorder then reopened its subscribers (`reopened` times).
    pub failed_connections: u64,
    /// Times the recorder reopened its subscribers.
    pub reopened: u64,
    /// Why recording stopped before the end (a full disk, the size limit), if it did.
    pub stopped: Option<String>,
    /// Whether the log was read back whole after the run (every chunk's and record's
    /// checksum good); null when it was not read.
    pub verified: Option<bool>,
}

/// The topic's publishers in the group, and the counter of each that counts its samples.
fn publishers(topic: TopicId, actuator: ServiceId) -> &'static [(ServiceId, &'static str)] {
    match topic {
        TopicId::RawFrame if actuator == ServiceId::HardwareBridge => {
            &[(ServiceId::HardwareBridge, "frames")]
        }
        TopicId::RawFrame => &[(ServiceId::ActuatorEmulator, "frames")],
        TopicId::SensorSample => &[(ServiceId::SensorIngest, "frames")],
        TopicId::FootEstimate => &[(ServiceId::FootEstimator, "samples")],
        TopicId::LegTargets => &[(ServiceId::MszaSolver, "estimates")],
        TopicId::Setpoints => &[(ServiceId::Trajectory, "targets")],
        TopicId::TerrainMap => &[(ServiceId::TerrainMapper, "maps")],
        TopicId::AttitudeCommand
        | TopicId::Fault
        | TopicId::Status
        | TopicId::LoopStatus
        | TopicId::Control => &[],
    }
}

/// Every (service, counter) [`publishers`] names, for the test that each exists.
#[cfg(test)]
pub(crate) fn named_counters() -> Vec<(ServiceId, &'static str)> {
    let mut v = Vec::new();
    for a in [ServiceId::ActuatorEmulator, ServiceId::HardwareBridge] {
        for t in TopicId::RECORDED {
            v.extend_from_slice(publishers(t, a));
        }
    }
    v.sort();
    v.dedup();
    v
}

impl RecordingReport {
    /// The account of `rec`, written to `file`, against the publishers' counts in `r` (its
    /// counters over every incarnation) and the launcher's own.
    pub fn of(
        rec: &RecordOutcome,
        file: &Path,
        r: &RunReport,
        launcher: LauncherPublished,
        actuator: ServiceId,
    ) -> Self {
        let view_commands = r.foxglove.as_ref().map_or(0, |v| v.commands_in);
        let counter = |s: ServiceId, name: &str| {
            r.counters
                .get(s.name())
                .and_then(|c| c.get(name))
                .copied()
                .unwrap_or(0)
        };
        let topics = TopicId::RECORDED
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let published = match t {
                    TopicId::AttitudeCommand => launcher.commands + view_commands,
                    TopicId::Fault => launcher.faults,
                    _ => publishers(t, actuator)
                        .iter()
                        .map(|&(s, c)| counter(s, c))
                        .sum(),
                };
                let recorded = rec.topic_records[i];
                (
                    t.name().to_string(),
                    TopicRecording {
                        published,
                        recorded,
                        dropped: published.saturating_sub(recorded),
                        external: recorded.saturating_sub(published),
                    },
                )
            })
            .collect();
        Self {
            file: file.display().to_string(),
            bytes: rec.bytes,
            records: rec.records,
            bytes_per_s: if r.duration_s > 0.0 {
                rec.bytes as f64 / r.duration_s
            } else {
                0.0
            },
            topics,
            failed_connections: rec.failed_connections,
            reopened: rec.reopened,
            stopped: rec.stopped.clone(),
            verified: None,
        }
    }

    /// What the summary and the report warn of: each topic with fewer records than published
    /// samples.
    pub fn warnings(&self) -> Vec<String> {
        let mut w: Vec<String> = self
            .topics
            .iter()
            .filter(|(_, t)| t.dropped > 0)
            .map(|(name, t)| {
                format!(
                    "recording: {name}: {} of {} published samples not recorded ({} recorded)",
                    t.dropped, t.published, t.recorded
                )
            })
            .collect();
        if self.failed_connections > 0 {
            w.push(format!(
                "recording: {} connection(s) to a publisher could not be made; the recorder reopened its subscribers {} time(s)",
                self.failed_connections, self.reopened
            ));
        }
        w
    }

    /// Why the recording fails the run: it holds no record, or could not be read back.
    pub fn failure(&self) -> Option<String> {
        if self.records == 0 {
            let why = self
                .stopped
                .as_ref()
                .map_or(String::new(), |s| format!(" (recording stopped: {s})"));
            return Some(format!(
                "the recording {} holds no record: nothing of the run was recorded{why}; pass --no-record to run without one",
                self.file
            ));
        }
        if self.verified == Some(false) {
            return Some(format!(
                "the recording {} is damaged: it could not be read back whole (`minslip log {}` says where)",
                self.file, self.file
            ));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every counter the account reads is one its service counts: a renamed counter fails
    /// here, not silently as "0 published".
    #[test]
    fn every_publisher_counter_exists() {
        use minslip_node::stats::LoopCounters;
        for (s, name) in named_counters() {
            let names: Vec<&str> = match s {
                ServiceId::ActuatorEmulator | ServiceId::HardwareBridge => {
                    LoopCounters::NAMES.to_vec()
                }
                ServiceId::SensorIngest => minslip_sensor_ingest::IngestCounters::NAMES.to_vec(),
                ServiceId::FootEstimator => {
                    minslip_foot_estimator::EstimatorCounters::NAMES.to_vec()
                }
                ServiceId::MszaSolver => minslip_msza_solver::SolverCounters::NAMES.to_vec(),
                ServiceId::Trajectory => minslip_trajectory::TrajectoryCounters::NAMES.to_vec(),
                ServiceId::TerrainMapper => {
                    minslip_terrain_mapper::scan::MapperCounters::NAMES.to_vec()
                }
            };
            assert!(
                names.contains(&name),
                "{s} has no counter {name}: {names:?}"
            );
        }
    }

    fn report_with(counters: &[(&str, &str, u64)]) -> RunReport {
        let mut r = RunReport {
            duration_s: 2.0,
            ..RunReport::default()
        };
        for &(s, c, v) in counters {
            r.counters
                .entry(s.to_string())
                .or_default()
                .insert(c.to_string(), v);
        }
        r
    }

    /// Published against recorded, topic by topic: a short topic is a warning with both
    /// figures, an external publisher's records are told apart, an empty log fails.
    #[test]
    fn the_account_compares_publishers_with_the_log() {
        let r = report_with(&[
            ("actuator-emulator", "frames", 100),
            ("sensor-ingest", "frames", 100),
            ("foot-estimator", "samples", 100),
            ("msza-solver", "estimates", 100),
            ("trajectory", "targets", 97),
            ("terrain-mapper", "maps", 3),
        ]);
        let mut rec = RecordOutcome {
            bytes: 4000,
            topic_records: [100, 100, 98, 100, 97, 12, 0, 3],
            ..RecordOutcome::default()
        };
        rec.records = rec.topic_records.iter().sum();
        let launcher = LauncherPublished {
            commands: 10,
            faults: 0,
        };
        let a = RecordingReport::of(
            &rec,
            Path::new("/r/run.mslog"),
            &r,
            launcher,
            ServiceId::ActuatorEmulator,
        );
        assert_eq!(a.bytes_per_s, 2000.0);
        let est = a.topics["foot_estimate"];
        assert_eq!((est.published, est.recorded, est.dropped), (100, 98, 2));
        assert_eq!(a.topics["setpoints"].dropped, 0);
        let cmd = a.topics["attitude_command"];
        assert_eq!((cmd.published, cmd.dropped, cmd.external), (10, 0, 2));
        assert_eq!(
            a.warnings(),
            vec![
                "recording: foot_estimate: 2 of 100 published samples not recorded (98 recorded)"
                    .to_string()
            ]
        );
        assert_eq!(a.failure(), None);
        let empty = RecordingReport::of(
            &RecordOutcome::default(),
            Path::new("/r/run.mslog"),
            &r,
            launcher,
            ServiceId::ActuatorEmulator,
        );
        assert!(
            empty
                .failure()
                .is_some_and(|f| f.contains("holds no record"))
        );
        assert_eq!(empty.topics["raw_frame"].dropped, 100);
        let damaged = RecordingReport {
            verified: Some(false),
            ..a
        };
        assert!(damaged.failure().is_some_and(|f| f.contains("damaged")));
    }
}
