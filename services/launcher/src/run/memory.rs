//! Each service's memory, sampled once while the loop runs (10 s in, or half-way through a
//! shorter run) from `/proc/<pid>/smaps_rollup`: what a user sizing an onboard computer needs,
//! and what locking memory costs. The proportional set (`pss_kb`) counts a page shared by `n`
//! processes as `1/n` of it in each, so the services' sum is what the group takes; its parts
//! say where it goes (`file`: the binary's text and other mapped files, `anon`: heaps, stacks
//! and histograms, `shmem`: iceoryx2's segments). `locked_kb` counts the locked pages that are
//! populated, unlike `VmLck`, which counts every locked mapping whole.

use serde::Serialize;
use std::collections::BTreeMap;

/// One service's memory at one instant, KiB.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Memory {
    /// Resident set.
    pub rss_kb: u64,
    /// Proportional set: each shared page divided among the processes that map it.
    pub pss_kb: u64,
    /// Of the proportional set: anonymous memory (heap, stacks, histograms).
    pub pss_anon_kb: u64,
    /// ... mapped files (the binary's text and data, libraries).
    pub pss_file_kb: u64,
    /// ... shared memory (iceoryx2's segments, the terrain map's pool).
    pub pss_shmem_kb: u64,
    /// Pages this process alone maps.
    pub private_kb: u64,
    /// Pages it shares with other processes.
    pub shared_kb: u64,
    /// Of the proportional set, the locked part (populated locked pages).
    pub locked_kb: u64,
}

impl Memory {
    /// Parses the text of `/proc/<pid>/smaps_rollup`; `None` when it has no `Rss` line.
    pub fn parse(text: &str) -> Option<Self> {
        let mut f: BTreeMap<&str, u64> = BTreeMap::new();
        for line in text.lines() {
            let mut parts = line.split_whitespace();
            let (Some(key), Some(value)) = (parts.next(), parts.next()) else {
                continue;
            };
            if let (Some(key), Ok(v)) = (key.strip_suffix(':'), value.parse::<u64>()) {
                f.insert(key, v);
            }
        }
        let get = |k: &str| f.get(k).copied().unwrap_or(0);
        f.contains_key("Rss").then(|| Self {
            rss_kb: get("Rss"),
            pss_kb: get("Pss"),
            pss_anon_kb: get("Pss_Anon"),
            pss_file_kb: get("Pss_File"),
            pss_shmem_kb: get("Pss_Shmem"),
            private_kb: get("Private_Clean") + get("Private_Dirty"),
            shared_kb: get("Shared_Clean") + get("Shared_Dirty"),
            locked_kb: get("Locked"),
        })
    }

    /// The memory of process `pid` now; `None` when it cannot be read (the process is gone).
    pub fn of(pid: u32) -> Option<Self> {
        let text = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
        Self::parse(&text)
    }
}

/// The group's memory: each service's, when it was sampled.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct GroupMemory {
    /// Seconds into the loop when sampled.
    pub at_s: f64,
    /// Each service's.
    pub services: BTreeMap<String, Memory>,
    /// The services' proportional sets summed: what the group takes, KiB.
    pub pss_kb_total: u64,
}

impl GroupMemory {
    /// The memory of each `(service, pid)` at `at_s`, those that could be read.
    pub fn sample<'a>(at_s: f64, members: impl IntoIterator<Item = (&'a str, u32)>) -> Self {
        let services: BTreeMap<String, Memory> = members
            .into_iter()
            .filter_map(|(name, pid)| Some((name.to_string(), Memory::of(pid)?)))
            .collect();
        let pss_kb_total = services.values().map(|m| m.pss_kb).sum();
        Self {
            at_s,
            services,
            pss_kb_total,
        }
    }

    /// When a run of `duration_s` samples: 10 s in, or half-way through a run of less than
    /// 12 s (the group must still be running).
    pub fn due_at_s(duration_s: f64) -> f64 {
        if duration_s >= 12.0 {
            10.0
        } else {
            duration_s / 2.0
        }
    }

    /// The summary's line.
    pub fn summary(&self, w: &mut impl std::io::Write) -> std::io::Result<()> {
        let mb = |kb: u64| kb as f64 / 1024.0;
        let sum = |f: fn(&Memory) -> u64| mb(self.services.values().map(f).sum());
        writeln!(
            w,
            "memory at {:.1} s: the services' Pss {:.1} MB in all (binary and files {:.1}, heap and stacks {:.1}, shared memory {:.1}), {:.1} MB locked",
            self.at_s,
            mb(self.pss_kb_total),
            sum(|m| m.pss_file_kb),
            sum(|m| m.pss_anon_kb),
            sum(|m| m.pss_shmem_kb),
            sum(|m| m.locked_kb),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The layout of a 6.x kernel's smaps_rollup.
    const ROLLUP: &str =
        "55d0c0a00000-7ffc3b5fe000 ---p 00000000 00:00 0                          [rollup]
Rss:               41236 kB
Pss:               14987 kB
Pss_Dirty:          6020 kB
Pss_Anon:           5844 kB
Pss_File:           8921 kB
Pss_Shmem:           222 kB
Shared_Clean:      33024 kB
Shared_Dirty:        412 kB
Private_Clean:      1940 kB
Private_Dirty:      5860 kB
Referenced:        41236 kB
Anonymous:          5844 kB
LazyFree:              0 kB
AnonHugePages:         0 kB
Swap:                  0 kB
SwapPss:               0 kB
Locked:            41236 kB
";

    #[test]
    fn a_rollup_reads_as_its_figures() {
        let m = Memory::parse(ROLLUP).unwrap_or_else(|| panic!("no figures"));
        assert_eq!(
            m,
            Memory {
                rss_kb: 41236,
                pss_kb: 14987,
                pss_anon_kb: 5844,
                pss_file_kb: 8921,
                pss_shmem_kb: 222,
                private_kb: 7800,
                shared_kb: 33436,
                locked_kb: 41236,
            }
        );
        assert_eq!(m.private_kb + m.shared_kb, m.rss_kb);
        assert_eq!(Memory::parse("not a rollup\n"), None);
    }

    #[test]
    fn this_process_has_a_memory_and_a_gone_one_none() {
        let me = Memory::of(std::process::id()).unwrap_or_else(|| panic!("no rollup"));
        assert!(
            me.rss_kb > 0 && me.pss_kb > 0 && me.pss_kb <= me.rss_kb,
            "{me:?}"
        );
        let g = GroupMemory::sample(1.0, [("self", std::process::id()), ("gone", u32::MAX)]);
        assert_eq!(g.services.len(), 1);
        assert_eq!(g.pss_kb_total, g.services["self"].pss_kb);
        assert_eq!(GroupMemory::due_at_s(60.0), 10.0);
        assert_eq!(GroupMemory::due_at_s(12.0), 10.0);
        assert_eq!(GroupMemory::due_at_s(4.0), 2.0);
    }
}
