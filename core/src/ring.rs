//! A pre-allocated single-producer / single-consumer ring: the hand-off from a driver thread to
//! the fusion thread. Slots are allocated once and written in place (a camera frame is 320 kB:
//! it is copied once, from the device buffer into the slot, and read in place by the consumer).
//! Neither side ever blocks or locks; a full ring refuses the push and the producer decides
//! (drop and count for live devices, retry for a lossless replay).

use std::cell::UnsafeCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Shared<T> {
    slots: Box<[UnsafeCell<T>]>,
    /// Slots written (producer-owned counter).
    head: AtomicU64,
    /// Slots consumed (consumer-owned counter).
    tail: AtomicU64,
    /// Pushes refused because the ring was full.
    refused: AtomicU64,
    /// The producer has finished (end of a replay, or the driver gave up).
    closed: AtomicBool,
    /// The consumer's thread, unparked after each push so it can sleep while idle.
    waker: std::sync::OnceLock<std::thread::Thread>,
}

// SAFETY: a slot is accessed by the producer only while it is free (tail <= index < tail + cap
// is not yet published by head) and by the consumer only while it is published and not yet
// consumed; the Acquire/Release pairs on head and tail order those accesses. T moves between
// threads, so T: Send is required.
unsafe impl<T: Send> Sync for Shared<T> {}
unsafe impl<T: Send> Send for Shared<T> {}

pub struct Producer<T> {
    shared: Arc<Shared<T>>,
}

pub struct Consumer<T> {
    shared: Arc<Shared<T>>,
}

/// A ring of `capacity` slots, each made by `make` (all allocation happens here).
pub fn ring<T: Send>(capacity: usize, make: impl FnMut() -> T) -> (Producer<T>, Consumer<T>) {
    assert!(capacity > 0, "a ring needs at least one slot");
    let mut make = make;
    let slots: Box<[UnsafeCell<T>]> = (0..capacity).map(|_| UnsafeCell::new(make())).collect();
    let shared = Arc::new(Shared {
        slots,
        head: AtomicU64::new(0),
        tail: AtomicU64::new(0),
        refused: AtomicU64::new(0),
        closed: AtomicBool::new(false),
        waker: std::sync::OnceLock::new(),
    });
    (Producer { shared: shared.clone() }, Consumer { shared })
}

impl<T> Shared<T> {
    fn slot(&self, index: u64) -> *mut T {
        self.slots[(index % self.slots.len() as u64) as usize].get()
    }
}

impl<T: Send> Producer<T> {
    /// Fills the next free slot in place with `fill` and publishes it. Returns false (and counts
    /// a refusal) when the ring is full; `fill` is not called then.
    pub fn try_push_with(&mut self, fill: impl FnOnce(&mut T)) -> bool {
        let s = &*self.shared;
        let head = s.head.load(Ordering::Relaxed);
        let tail = s.tail.load(Ordering::Acquire);
        if head - tail >= s.slots.len() as u64 {
            s.refused.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        // SAFETY: the slot at `head` is not visible to the consumer (head not yet advanced) and
        // the consumer has released it (tail > head - capacity, loaded with Acquire).
        fill(unsafe { &mut *s.slot(head) });
        s.head.store(head + 1, Ordering::Release);
        if let Some(consumer) = s.waker.get() {
            // An atomic swap; a futex wake only when the consumer is parked.
            consumer.unpark();
        }
        true
    }

    /// Whether the ring has a free slot now.
    pub fn has_room(&self) -> bool {
        let s = &*self.shared;
        s.head.load(Ordering::Relaxed) - s.tail.load(Ordering::Acquire) < s.slots.len() as u64
    }

    /// Tells the consumer no more items will come.
    pub fn close(&self) {
        self.shared.closed.store(true, Ordering::Release);
        if let Some(consumer) = self.shared.waker.get() {
            consumer.unpark();
        }
    }

    /// Whether the consumer is gone (the daemon is shutting down).
    pub fn consumer_gone(&self) -> bool {
        Arc::strong_count(&self.shared) == 1
    }
}

impl<T> Drop for Producer<T> {
    fn drop(&mut self) {
        self.shared.closed.store(true, Ordering::Release);
        if let Some(consumer) = self.shared.waker.get() {
            consumer.unpark();
        }
    }
}

impl<T: Send> Consumer<T> {
    /// From now on each push unparks the calling thread (`std::thread::park_timeout` in the
    /// consumer's idle loop). Call from the consuming thread.
    pub fn wake_this_thread_on_push(&self) {
        let _ = self.shared.waker.set(std::thread::current());
    }

    /// Items published and not yet consumed.
    pub fn len(&self) -> usize {
        let s = &*self.shared;
        (s.head.load(Ordering::Acquire) - s.tail.load(Ordering::Relaxed)) as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The oldest unconsumed item, read in place; it stays valid until [`Consumer::pop`].
    pub fn front(&self) -> Option<&T> {
        let s = &*self.shared;
        let tail = s.tail.load(Ordering::Relaxed);
        if s.head.load(Ordering::Acquire) == tail {
            return None;
        }
        // SAFETY: published (head > tail, Acquire) and not yet released to the producer; the
        // borrow of `self` keeps `pop` from running while the reference lives.
        Some(unsafe { &*s.slot(tail) })
    }

    /// Releases the oldest item's slot to the producer. Returns false when empty.
    pub fn pop(&mut self) -> bool {
        let s = &*self.shared;
        let tail = s.tail.load(Ordering::Relaxed);
        if s.head.load(Ordering::Acquire) == tail {
            return false;
        }
        s.tail.store(tail + 1, Ordering::Release);
        true
    }

    /// Pushes the producer refused since the ring was made.
    pub fn refused(&self) -> u64 {
        self.shared.refused.load(Ordering::Relaxed)
    }

    /// The producer closed the ring (or is gone) and everything it pushed was consumed.
    pub fn finished(&self) -> bool {
        self.shared.closed.load(Ordering::Acquire) && self.is_empty()
    }

    /// The producer closed the ring (or is gone); items may still be waiting.
    pub fn closed(&self) -> bool {
        self.shared.closed.load(Ordering::Acquire)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn items_come_out_in_order_and_a_full_ring_refuses() {
        let (mut p, mut c) = ring(3, || 0u32);
        for i in 0..3 {
            assert!(p.try_push_with(|s| *s = i));
        }
        assert!(!p.try_push_with(|s| *s = 99), "full");
        assert_eq!(c.refused(), 1);
        assert_eq!(c.len(), 3);
        for i in 0..3 {
            assert_eq!(c.front(), Some(&i));
            assert!(c.pop());
        }
        assert!(c.front().is_none());
        assert!(!c.pop());
        assert!(!c.finished());
        drop(p);
        assert!(c.finished());
    }

    #[test]
    fn two_threads_hand_over_every_item_intact() {
        // Each slot holds a block whose bytes all equal the sequence number: a torn or reordered
        // hand-off would show up as a block with mixed bytes or a skipped number.
        const N: u64 = 200_000;
        let (mut p, mut c) = ring(8, || [0u64; 32]);
        let producer = std::thread::spawn(move || {
            let mut i = 0;
            while i < N {
                if p.try_push_with(|s| s.fill(i)) {
                    i += 1;
                } else {
                    std::hint::spin_loop();
                }
            }
        });
        let mut expected = 0;
        while expected < N {
            if let Some(block) = c.front() {
                assert!(block.iter().all(|&v| v == expected), "item {expected} torn: {block:?}");
                c.pop();
                expected += 1;
            } else {
                std::hint::spin_loop();
            }
        }
        producer.join().unwrap();
        assert!(c.finished());
    }
}
