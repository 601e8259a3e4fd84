//! The counter sees this thread's allocations inside `allocations_in`, and nothing else.

use alloc_count::allocations_in;

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

#[test]
fn counts_this_threads_allocations_and_not_another_threads() {
    assert_eq!(
        allocations_in(|| drop(std::hint::black_box(Box::new(1.0)))),
        1
    );
    let mut v: Vec<u8> = Vec::with_capacity(1);
    assert_eq!(
        allocations_in(|| v.extend_from_slice(&[0; 64])),
        1,
        "a realloc"
    );
    assert_eq!(allocations_in(|| drop(vec![0u8; 32])), 1, "an alloc_zeroed");
    // A first spawn does one-time set-up (the minimum stack size from the environment).
    std::thread::scope(|s| drop(s.spawn(|| ())));
    let other = allocations_in(|| {
        std::thread::scope(|s| {
            s.spawn(|| drop(std::hint::black_box(vec![1u8; 1 << 16])));
        })
    });
    // Spawning may allocate on this thread (the thread's handle); the spawned thread's 64 KiB
    // vector is not counted, and neither is anything outside the closure.
    let spawn_only = allocations_in(|| std::thread::scope(|s| drop(s.spawn(|| ()))));
    assert_eq!(other, spawn_only);
    drop(std::hint::black_box(Box::new(2.0)));
    assert_eq!(allocations_in(|| ()), 0);
}
