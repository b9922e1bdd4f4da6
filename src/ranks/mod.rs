//! Several processes sharing one computation (docs/MODEL.md §12): under
//! `mpirun -np K` every rank holds every sphere, computes the velocities of
//! its share of the targets in each product of the direct sum or the tree,
//! and the shares are gathered so that every rank holds the whole velocity
//! vector. Everything else (GMRES, preconditioners, the integrator) then
//! runs replicated on identical numbers: each target's sum is the same
//! whichever rank computes it, so the results are those of one process.
//!
//! The library knows ranks only through [`Collective`]; the `mpi` feature's
//! `mpi::World` is its implementation over MPI. Products are shared only
//! on a thread that asked for it with [`distributed`] (the `solve` and `run`
//! commands do), so that operators applied from anywhere else — concurrent
//! tasks of a pool, the Python module — never enter a collective the other
//! ranks are not in.

#[cfg(feature = "mpi")]
pub mod mpi;
mod shares;

pub(crate) use shares::Shares;

use crate::error::Error;
use std::cell::Cell;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// What the products need of a communicator: who this is, how many there
/// are, and one gathering collective. Every rank calls it in the same
/// order with matching counts.
pub trait Collective: Send + Sync {
    /// This process's rank, 0 to `size() − 1`.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Every rank's `mine` concatenated in rank order into `all`
    /// (`MPI_Allgatherv`); `counts[r]` is rank `r`'s length, and
    /// `mine.len() == counts[rank()]`.
    fn all_gather(&self, mine: &[f64], counts: &[usize], all: &mut [f64]);
}

/// The ranks this process belongs to, once joined ([`join`]).
static TEAM: OnceLock<Box<dyn Collective>> = OnceLock::new();

/// Seconds spent in [`Collective::all_gather`] by this process, as bits of
/// an `f64`.
static COMMUNICATION_BITS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Whether products on this thread are shared among the ranks.
    static DISTRIBUTING: Cell<bool> = const { Cell::new(false) };
}

/// Makes `team` the ranks of this process, once; a process that never
/// joins is rank 0 of 1.
pub fn join(team: Box<dyn Collective>) -> Result<(), Error> {
    TEAM.set(team).map_err(|_| Error::Ranks {
        why: "this process has already joined its ranks".into(),
    })
}

/// This process's rank (0 alone).
pub fn rank() -> usize {
    TEAM.get().map_or(0, |t| t.rank())
}

/// The number of ranks (1 alone).
pub fn size() -> usize {
    TEAM.get().map_or(1, |t| t.size())
}

/// Whether this process writes files and prints: rank 0.
pub fn is_root() -> bool {
    rank() == 0
}

/// Runs `f` with the products it applies on this thread shared among the
/// ranks. Every rank must make the same calls inside it, in the same order.
pub fn distributed<T>(f: impl FnOnce() -> T) -> T {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            DISTRIBUTING.with(|d| d.set(self.0));
        }
    }
    let _restore = Restore(DISTRIBUTING.with(|d| d.replace(true)));
    f()
}

/// The ranks that share a product applied here: joined, more than one, and
/// inside [`distributed`] on this thread.
pub(crate) fn sharing() -> Option<&'static dyn Collective> {
    let team = TEAM.get()?;
    (team.size() > 1 && DISTRIBUTING.with(Cell::get)).then_some(team.as_ref())
}

/// [`Collective::all_gather`], its time counted in
/// [`communication_seconds`].
pub(crate) fn all_gather(team: &dyn Collective, mine: &[f64], counts: &[usize], all: &mut [f64]) {
    let start = std::time::Instant::now();
    team.all_gather(mine, counts, all);
    let spent = start.elapsed().as_secs_f64();
    let _ = COMMUNICATION_BITS.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |bits| {
        Some((f64::from_bits(bits) + spent).to_bits())
    });
}

/// Seconds this process has spent gathering shares so far.
pub fn communication_seconds() -> f64 {
    f64::from_bits(COMMUNICATION_BITS.load(Ordering::Relaxed))
}

/// Whether any rank says `yes`; every rank gets the same answer. Alone (or
/// outside [`distributed`]), `yes` itself. What a run's stop check and its
/// set-up agree on, so that no rank stops, or fails, while the others wait
/// for it in a product.
pub fn any(yes: bool) -> bool {
    let Some(team) = sharing() else {
        return yes;
    };
    let counts = vec![1; team.size()];
    let mut all = vec![0.0; team.size()];
    all_gather(team, &[f64::from(u8::from(yes))], &counts, &mut all);
    all.iter().any(|&v| v != 0.0)
}

/// `result` if every rank's set-up succeeded; otherwise this rank's own
/// error, or [`Error::Ranks`] naming another rank's failure.
pub fn agree<T>(result: Result<T, Error>) -> Result<T, Error> {
    if any(result.is_err()) && result.is_ok() {
        return Err(Error::Ranks {
            why: "another rank failed (its message is on rank 0's stderr, or its own)".into(),
        });
    }
    result
}

/// One product shared among `team`: this rank computes the values of its
/// units (`compute`, given its range of units of `shares`), every rank's
/// values are gathered, and `unpack` receives each rank's range with its
/// values, in rank order. `values(range)` is the number of values of a
/// range of units. The seconds of `compute` travel with the values, and
/// rebalance `shares` for the next product.
pub(crate) fn share_product(
    team: &dyn Collective,
    shares: &mut Shares,
    values: impl Fn(std::ops::Range<usize>) -> usize,
    compute: impl FnOnce(std::ops::Range<usize>) -> Vec<f64>,
    mut unpack: impl FnMut(std::ops::Range<usize>, &[f64]),
) {
    let ranks = team.size();
    assert_eq!(shares.ranks(), ranks, "shares cut for these ranks");
    let start = std::time::Instant::now();
    let mut mine = compute(shares.range(team.rank()));
    mine.push(start.elapsed().as_secs_f64());
    let counts: Vec<usize> = (0..ranks).map(|r| values(shares.range(r)) + 1).collect();
    assert_eq!(
        mine.len(),
        counts[team.rank()],
        "values of this rank's units"
    );
    let mut all = vec![0.0; counts.iter().sum()];
    all_gather(team, &mine, &counts, &mut all);
    let mut seconds = Vec::with_capacity(ranks);
    let mut offset = 0;
    for (r, &count) in counts.iter().enumerate() {
        unpack(shares.range(r), &all[offset..offset + count - 1]);
        seconds.push(all[offset + count - 1]);
        offset += count;
    }
    shares.rebalance(&seconds);
}

/// The ranks of a command, for its summary.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RanksReport {
    /// The number of ranks (1 without `mpirun`).
    pub size: usize,
    /// Seconds rank 0 spent gathering shares so far (0 alone).
    pub communication_seconds: f64,
}

impl RanksReport {
    /// This process's ranks and communication so far.
    pub fn now() -> Self {
        Self {
            size: size(),
            communication_seconds: communication_seconds(),
        }
    }
}

/// `compute` of this rank's run of `units` units cut evenly, gathered:
/// every rank gets the values of every unit, in order. `values(range)` is
/// the number of values of a range of units. For work done once (the
/// accuracy control's samples), with no measured balance to keep.
pub(crate) fn gather_evenly(
    team: &dyn Collective,
    units: usize,
    values: impl Fn(std::ops::Range<usize>) -> usize,
    compute: impl FnOnce(std::ops::Range<usize>) -> Vec<f64>,
) -> Vec<f64> {
    let mut shares = Shares::new(vec![1.0; units], team.size());
    let mut all = Vec::with_capacity(values(0..units));
    share_product(team, &mut shares, values, compute, |_, v| {
        all.extend_from_slice(v)
    });
    all
}
