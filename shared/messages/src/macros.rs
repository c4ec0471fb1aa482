//! The declarations the contract makes over and over, written once: `topic!` (a topic's
//! names and its [`crate::Topic`] impl), `codes!` (a module of wire codes with their names)
//! and `topic_ids!` ([`crate::TopicId`] from the list of topics).

/// Declares the topic whose sample type is `$ty` and whose short name is `$name`: the
/// module's `NAME`, its iceoryx2 service name `SERVICE` (`minslip/<name>`) and the type's
/// [`crate::Topic`] impl with [`crate::TopicId`]`::$ty`. A topic whose newest sample is all
/// that matters gives its subscriber queue with `buffer = N`; one whose readers hold more
/// than one sample at a time says how many with `borrows = N`.
macro_rules! topic {
    (
        $ty:ident, $name:literal $(, buffer = $buffer:expr)? $(, borrows = $borrows:expr)?
        $(, older = [$($older:expr),+] $(, upgraded = $upgraded:path)?)?
    ) => {
        /// Short name.
        pub const NAME: &str = $name;
        /// Service name (also the event service's).
        pub const SERVICE: &str = concat!("minslip/", $name);

        impl Topic for $ty {
            const ID: TopicId = TopicId::$ty;
            $(const BUFFER: usize = $buffer;)?
            $(const BORROWS: usize = $borrows;)?
            $(
                const OLDER: &'static [usize] = &[$($older),+];
                $(
                    fn upgraded(&mut self, len: usize) {
                        $upgraded(self, len)
                    }
                )?
            )?
        }
    };
}

/// Declares a module of wire codes of one integer type from one list, so that a code and its
/// name cannot drift apart: a constant per code, `NAMES` (every code with its name, in the
/// order listed) and `name()` (the name of a code, `$other` for a code not listed). Items
/// after a `;` go into the module too.
macro_rules! codes {
    (
        $(#[$doc:meta])*
        pub mod $module:ident: $ty:ty, other = $other:literal {
            $($(#[$code_doc:meta])* $code:ident = $value:literal => $text:literal),+ $(,)?
            $(; $($extra:item)*)?
        }
    ) => {
        $(#[$doc])*
        pub mod $module {
            $($(#[$code_doc])* pub const $code: $ty = $value;)+

            /// Every code with its name.
            pub const NAMES: [($ty, &str); [$($value),+].len()] = [$(($code, $text)),+];

            #[doc = concat!("The name of a code (\"", $other, "\" for any other).")]
            pub fn name(code: $ty) -> &'static str {
                NAMES
                    .iter()
                    .find(|(c, _)| *c == code)
                    .map_or($other, |(_, n)| n)
            }

            $($($extra)*)?
        }
    };
}

/// Declares [`crate::TopicId`] from one list: the variants in tag order, `TopicId::ALL`, and each
/// topic's name, service name and sample size from its module.
macro_rules! topic_ids {
    ($($id:ident => $module:ident,)+) => {
        /// Every topic.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum TopicId {
            $(#[doc = concat!("[`", stringify!($module), "::", stringify!($id), "`].")] $id,)+
        }

        impl TopicId {
            /// Every topic, in tag order.
            pub const ALL: [TopicId; [$(TopicId::$id),+].len()] = [$(TopicId::$id),+];

            /// Short name, as used in reports and logs.
            pub const fn name(self) -> &'static str {
                match self {
                    $(TopicId::$id => $module::NAME,)+
                }
            }

            /// The iceoryx2 service name (also the event service's).
            pub const fn service(self) -> &'static str {
                match self {
                    $(TopicId::$id => $module::SERVICE,)+
                }
            }

            /// Bytes of one sample.
            pub const fn size(self) -> usize {
                match self {
                    $(TopicId::$id => size_of::<$module::$id>(),)+
                }
            }

            /// The bytes of today's sample from those of an earlier layout of this topic's
            /// ([`Topic::upgrade`]); `None` for any other length.
            pub fn upgrade(self, b: &[u8]) -> Option<Vec<u8>> {
                match self {
                    $(TopicId::$id => {
                        if <$module::$id as Topic>::OLDER.is_empty() {
                            return None;
                        }
                        <$module::$id as Topic>::upgrade(b).map(|v| crate::bytes_of(&v).to_vec())
                    })+
                }
            }
        }
    };
}
