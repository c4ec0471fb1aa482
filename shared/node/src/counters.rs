//! Counters that outlive their process. Every service's counters are plain `u64` fields
//! declared with [`counters!`](crate::counters!), which gives each struct its field names in
//! order ([`Counters::NAMES`]) and which of them are levels rather than counts
//! ([`Counters::GAUGES`]). Each heartbeat carries the values in that order
//! (`Status::counters`), so when a service dies before it can write its statistics (SIGKILL, a
//! crash, a hang the launcher ends), what it counted up to its last beat is still in the
//! run's report: monotonic counters summed over the service's incarnations, gauges from the
//! last one that reported.

use std::collections::BTreeMap;

pub use minslip_messages::status::COUNTER_SLOTS;

/// A set of counters (see the module doc); implemented by [`counters!`](crate::counters!),
/// and by a pair of sets (a service that counts in two).
pub trait Counters: Copy + Default {
    /// The counters' names, in slot order.
    fn names() -> Vec<&'static str>;
    /// Of those, the gauges: a level at the last report, not a count.
    fn gauges() -> Vec<&'static str>;
    /// Writes the values in [`Counters::names`] order into `out`; how many it wrote (no more
    /// than `out` holds).
    fn write_slots(&self, out: &mut [u64]) -> usize;
}

/// Declares a counters struct: every field a `u64` with its doc comment, `Serialize`d under
/// its own name, its names as the consts `NAMES` and `GAUGES`, and the [`Counters`] impl;
/// `gauges: [field, ...]` after the struct marks the fields that are levels.
#[macro_export]
macro_rules! counters {
    (
        $(#[$sm:meta])*
        pub struct $name:ident {
            $($(#[$fm:meta])* $field:ident,)+
        }
        $(gauges: [$($gauge:ident),* $(,)?])?
    ) => {
        $(#[$sm])*
        #[derive(
            Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize,
        )]
        pub struct $name {
            $($(#[$fm])* pub $field: u64,)+
        }

        impl $name {
            /// The counters' names, in slot order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($field)),+];
            /// Of those, the gauges.
            pub const GAUGES: &'static [&'static str] = &[$($(stringify!($gauge)),*)?];
        }

        impl $crate::counters::Counters for $name {
            fn names() -> Vec<&'static str> {
                Self::NAMES.to_vec()
            }
            fn gauges() -> Vec<&'static str> {
                Self::GAUGES.to_vec()
            }
            fn write_slots(&self, out: &mut [u64]) -> usize {
                let v = [$(self.$field),+];
                let n = v.len().min(out.len());
                out[..n].copy_from_slice(&v[..n]);
                n
            }
        }

        const _: () = assert!(
            $name::NAMES.len() <= $crate::counters::COUNTER_SLOTS,
            "more counters than a heartbeat carries"
        );
    };
}

impl<A: Counters, B: Counters> Counters for (A, B) {
    fn names() -> Vec<&'static str> {
        A::names().into_iter().chain(B::names()).collect()
    }

    fn gauges() -> Vec<&'static str> {
        A::gauges().into_iter().chain(B::gauges()).collect()
    }

    fn write_slots(&self, out: &mut [u64]) -> usize {
        let n = self.0.write_slots(out);
        n + self.1.write_slots(&mut out[n..])
    }
}

/// The counters of a service over its incarnations: `last` (the final incarnation's, from its
/// statistics, if it wrote them) plus, for each incarnation that died first, what its last
/// heartbeat carried (`slots` named by `names`): counts summed, gauges taken from the latest
/// report that has them (the final statistics, else the last dead incarnation's beat).
pub fn merge(
    last: Option<&BTreeMap<String, u64>>,
    dead: &[&[u64]],
    names: &[&str],
    gauges: &[&str],
) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    let mut add = |name: &str, v: u64| {
        let e = out.entry(name.to_string()).or_insert(0);
        if gauges.contains(&name) {
            *e = v;
        } else {
            *e += v;
        }
    };
    for slots in dead {
        for (name, v) in names.iter().zip(slots.iter()) {
            add(name, *v);
        }
    }
    for (k, v) in last.into_iter().flatten() {
        add(k, *v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::counters! {
        /// A test set.
        pub struct Two {
            /// Counted.
            maps,
            /// A level.
            known_cells,
        }
        gauges: [known_cells]
    }

    #[test]
    fn counts_add_up_over_incarnations_and_gauges_are_the_last() {
        assert_eq!(Two::names(), ["maps", "known_cells"]);
        assert_eq!(Two::gauges(), ["known_cells"]);
        let mut slots = [0u64; COUNTER_SLOTS];
        let n = Two {
            maps: 79,
            known_cells: 500,
        }
        .write_slots(&mut slots);
        assert_eq!((n, slots[0], slots[1]), (2, 79, 500));
        let (names, gauges) = (Two::names(), Two::gauges());
        // Killed twice, then the last incarnation wrote its statistics.
        let last: BTreeMap<String, u64> =
            [("maps".to_string(), 39), ("known_cells".to_string(), 900)].into();
        let dead: [&[u64]; 2] = [&[79, 500], &[3, 20]];
        let m = merge(Some(&last), &dead, &names, &gauges);
        assert_eq!(m.get("maps"), Some(&121));
        assert_eq!(m.get("known_cells"), Some(&900));
        // No final statistics: the dead alone, the last dead beat's level.
        let m = merge(None, &dead, &names, &gauges);
        assert_eq!(
            (m.get("maps"), m.get("known_cells")),
            (Some(&82), Some(&20))
        );
    }

    #[test]
    fn a_pair_of_sets_is_one_after_the_other() {
        let pair = (
            Two {
                maps: 1,
                known_cells: 2,
            },
            Two {
                maps: 3,
                known_cells: 4,
            },
        );
        let mut out = [0u64; COUNTER_SLOTS];
        let k = pair.write_slots(&mut out);
        assert_eq!(&out[..k], &[1, 2, 3, 4]);
        assert_eq!(<(Two, Two)>::names().len(), 4);
        assert_eq!(<(Two, Two)>::gauges(), ["known_cells", "known_cells"]);
        // Never more than the slots there are.
        let mut short = [0u64; 3];
        assert_eq!(pair.write_slots(&mut short), 3);
    }
}
