//! The worker threads of a computation: every parallel loop of the library
//! runs in the current rayon pool, and [`with_threads`] gives a call a pool
//! of its own size; faer's dense kernels get [`dense_parallelism`].

use crate::error::Error;

/// The most worker threads a pool may be asked for: far above any machine
/// this runs on, and low enough that a typing slip (`--threads 100000`) is
/// refused at once instead of spawning threads for a minute.
pub const MAX_THREADS: usize = 1024;

/// The degree of parallelism given to faer's dense kernels (the reference
/// LU, the dense product, the coarse space's Cholesky factors): a fixed
/// number, not the pool's thread count. faer cuts its work by the degree
/// it is given, and with the cuts the order of its sums, so a fixed degree
/// gives the same bits on any number of threads, and under `mpirun` (one
/// thread a rank) the one process's. The work still runs in the current
/// pool, on at most this many of its threads at once; on two threads it
/// costs nothing measurable (docs/PERFORMANCE_HISTORY.md, "The direct
/// sum's ranks sum mutual tiles").
pub const DENSE_DEGREE: usize = 8;

/// [`DENSE_DEGREE`] as faer's parallelism.
pub fn dense_parallelism() -> faer::Par {
    faer::Par::rayon(DENSE_DEGREE)
}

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
