//! [`Collective`] over MPI (the `mpi` feature, by the `mpi` crate): the
//! world communicator of a process started by `mpirun`.

use super::Collective;
use crate::error::Error;
use mpi::Count;
use mpi::datatype::PartitionMut;
use mpi::environment::{Threading, Universe};
use mpi::topology::{Communicator, SimpleCommunicator};
use mpi::traits::CommunicatorCollectives;

/// MPI for the life of this value: initialised by [`World::start`],
/// finalised when it is dropped (at the end of `main`).
pub struct World {
    _universe: Universe,
}

/// The environment variables by which `mpirun` (Open MPI's, MPICH's
/// Hydra, Slurm's PMI) tells a process that it is one of several.
const LAUNCHED_BY: [&str; 4] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "PMI_RANK"];

impl World {
    /// Initialises MPI and joins its world, when this process was started
    /// by `mpirun` (`None` otherwise: a binary built with the feature runs
    /// alone as without it, and never needs an MPI launcher). Products are
    /// gathered from whichever thread runs a command, one at a time, so MPI
    /// must allow calls from any thread, serialised.
    pub fn start() -> Result<Option<Self>, Error> {
        if !LAUNCHED_BY.iter().any(|v| std::env::var_os(v).is_some()) {
            return Ok(None);
        }
        let (universe, threading) = mpi::initialize_with_threading(Threading::Serialized)
            .ok_or_else(|| Error::Ranks {
                why: "MPI was initialised already".into(),
            })?;
        if threading < Threading::Serialized {
            return Err(Error::Ranks {
                why: format!(
                    "this MPI gives {threading:?} threading; products are gathered from a \
                     worker thread and need Serialized"
                ),
            });
        }
        super::join(Box::new(WorldCollective))?;
        Ok(Some(Self {
            _universe: universe,
        }))
    }
}

/// The world communicator, fetched at each call (its handle is a constant
/// of the MPI library, valid until finalisation).
struct WorldCollective;

impl Collective for WorldCollective {
    fn rank(&self) -> usize {
        SimpleCommunicator::world().rank() as usize
    }

    fn size(&self) -> usize {
        SimpleCommunicator::world().size() as usize
    }

    fn all_gather(&self, mine: &[f64], counts: &[usize], all: &mut [f64]) {
        let counts: Vec<Count> = counts.iter().map(|&c| c as Count).collect();
        let displacements: Vec<Count> = counts
            .iter()
            .scan(0, |offset, &c| {
                let at = *offset;
                *offset += c;
                Some(at)
            })
            .collect();
        let mut partition = PartitionMut::new(all, &counts[..], &displacements[..]);
        SimpleCommunicator::world().all_gather_varcount_into(mine, &mut partition);
    }
}
