//! An iceoryx2 thread-safety policy (`ArcThreadSafetyPolicy`) that recycles its allocations.
//!
//! iceoryx2 0.10's single-threaded policy is an `Rc`, and a publisher builds one for every
//! sample it loans (`ChunkMutSharedState::new`): one heap allocation per published sample.
//! This policy is the same single-threaded shared pointer, but the memory of a dropped one goes
//! onto a per-thread free list of its size and is handed to the next one of that size, so once
//! a loop has published each kind of sample once, loaning allocates nothing. No change to
//! iceoryx2 itself: the service type names the policy.

use core::cell::{Cell, RefCell};
use core::fmt::Debug;
use core::ops::Deref;
use core::ptr::NonNull;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
use std::alloc::Layout;

struct Node<T> {
    strong: Cell<usize>,
    value: T,
}

/// Size classes kept per thread; a layout beyond them is freed to the allocator.
const CLASSES: usize = 16;
/// Blocks kept per size class at most (beyond: freed to the allocator).
const KEEP: u32 = 256;

#[derive(Clone, Copy)]
struct Class {
    size: usize,
    align: usize,
    head: *mut u8,
    len: u32,
}

const EMPTY: Class = Class {
    size: 0,
    align: 0,
    head: core::ptr::null_mut(),
    len: 0,
};

thread_local! {
    static FREE: RefCell<[Class; CLASSES]> = const { RefCell::new([EMPTY; CLASSES]) };
}

/// A free block of `layout` from this thread's list, if one is there.
fn take(layout: Layout) -> Option<NonNull<u8>> {
    FREE.try_with(|f| {
        let mut f = f.try_borrow_mut().ok()?;
        let c = f
            .iter_mut()
            .find(|c| c.size == layout.size() && c.align == layout.align() && !c.head.is_null())?;
        let p = c.head;
        // SAFETY: a free block stores the next free block's address in its first word.
        c.head = unsafe { p.cast::<*mut u8>().read() };
        c.len -= 1;
        NonNull::new(p)
    })
    .ok()
    .flatten()
}

/// Keeps `p` (a block of `layout`) for reuse; false when it must go back to the allocator.
fn give(p: NonNull<u8>, layout: Layout) -> bool {
    FREE.try_with(|f| {
        let Ok(mut f) = f.try_borrow_mut() else {
            return false;
        };
        let slot = match f
            .iter()
            .position(|c| c.size == layout.size() && c.align == layout.align())
        {
            Some(i) => i,
            None => match f.iter().position(|c| c.size == 0) {
                Some(i) => {
                    f[i].size = layout.size();
                    f[i].align = layout.align();
                    i
                }
                None => return false,
            },
        };
        let c = &mut f[slot];
        if c.len >= KEEP {
            return false;
        }
        // SAFETY: the block is at least a pointer in size and alignment (checked by the
        // caller) and no longer in use; its first word now links the free list.
        unsafe { p.as_ptr().cast::<*mut u8>().write(c.head) };
        c.head = p.as_ptr();
        c.len += 1;
        true
    })
    .unwrap_or(false)
}

/// A single-threaded shared pointer whose memory is recycled per thread.
pub struct Pooled<T: Send + Debug + Abandonable> {
    node: NonNull<Node<T>>,
}

impl<T: Send + Debug + Abandonable> Debug for Pooled<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_tuple("Pooled").field(&**self).finish()
    }
}

impl<T: Send + Debug + Abandonable> Pooled<T> {
    fn layout() -> Layout {
        Layout::new::<Node<T>>()
    }

    fn recyclable() -> bool {
        let l = Self::layout();
        l.size() >= size_of::<*mut u8>() && l.align() >= align_of::<*mut u8>()
    }
}

impl<T: Send + Debug + Abandonable> Deref for Pooled<T> {
    type Target = T;
    fn deref(&self) -> &T {
        // SAFETY: the node is alive while any `Pooled` points at it.
        unsafe { &self.node.as_ref().value }
    }
}

impl<T: Send + Debug + Abandonable> Clone for Pooled<T> {
    fn clone(&self) -> Self {
        // SAFETY: as in `deref`.
        let n = unsafe { self.node.as_ref() };
        n.strong.set(n.strong.get() + 1);
        Self { node: self.node }
    }
}

impl<T: Send + Debug + Abandonable> Drop for Pooled<T> {
    fn drop(&mut self) {
        // SAFETY: as in `deref`.
        let n = unsafe { self.node.as_ref() };
        let left = n.strong.get() - 1;
        n.strong.set(left);
        if left > 0 {
            return;
        }
        // SAFETY: the last pointer: drop the value, then recycle or free the block.
        unsafe { core::ptr::drop_in_place(&mut (*self.node.as_ptr()).value) };
        let block = self.node.cast::<u8>();
        if !(Self::recyclable() && give(block, Self::layout())) {
            // SAFETY: allocated with this layout by `new` (or recycled from one that was).
            unsafe { std::alloc::dealloc(block.as_ptr(), Self::layout()) };
        }
    }
}

impl<T: Send + Debug + Abandonable> Abandonable for Pooled<T> {
    unsafe fn abandon_in_place(this: NonNull<Self>) {
        // SAFETY: `this` points at a valid `Pooled` (the trait's contract).
        let p = unsafe { this.as_ref() };
        // SAFETY: as in `deref`.
        let n = unsafe { p.node.as_ref() };
        if n.strong.get() == 1 {
            // Like the Rc-based policy: the value is abandoned, its block leaked.
            // SAFETY: the only pointer, so the value may be abandoned in place.
            unsafe { T::abandon_in_place(NonNull::from_ref(&n.value)) };
        } else {
            // SAFETY: drops this pointer once; the caller forgets it afterwards.
            unsafe { core::ptr::drop_in_place(this.as_ptr()) };
        }
    }
}

/// The guard of [`Pooled`]: a plain borrow (single-threaded, nothing to lock).
#[derive(Debug)]
pub struct Guard<'a, T>(&'a T);

impl<T> Deref for Guard<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.0
    }
}

impl<'a, T: Send + Abandonable> LockGuard<'a, T> for Guard<'a, T> {}

impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for Pooled<T> {
    type LockGuard<'parent>
        = Guard<'parent, T>
    where
        Self: 'parent,
        T: 'parent;

    fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        let layout = Self::layout();
        let block = match Self::recyclable().then(|| take(layout)).flatten() {
            Some(b) => b,
            None => {
                // SAFETY: the layout has a non-zero size (it holds the counter).
                let p = unsafe { std::alloc::alloc(layout) };
                NonNull::new(p).ok_or(ArcSyncPolicyCreationError::InsufficientResources)?
            }
        };
        let node = block.cast::<Node<T>>();
        // SAFETY: a block of the node's layout, unused.
        unsafe {
            node.as_ptr().write(Node {
                strong: Cell::new(1),
                value,
            })
        };
        Ok(Self { node })
    }

    fn lock(&self) -> Guard<'_, T> {
        Guard(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct V(u64, std::rc::Rc<Cell<u32>>);
    // SAFETY (test only): never sent across threads.
    unsafe impl Send for V {}
    impl Abandonable for V {
        unsafe fn abandon_in_place(_this: NonNull<Self>) {}
    }
    impl Drop for V {
        fn drop(&mut self) {
            self.1.set(self.1.get() + 1);
        }
    }

    #[test]
    fn values_drop_once_and_blocks_are_reused() {
        let drops = std::rc::Rc::new(Cell::new(0));
        let a = Pooled::new(V(7, drops.clone())).unwrap_or_else(|_| panic!("alloc"));
        let b = a.clone();
        assert_eq!(b.0, 7);
        let first = a.node.as_ptr() as usize;
        drop(a);
        assert_eq!(drops.get(), 0);
        drop(b);
        assert_eq!(drops.get(), 1);
        // The next one of the same size takes the block just freed.
        let c = Pooled::new(V(8, drops.clone())).unwrap_or_else(|_| panic!("alloc"));
        assert_eq!((c.node.as_ptr() as usize, c.0), (first, 8));
        drop(c);
        assert_eq!(drops.get(), 2);
    }
}
