//! The onboard side of minslip: the group as systemd units ([`install`]), watching a running
//! group ([`top`]), and carrying it to a ground station over zenoh ([`ground`]).

pub mod foxglove;
pub mod ground;
pub mod install;
pub mod top;
