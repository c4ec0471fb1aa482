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

            /// The counters from values in [`Self::NAMES`] order (missing ones 0): the inverse
            /// of [`Counters::write_slots`](crate::counters::Counters::write_slots).
            #[allow(dead_code)] // Not every set is read back.
            pub fn from_slots(v: &[u64]) -> Self {
                let mut it = v.iter().copied();
                Self {
                    $($field: it.next().unwrap_or(0),)+
                }
            }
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

/// A service's counters as its statistics file carries them: the names of its counters type
/// in slot order, which of them are gauges, and the values. Each service's logic owns its
/// counters type (declared with [`counters!`](crate::counters!) in its own crate); this
/// record is how they cross to the launcher without this crate knowing any of them, and
/// [`Counted::typed`] turns it back into the type where a reader knows it.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Counted {
    /// The counters' names, in slot order.
    pub names: Vec<String>,
    /// Of those, the gauges.
    pub gauges: Vec<String>,
    /// The values, in `names` order.
    pub values: Vec<u64>,
}

impl Counted {
    /// The record of `c`.
    pub fn of<C: Counters>(c: &C) -> Self {
        let names = C::names();
        let mut values = vec![0; names.len()];
        let n = c.write_slots(&mut values);
        values.truncate(n);
        Self {
            names: names.into_iter().map(String::from).collect(),
            gauges: C::gauges().into_iter().map(String::from).collect(),
            values,
        }
    }

    /// This record with `more` after it (a per-reason array's counters, say).
    pub fn with(mut self, more: impl IntoIterator<Item = (String, u64)>) -> Self {
        for (name, v) in more {
            self.names.push(name);
            self.values.push(v);
        }
        self
    }

    /// The value of counter `name`.
    pub fn get(&self, name: &str) -> Option<u64> {
        let i = self.names.iter().position(|n| n == name)?;
        self.values.get(i).copied()
    }

    /// Every counter by name.
    pub fn map(&self) -> BTreeMap<String, u64> {
        self.names
            .iter()
            .cloned()
            .zip(self.values.iter().copied())
            .collect()
    }

    /// The counters as type `C` (its fields by name; counters this record has and `C` lacks
    /// are ignored); `None` when one of `C`'s fields is missing.
    pub fn typed<C: Counters + serde::de::DeserializeOwned>(&self) -> Option<C> {
        let m: serde_json::Map<String, serde_json::Value> = self
            .names
            .iter()
            .cloned()
            .zip(self.values.iter().map(|v| serde_json::Value::from(*v)))
            .collect();
        serde_json::from_value(serde_json::Value::Object(m)).ok()
    }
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

    #[test]
    fn a_counted_record_reads_back_as_its_type_and_by_name() {
        let c = (
            Two {
                maps: 7,
                known_cells: 40,
            },
            Two {
                maps: 1,
                known_cells: 2,
            },
        );
        let rec = Counted::of(&c.0).with([("refused_bad_magic".to_string(), 3)]);
        assert_eq!(rec.get("maps"), Some(7));
        assert_eq!(rec.get("refused_bad_magic"), Some(3));
        assert_eq!(rec.get("absent"), None);
        assert_eq!(rec.gauges, ["known_cells"]);
        assert_eq!(rec.typed::<Two>(), Some(c.0));
        assert_eq!(rec.map().len(), 3);
        // A record lacking one of the type's fields is not that type.
        let short = Counted {
            names: vec!["maps".into()],
            gauges: vec![],
            values: vec![1],
        };
        assert_eq!(short.typed::<Two>(), None);
        // A pair: the first's names, then the second's (its values after).
        let pair = Counted::of(&c);
        assert_eq!(pair.values, [7, 40, 1, 2]);
    }
}
