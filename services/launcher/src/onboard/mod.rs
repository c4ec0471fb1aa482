//! The onboard side of minslip: the group as systemd units ([`install`]), watching a running
//! group ([`top`]), carrying it to a ground station over zenoh ([`ground`]) with the
//! certificates of its mutual TLS ([`keys`]), and to Foxglove ([`foxglove`]).

pub mod foxglove;
pub mod ground;
pub mod install;
pub mod keys;
pub mod top;
