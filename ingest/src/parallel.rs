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
