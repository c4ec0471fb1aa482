//! One name per enum value, written once: [`named!`] declares an enum with the name each
//! variant goes by in rig files, on the command line, in logs, reports and on the bridges, and
//! derives from that one table everything that reads or writes the name: [`Named`]
//! (`ALL`, `name`, `parse`, the list for messages), `Display`, `FromStr`, and serde as the
//! name (a string in TOML and JSON, the same string in bincode), whose refusal says what was
//! given and what is accepted. The launcher turns [`Named`] into clap's value parser, so a
//! flag accepts and lists exactly these names.

use std::fmt;

#[doc(hidden)]
pub use serde as __serde;

/// An enum whose values each go by one name.
pub trait Named: Copy + Eq + fmt::Debug + 'static {
    /// What a value is, for messages ("transport", "leveling method").
    const KIND: &'static str;
    /// Every value, in the order listed.
    const ALL: &'static [Self];

    /// Its name.
    fn name(self) -> &'static str;

    /// The value named `s`.
    fn parse(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == s)
    }

    /// Every name, as a message lists them ("a, b or c").
    fn names() -> String {
        list(Self::ALL.iter().map(|v| v.name()))
    }

    /// The value named `s`, or the error saying what is accepted.
    fn parse_or_err(s: &str) -> Result<Self, NameError> {
        Self::parse(s).ok_or_else(|| NameError {
            kind: Self::KIND,
            given: s.to_string(),
            expected: Self::names(),
        })
    }
}

/// A name that names no value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NameError {
    /// What was being named.
    pub kind: &'static str,
    /// What was given.
    pub given: String,
    /// What is accepted, listed.
    pub expected: String,
}

impl fmt::Display for NameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown {} '{}': expected {}",
            self.kind, self.given, self.expected
        )
    }
}

impl std::error::Error for NameError {}

/// `names` as a message lists them: "a", "a or b", "a, b or c".
pub fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let names: Vec<&str> = names.collect();
    match names.split_last() {
        None => String::new(),
        Some((last, [])) => (*last).to_string(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
    }
}

/// Serializes a [`Named`] value as its name (for `#[serde(serialize_with)]` and the macro).
pub fn serialize<N: Named, S: serde::Serializer>(v: &N, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(v.name())
}

/// Deserializes a [`Named`] value from its name, refusing any other with [`NameError`]'s
/// message.
pub fn deserialize<'de, N: Named, D: serde::Deserializer<'de>>(d: D) -> Result<N, D::Error> {
    struct V<N>(std::marker::PhantomData<N>);
    impl<N: Named> serde::de::Visitor<'_> for V<N> {
        type Value = N;
        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "a {} ({})", N::KIND, N::names())
        }
        fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<N, E> {
            N::parse_or_err(s).map_err(E::custom)
        }
    }
    d.deserialize_str(V(std::marker::PhantomData))
}

/// Declares an enum from one table of variants and their names, with [`Named`], `as_str`
/// (the name), `Display`, `FromStr` and serde as the name.
///
/// ```
/// minslip_names::named! {
///     /// A colour.
///     #[derive(Default)]
///     pub enum Colour: "colour" {
///         /// Red.
///         #[default]
///         Red = "red",
///         /// Dark blue.
///         DarkBlue = "dark-blue",
///     }
/// }
/// assert_eq!(Colour::DarkBlue.as_str(), "dark-blue");
/// assert_eq!("red".parse::<Colour>(), Ok(Colour::Red));
/// ```
#[macro_export]
macro_rules! named {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident: $kind:literal {
            $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        $vis enum $name {
            $($(#[$vmeta])* $variant,)+
        }

        impl $crate::Named for $name {
            const KIND: &'static str = $kind;
            const ALL: &'static [Self] = &[$($name::$variant),+];
            fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)+
                }
            }
        }

        impl $name {
            /// Every value, in the order listed.
            pub const ALL: &'static [$name] = <$name as $crate::Named>::ALL;

            /// Its name (in rig files, on the command line, in logs and reports).
            pub fn as_str(self) -> &'static str {
                $crate::Named::name(self)
            }

            /// The value of a name.
            pub fn parse(s: &str) -> Option<Self> {
                <$name as $crate::Named>::parse(s)
            }

            /// Every name, listed for messages.
            pub fn names() -> String {
                <$name as $crate::Named>::names()
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl ::std::str::FromStr for $name {
            type Err = $crate::NameError;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                <$name as $crate::Named>::parse_or_err(s)
            }
        }

        impl $crate::__serde::Serialize for $name {
            fn serialize<S: $crate::__serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                $crate::serialize(self, s)
            }
        }

        impl<'de> $crate::__serde::Deserialize<'de> for $name {
            fn deserialize<D: $crate::__serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                $crate::deserialize(d)
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    named! {
        /// Test enum.
        enum Fruit: "fruit" {
            /// An apple.
            Apple = "apple",
            /// A blood orange.
            BloodOrange = "blood-orange",
            /// A pear.
            Pear = "pear",
        }
    }

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Basket {
        fruit: Fruit,
    }

    #[test]
    fn one_name_reads_and_writes_everywhere() {
        for &f in Fruit::ALL {
            assert_eq!(Fruit::parse(f.as_str()), Some(f));
            assert_eq!(f.to_string(), f.as_str());
            let json = serde_json::to_string(&Basket { fruit: f }).unwrap_or_default();
            assert_eq!(json, format!("{{\"fruit\":\"{}\"}}", f.as_str()));
            let back: Basket = serde_json::from_str(&json).unwrap_or(Basket { fruit: Fruit::Pear });
            assert_eq!(back.fruit, f);
        }
        assert_eq!(Fruit::names(), "apple, blood-orange or pear");
        assert_eq!(
            "kiwi".parse::<Fruit>().map_err(|e| e.to_string()),
            Err("unknown fruit 'kiwi': expected apple, blood-orange or pear".to_string())
        );
        // A file's refusal names the value and what is accepted; toml adds the line and key.
        let e = toml::from_str::<Basket>("fruit = \"kiwi\"\n")
            .map(|_| ())
            .map_err(|e| e.to_string());
        let e = e.err().unwrap_or_default();
        assert!(
            e.contains("unknown fruit 'kiwi': expected apple, blood-orange or pear")
                && e.contains("fruit = \"kiwi\""),
            "{e}"
        );
        assert_eq!(list(["a"].into_iter()), "a");
        assert_eq!(list(["a", "b"].into_iter()), "a or b");
    }
}
