//! The worker threads of a computation: every parallel loop of the library
//! runs in the current rayon pool, and [`with_threads`] gives a call a pool
//! of its own size.

use crate::error::Error;

/// The most worker threads a pool may be asked for: far above any machine
/// this runs on, and low enough that a typing slip (`--threads 100000`) is
/// refused at once instead of spawning threads for a minute.
pub const MAX_THREADS: usize = 1024;

/// Runs `f` in a rayon pool of `threads` workers (all cores when `None`),
/// returning its result and the pool's size. `threads` must be 1 to
/// [`MAX_THREADS`]; `name` is the argument's name for the error.
pub fn with_threads<T: Send>(
    name: &str,
    threads: Option<usize>,
    f: impl FnOnce() -> T + Send,
) -> Result<(T, usize), Error> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        if !(1..=MAX_THREADS).contains(&n) {
            return Err(Error::invalid(
                name,
                format!("a whole number from 1 to {MAX_THREADS}"),
                n,
            ));
        }
        builder = builder.num_threads(n);
    }
    let pool = builder.build().map_err(|e| Error::Threads {
        asked: threads,
        why: e.to_string(),
    })?;
    let size = pool.current_num_threads();
    Ok((pool.install(f), size))
}
