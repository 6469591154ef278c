//! Work split into one part per compute thread, and buffers of borrows
//! kept across frames: what the IK systems share to run in parallel
//! without allocating.

use bevy::tasks::ComputeTaskPool;

/// Runs `solve` over `items` in one part per compute thread, each part
/// with its own scratch (`scratch` grows to the number of parts, once);
/// in place when there is one thread or too few items to be worth a task
/// each.
pub(crate) fn solve_in_parts<T: Send, S: Default + Send>(
    items: &mut [T],
    scratch: &mut Vec<S>,
    solve: impl Fn(&mut [T], &mut S) + Sync,
) {
    /// Fewest items per part: below that, a task costs more than it saves.
    const MIN_PART: usize = 32;
    let threads = ComputeTaskPool::try_get().map_or(1, |pool| pool.thread_num());
    let parts = threads.min(items.len() / MIN_PART).max(1);
    if scratch.len() < parts {
        scratch.resize_with(parts, S::default);
    }
    if parts == 1 {
        solve(items, &mut scratch[0]);
        return;
    }
    let part_size = items.len().div_ceil(parts);
    let solve = &solve;
    ComputeTaskPool::get().scope(|scope| {
        for (part, scratch) in items.chunks_mut(part_size).zip(scratch.iter_mut()) {
            scope.spawn(async move { solve(part, scratch) });
        }
    });
}

/// How many items a part hands its batched solve at a time: enough to keep
/// the SIMD lanes full, few enough that each item's state is still in the
/// cache when its results are applied (at 10,000 characters, one pass
/// over a part's whole state leaves the cache before the next begins).
pub(crate) const BATCH_ITEMS: usize = 64;

/// `vec`'s allocation, emptied, for items of another type of the same size
/// and alignment (here: the same chains borrowing for another frame), so a
/// buffer of borrows can be kept across frames without reallocating.
pub(crate) fn reuse_vec<T, U>(mut vec: Vec<T>) -> Vec<U> {
    const {
        assert!(size_of::<T>() == size_of::<U>() && align_of::<T>() == align_of::<U>());
    }
    vec.clear();
    // An empty `Vec` collected from its own `into_iter` keeps its buffer
    // (std's in-place collection); no element is ever mapped.
    vec.into_iter().map(|_| unreachable!()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::tasks::TaskPoolBuilder;

    #[test]
    fn every_item_is_solved_once_in_one_part_per_thread() {
        let pool = ComputeTaskPool::get_or_init(|| TaskPoolBuilder::new().num_threads(2).build());
        assert!(pool.thread_num() >= 2);
        for len in [0, 1, 63, 64, 1001] {
            let mut items = vec![0u32; len];
            let mut scratch: Vec<usize> = Vec::new();
            solve_in_parts(&mut items, &mut scratch, |part, solved| {
                part.iter_mut().for_each(|item| *item += 1);
                *solved += part.len();
            });
            assert!(items.iter().all(|&item| item == 1), "{len} items");
            assert_eq!(scratch.iter().sum::<usize>(), len);
            // Parts only when each gets at least 32 items.
            assert_eq!(scratch.len(), if len >= 64 { 2 } else { 1 }, "{len} items");
        }
    }

    #[test]
    fn a_reused_vec_keeps_its_buffer() {
        let values = [1u32, 2, 3];
        let mut borrows: Vec<&u32> = Vec::with_capacity(64);
        borrows.extend(&values);
        let (buffer, capacity) = (borrows.as_ptr() as usize, borrows.capacity());
        let reused: Vec<&'static u32> = reuse_vec(borrows);
        assert!(reused.is_empty());
        assert_eq!(
            (reused.as_ptr() as usize, reused.capacity()),
            (buffer, capacity)
        );
    }
}
