//! Both cores for the maximiser and the two model fits: a deterministic
//! parallel map (every item is computed as it would be alone, and the
//! results come back in the order of the items, so they do not depend on
//! the number of threads).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// Threads to use: the machine's available parallelism, or
/// `RACELINE_THREADS` where it is set to a positive number (1 turns the
/// parallel paths off).
pub(crate) fn thread_count() -> usize {
    static COUNT: OnceLock<usize> = OnceLock::new();
    *COUNT.get_or_init(|| {
        std::env::var("RACELINE_THREADS")
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    })
}

/// `f` of every item, in the order of `items`, on up to [`thread_count`]
/// threads (the calling one among them), each taking the next item not yet
/// taken. A panic in `f` is raised again in the caller.
pub(crate) fn map_in_parallel<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = thread_count().min(items.len());
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let work = || {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(item) = items.get(i) else {
                return done;
            };
            done.push((i, f(item)));
        }
    };
    let mut slots: Vec<Option<R>> = (0..items.len()).map(|_| None).collect();
    std::thread::scope(|s| {
        let others: Vec<_> = (1..threads).map(|_| s.spawn(work)).collect();
        let mut all = work();
        for h in others {
            match h.join() {
                Ok(done) => all.extend(done),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
        for (i, r) in all {
            slots[i] = Some(r);
        }
    });
    slots
        .into_iter()
        .map(|r| r.expect("every item was computed"))
        .collect()
}

/// `(a(), b())`, `a` on a thread of its own where [`thread_count`] allows
/// more than one (each computed as it would be alone). A panic in either
/// is raised again in the caller.
pub(crate) fn join<A: Send, B>(a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B) -> (A, B) {
    if thread_count() <= 1 {
        let first = a();
        return (first, b());
    }
    std::thread::scope(|s| {
        let handle = s.spawn(a);
        let second = b();
        let first = handle
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (first, second)
    })
}

/// `items` cut into at most [`thread_count`] contiguous pieces of nearly
/// equal length, for a batched computation in parallel.
pub(crate) fn pieces<T>(items: &[T]) -> Vec<&[T]> {
    let parts = thread_count().clamp(1, items.len().max(1));
    let size = items.len().div_ceil(parts).max(1);
    items.chunks(size).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_parallel_map_keeps_the_order_of_the_items() {
        let items: Vec<u64> = (0..97).collect();
        let squares = map_in_parallel(&items, |v| v * v);
        assert_eq!(squares, items.iter().map(|v| v * v).collect::<Vec<_>>());
        assert!(map_in_parallel(&[] as &[u64], |v| *v).is_empty());
        let (a, b) = join(|| (0..1000u64).sum::<u64>(), || 7 * 6);
        assert_eq!((a, b), (499_500, 42));
        let cut = pieces(&items);
        assert_eq!(cut.concat(), items);
        assert!(cut.len() <= thread_count());
    }
}
