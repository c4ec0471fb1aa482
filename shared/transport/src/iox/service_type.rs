//! minslip's own iceoryx2 service type: iceoryx2's `ipc::Service` with two building blocks
//! exchanged, chosen for the control loop (measurements in BENCHMARKS.md):
//!
//! - the event concept: [`FutexShmCountingBitSet`] (a futex in the listener's shared memory)
//!   instead of a Unix datagram socket, so a hop's wake-up costs one `FUTEX_WAKE` and one
//!   `FUTEX_WAIT` instead of about eight system calls;
//! - the thread-safety policy: [`Pooled`] instead of `Rc`, so loaning a sample does not
//!   allocate once a loop runs.
//!
//! Everything else (static and dynamic storage, shared memory, connections, monitoring, the
//! naming scheme) is `ipc::Service`'s, so iceoryx2's own tools (`iox2 service list`, `node
//! list`, `service hz`) see the group. Its listeners have no file descriptor: waits go through
//! `Listener::timed_wait`, never epoll.

use super::futex::FutexShmCountingBitSet;
use super::pool::Pooled;
use core::fmt::Debug;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;

/// The loop's iceoryx2 service type (see the module doc).
#[derive(Debug, Clone)]
pub struct LoopIpc {}

impl iceoryx2::service::Service for LoopIpc {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = FutexShmCountingBitSet;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = Pooled<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<LoopIpc> for LoopIpc {}
