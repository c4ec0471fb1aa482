//! A recorded log as an MCAP file Foxglove opens: every record on its topic's channel, the
//! scene and the events derived from them, the run's supervision events, the rig's text as an
//! attachment and the log header as metadata. zstd chunks.

use crate::FoxgloveError;
use crate::channels::Channels;
use foxglove::messages::log::Level;
use foxglove::{Context, McapAttachment, McapCompression, McapWriteOptions};
use minslip_messages::TopicId;
use minslip_messages::attitude_command::AttitudeCommand;
use minslip_messages::fault::Fault;
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::sensor_sample::SensorSample;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::terrain_map::{self, TerrainMap};
use minslip_record::{Header, Record, WallAnchor, from_bytes, from_bytes_boxed};
use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet};
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// A line for `/minslip/events` that is not in the log (the run's supervision events).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// When, ns since the Unix epoch.
    pub unix_ns: u64,
    /// Error for a death or a give-up, warning otherwise.
    pub error: bool,
    /// Who (a service name).
    pub name: String,
    /// What.
    pub message: String,
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct McapSummary {
    /// The file.
    pub path: PathBuf,
    /// Messages per channel.
    pub channels: BTreeMap<String, u64>,
    /// Records of the log that are on no channel (topics this minslip does not know; records
    /// of the wrong size are the reader's damage and never get here).
    pub skipped: u64,
}

/// The sample's own time of a record: the tick's due time, a command's issue time; else when
/// it was recorded.
fn sample_ns(r: &Record) -> u64 {
    let tick = |ns: u64| if ns > 0 { ns } else { r.recorded_ns };
    match TopicId::from_tag(r.topic) {
        Some(TopicId::RawFrame) => from_bytes::<RawFrame>(&r.payload).map(|f| f.env.stamps.tick_ns),
        Some(TopicId::SensorSample) => {
            from_bytes::<SensorSample>(&r.payload).map(|f| f.env.stamps.tick_ns)
        }
        Some(TopicId::FootEstimate) => {
            from_bytes::<FootEstimate>(&r.payload).map(|f| f.env.stamps.tick_ns)
        }
        Some(TopicId::LegTargets) => {
            from_bytes::<LegTargets>(&r.payload).map(|f| f.env.stamps.tick_ns)
        }
        Some(TopicId::Setpoints) => {
            from_bytes::<Setpoints>(&r.payload).map(|f| f.env.stamps.tick_ns)
        }
        Some(TopicId::AttitudeCommand) => {
            from_bytes::<AttitudeCommand>(&r.payload).map(|c| c.issued_ns)
        }
        // Its publish time, read without decoding the 0.5 MB.
        Some(TopicId::TerrainMap) => terrain_map::ids_of(&r.payload).map(|(_, ns)| ns),
        _ => None,
    }
    .map_or(r.recorded_ns, tick)
}

/// The log to export: its header, its format version and its records, streamed.
#[derive(Debug)]
pub struct Source<'a, I: Iterator<Item = Record>> {
    /// The header.
    pub header: &'a Header,
    /// The format version of the file.
    pub version: u32,
    /// The records, in the log's order.
    pub records: I,
}

/// Writes the log `src` (of walker `body`; its monotonic times mapped to dates by `anchor`)
/// and `events` as MCAP into `out` (the file named `path`), record by record; gives `out` back,
/// finished.
pub fn export<W: Write + Seek + Send + 'static, I: Iterator<Item = Record>>(
    src: Source<'_, I>,
    body: crate::scene::Body,
    anchor: WallAnchor,
    events: &[Event],
    path: &Path,
    out: W,
) -> Result<(McapSummary, W), FoxgloveError> {
    let ctx = Context::new();
    let opts = McapWriteOptions::default().compression(Some(McapCompression::Zstd));
    let mcap = ctx.mcap_writer_with_options(opts).create(out)?;
    let h = src.header;
    mcap.write_metadata(
        "minslip",
        [
            ("rig", h.rig.clone()),
            ("scenario", h.scenario.clone()),
            ("transport", h.transport.to_string()),
            ("prefix", h.prefix.clone()),
            ("minslip", h.minslip.clone()),
            ("log_format", src.version.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect(),
    )?;
    mcap.attach(&McapAttachment {
        log_time: anchor.unix_ns,
        create_time: anchor.unix_ns,
        name: "rig.toml".into(),
        media_type: "application/toml".into(),
        data: Cow::Borrowed(h.rig_text.as_bytes()),
    })?;
    let mut ch = Channels::new(&ctx, body);
    let mut skipped = 0;
    let mut seen_commands = BTreeSet::new();
    for r in src.records {
        let r = &r;
        let own = sample_ns(r);
        let at = anchor.unix_of(own);
        let ok = match TopicId::from_tag(r.topic) {
            Some(TopicId::RawFrame) => {
                from_bytes::<RawFrame>(&r.payload).map(|f| ch.raw_frame(&f, at, own))
            }
            Some(TopicId::SensorSample) => {
                from_bytes::<SensorSample>(&r.payload).map(|s| ch.sensor_sample(&s, at))
            }
            Some(TopicId::FootEstimate) => {
                from_bytes::<FootEstimate>(&r.payload).map(|e| ch.foot_estimate(&e, at))
            }
            Some(TopicId::LegTargets) => {
                from_bytes::<LegTargets>(&r.payload).map(|t| ch.leg_targets(&t, at))
            }
            Some(TopicId::Setpoints) => {
                from_bytes::<Setpoints>(&r.payload).map(|s| ch.setpoints(&s, at))
            }
            Some(TopicId::AttitudeCommand) => from_bytes::<AttitudeCommand>(&r.payload).map(|c| {
                // The launcher re-sends the command in force: one event per command.
                let first = seen_commands.insert(c.command_id);
                ch.attitude_command(&c, at, first);
            }),
            Some(TopicId::Fault) => from_bytes::<Fault>(&r.payload).map(|f| ch.fault(&f, at)),
            Some(TopicId::TerrainMap) => {
                from_bytes_boxed::<TerrainMap>(&r.payload).map(|m| ch.terrain_map(&m, at))
            }
            _ => None,
        };
        skipped += u64::from(ok.is_none());
    }
    for e in events {
        let level = if e.error {
            Level::Error
        } else {
            Level::Warning
        };
        ch.event(level, &e.name, e.message.clone(), e.unix_ns);
    }
    let channels = ch.counts();
    drop(ch);
    let out = mcap.close()?;
    Ok((
        McapSummary {
            path: path.to_path_buf(),
            channels,
            skipped,
        },
        out,
    ))
}
