//! Work spread over the cores with scoped threads (no pool: the readers
//! run a few large, even tasks).

/// The number of threads to use: the cores available.
pub(crate) fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `f` over `items`, dealt round-robin to one scoped thread per core (the
/// calling thread takes the first share); results in item order.
pub(crate) fn map<T: Send, R: Send>(items: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    let threads = threads().min(items.len());
    if threads <= 1 {
        return items.into_iter().map(f).collect();
    }
    let mut shares: Vec<Vec<(usize, T)>> = (0..threads).map(|_| Vec::new()).collect();
    for (i, x) in items.into_iter().enumerate() {
        shares[i % threads].push((i, x));
    }
    let f = &f;
    let run = move |share: Vec<(usize, T)>| -> Vec<(usize, R)> {
        share.into_iter().map(|(i, x)| (i, f(x))).collect()
    };
    let mut out: Vec<(usize, R)> = std::thread::scope(|s| {
        let mut shares = shares.into_iter();
        let mine = shares.next().expect("threads >= 2");
        let handles: Vec<_> = shares.map(|sh| s.spawn(move || run(sh))).collect();
        let mut out = run(mine);
        for h in handles {
            out.extend(h.join().expect("a worker does not panic"));
        }
        out
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

/// A zeroed column of `n` values for a reader to fill from several
/// threads. On Linux a large one is given transparent huge pages where the
/// kernel offers them on request (`madvise` mode, Debian's default): its
/// first touch then faults once per 2 MiB instead of once per 4 KiB page.
/// A 10-minute 4 kHz Parquet log of 13 columns is 250 MB of columns, whose
/// page faults took a large share of the read's time before huge pages
/// (the ingest benchmark's figures: docs/measurements.md).
pub(crate) fn zeroed_column(n: usize) -> Vec<f64> {
    let v = vec![0.0; n];
    #[cfg(target_os = "linux")]
    advise_huge_pages(&v);
    v
}

#[cfg(target_os = "linux")]
fn advise_huge_pages(v: &[f64]) {
    const HUGE: usize = 2 << 20;
    let start = v.as_ptr() as usize;
    let end = start + std::mem::size_of_val(v);
    let (lo, hi) = (start.next_multiple_of(HUGE), end / HUGE * HUGE);
    if hi > lo {
        // SAFETY: [lo, hi) lies inside `v`'s allocation, which outlives
        // the call; MADV_HUGEPAGE changes only how the kernel backs those
        // pages, never their contents, and a refusal (no THP) is ignored.
        unsafe {
            libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
        }
    }
}
