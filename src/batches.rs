//! Work handed out in batches to one task per compute thread, and buffers
//! of borrows kept across frames: what the IK systems share to run in
//! parallel without allocating.

use bevy::tasks::ComputeTaskPool;
use std::sync::{Mutex, PoisonError};

/// Runs `solve` over `items`, [`BATCH_ITEMS`] at a time, on one task per
/// compute thread, each task with its own scratch (`scratch` grows to the
/// number of tasks, once) and each batch with its own output (`outputs`
/// grows to the number of batches, once: the `n`th batch gets the `n`th,
/// whichever task takes it, so what the batches queue reads back in item
/// order, with [`drain_in_order`]); in place when there is one thread or
/// too few items to be worth a task each. The tasks take the next batch as they finish one, so a
/// thread slowed down (by a costlier batch, or by other work on its core)
/// takes fewer: the tasks end together.
pub(crate) fn solve_in_batches<T: Send, O: Default + Send, S: Default + Send>(
    items: &mut [T],
    outputs: &mut Vec<CacheLine<O>>,
    scratch: &mut Vec<CacheLine<S>>,
    solve: impl Fn(&mut [T], &mut O, &mut S) + Sync,
) {
    /// Fewest items per task: below that, a task costs more than it saves.
    const MIN_PART: usize = 32;
    let threads = ComputeTaskPool::try_get().map_or(1, |pool| pool.thread_num());
    let tasks = threads.min(items.len() / MIN_PART).max(1);
    if scratch.len() < tasks {
        scratch.resize_with(tasks, CacheLine::default);
    }
    let batches = items.len().div_ceil(BATCH_ITEMS);
    if outputs.len() < batches {
        outputs.resize_with(batches, CacheLine::default);
    }
    let batches = items.chunks_mut(BATCH_ITEMS).zip(outputs.iter_mut());
    if tasks == 1 {
        for (batch, output) in batches {
            solve(batch, &mut output.0, &mut scratch[0].0);
        }
        return;
    }
    // The batches not yet taken. One lock per batch taken, held for the
    // few instructions of `next`; a batch is tens of microseconds of work.
    let batches = Mutex::new(batches);
    let next_batch = || {
        batches
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .next()
    };
    let (solve, next_batch) = (&solve, &next_batch);
    let (own, others) = scratch[..tasks].split_at_mut(1);
    // This thread does not run the pool's other tasks while it waits (the
    // `false`): the system returns as soon as its own batches are done.
    ComputeTaskPool::get().scope_with_executor(false, None, |scope| {
        for scratch in others {
            scope.spawn(async move {
                while let Some((batch, output)) = next_batch() {
                    solve(batch, &mut output.0, &mut scratch.0);
                }
            });
        }
        // This thread takes batches too, from the start (one task fewer to
        // allocate and to wake a thread for).
        while let Some((batch, output)) = next_batch() {
            solve(batch, &mut output.0, &mut own[0].0);
        }
    });
}

/// What the batches queued into their outputs (see [`solve_in_batches`]),
/// taken out in item order; the buffers stay for the next frame.
pub(crate) fn drain_in_order<T>(outputs: &mut [CacheLine<Vec<T>>]) -> impl Iterator<Item = T> + '_ {
    outputs.iter_mut().flat_map(|output| output.0.drain(..))
}

/// A value alone on its cache lines (128 bytes: x86 prefetches lines in
/// pairs). The tasks' scratch and the batches' outputs sit side by side in
/// their `Vec`s; without this, two threads pushing into neighbouring ones
/// would keep taking the shared line from each other.
#[derive(Default)]
#[repr(align(128))]
pub(crate) struct CacheLine<T>(pub(crate) T);

/// How many items [`solve_in_batches`] hands `solve` at a time: enough to
/// keep the SIMD lanes full, few enough that each item's state is still in
/// the cache when its results are applied (at 10,000 characters, one pass
/// over all the states leaves the cache before the next begins), and that
/// the tasks can share the batches out evenly.
pub(crate) const BATCH_ITEMS: usize = 64;

/// The per-item scratch of a frame's `count` items: `frames` grown to
/// `count` where it is shorter (never shrunk, so each frame's buffers keep
/// their allocations), one `&mut` per item.
pub(crate) fn frames_for<F: Default>(
    frames: &mut Vec<F>,
    count: usize,
) -> core::slice::IterMut<'_, F> {
    if frames.len() < count {
        frames.resize_with(count, F::default);
    }
    frames.iter_mut()
}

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
    fn every_item_is_solved_once_in_batches_on_one_task_per_thread() {
        let pool = ComputeTaskPool::get_or_init(|| TaskPoolBuilder::new().num_threads(2).build());
        assert!(pool.thread_num() >= 2);
        for len in [0, 1, 63, 64, 65, 1001] {
            let mut items = vec![0u32; len];
            for (index, item) in items.iter_mut().enumerate() {
                *item = index as u32;
            }
            let mut scratch: Vec<CacheLine<(usize, usize)>> = Vec::new();
            let mut outputs: Vec<CacheLine<Vec<u32>>> = Vec::new();
            solve_in_batches(
                &mut items,
                &mut outputs,
                &mut scratch,
                |batch, output, (solved, batches)| {
                    assert!(!batch.is_empty() && batch.len() <= BATCH_ITEMS);
                    output.extend(batch.iter().copied());
                    batch.iter_mut().for_each(|item| *item += 1);
                    *solved += batch.len();
                    *batches += 1;
                },
            );
            assert!(
                items
                    .iter()
                    .enumerate()
                    .all(|(i, &item)| item == i as u32 + 1),
                "{len} items"
            );
            // Each batch's output is its own, in item order.
            let queued: Vec<u32> = drain_in_order(&mut outputs).collect();
            assert_eq!(queued, (0..len as u32).collect::<Vec<_>>());
            assert!(outputs.iter().all(|output| output.0.is_empty()));
            assert_eq!(scratch.iter().map(|s| s.0.0).sum::<usize>(), len);
            assert_eq!(
                scratch.iter().map(|s| s.0.1).sum::<usize>(),
                len.div_ceil(BATCH_ITEMS)
            );
            // Tasks only when each gets at least 32 items.
            assert_eq!(scratch.len(), if len >= 64 { 2 } else { 1 }, "{len} items");
        }
    }

    #[test]
    fn a_slow_task_takes_fewer_batches() {
        let pool = ComputeTaskPool::get_or_init(|| TaskPoolBuilder::new().num_threads(2).build());
        assert!(pool.thread_num() >= 2);
        let mut items = vec![0u32; 16 * BATCH_ITEMS];
        // Task 0's batches take 5 ms each, task 1's nothing: task 1 must
        // take more than half (with fixed parts it would take 8 of 16).
        let mut scratch = vec![CacheLine((0, 0)), CacheLine((1, 0))];
        let mut outputs: Vec<CacheLine<()>> = Vec::new();
        solve_in_batches(
            &mut items,
            &mut outputs,
            &mut scratch,
            |_, _, (task, batches)| {
                if *task == 0 {
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                *batches += 1;
            },
        );
        let taken = [scratch[0].0.1, scratch[1].0.1];
        assert_eq!(taken[0] + taken[1], 16);
        assert!(taken[1] > 8, "batches taken: {taken:?}");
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
