//! Resumable record keeping, shared by `reproduce` and `sweep`.
//!
//! A run's records fall into groups (a scenario and planner of a reproduction, a shard of a
//! sweep). Each [`Group`] lives on disk as one consolidated file, `OUT/records/NAME.parquet`,
//! and, while a run is under way or after it was killed, a directory of parts,
//! `OUT/parts/NAME/` (per-step traces likewise: `OUT/traces/`, `OUT/trace-parts/`). A
//! [`Committer`] collects finished episodes and commits them as new parts at most every
//! [`COMMIT_INTERVAL`] (each part is written atomically by the analysis crate's writers, so a
//! killed run leaves whole parts only); a run started again reads back what is recorded
//! ([`recorded`]) and skips it; a finished group is consolidated by reading every record of its
//! files, each episode once ([`collect`]), writing the whole file and removing the parts
//! ([`Group::remove_parts`]). Which files belong to a group, in which order, is
//! [`beliefsteer_analysis::records::whole_then_parts`].

use anyhow::Context as _;
use beliefsteer_analysis::records;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The longest a finished episode waits before it is committed as (part of) a part.
pub const COMMIT_INTERVAL: Duration = Duration::from_secs(2);

/// One group's files: the consolidated file and the directory of its parts.
#[derive(Debug, Clone)]
pub struct Group {
    pub whole: PathBuf,
    pub parts: PathBuf,
}

impl Group {
    /// The records of group `name` under `out`: `records/NAME.parquet`, `parts/NAME/`.
    pub fn records(out: &Path, name: &str) -> Self {
        Self {
            whole: out.join("records").join(format!("{name}.parquet")),
            parts: out.join("parts").join(name),
        }
    }

    /// The traces of group `name` under `out`: `traces/NAME.parquet`, `trace-parts/NAME/`.
    pub fn traces(out: &Path, name: &str) -> Self {
        Self {
            whole: out.join("traces").join(format!("{name}.parquet")),
            parts: out.join("trace-parts").join(name),
        }
    }

    /// The group's files, the consolidated one first, then the parts in name order.
    pub fn files(&self) -> anyhow::Result<Vec<PathBuf>> {
        Ok(records::whole_then_parts(&self.whole, &self.parts)?)
    }

    /// Whether the group has a directory of parts.
    pub fn has_parts(&self) -> bool {
        self.parts.is_dir()
    }

    /// The path of a new part (creating the parts directory): `part-FIRST-SEQ-PID.parquet` when
    /// named by the first trial it holds, else `part-SEQ-PID.parquet`. SEQ counts this process's
    /// parts and PID is the process's, so no two processes or commits share a name.
    pub fn part_path(&self, first: Option<u32>, seq: usize) -> anyhow::Result<PathBuf> {
        std::fs::create_dir_all(&self.parts).with_context(|| self.parts.display().to_string())?;
        let pid = std::process::id();
        Ok(self.parts.join(match first {
            Some(first) => format!("part-{first:06}-{seq:06}-{pid}.parquet"),
            None => format!("part-{seq:06}-{pid}.parquet"),
        }))
    }

    /// Removes the parts directory (once its records are in the consolidated file).
    pub fn remove_parts(&self) -> anyhow::Result<()> {
        if self.parts.is_dir() {
            std::fs::remove_dir_all(&self.parts)
                .with_context(|| self.parts.display().to_string())?;
        }
        Ok(())
    }
}

/// Removes `dir` if it is empty (the parent of the groups' parts, once every group is
/// consolidated); anything else, a missing directory included, leaves it be.
pub fn remove_if_empty(dir: &Path) {
    let _ = std::fs::remove_dir(dir);
}

/// What is already recorded: the keys `read` finds in each of `files`, together.
pub fn recorded<K: Ord>(
    files: &[PathBuf],
    mut read: impl FnMut(&Path) -> anyhow::Result<Vec<K>>,
) -> anyhow::Result<BTreeSet<K>> {
    let mut done = BTreeSet::new();
    for f in files {
        done.extend(read(f)?);
    }
    Ok(done)
}

/// Every record `read` finds in `files`, by key, each key once: the first file that has it wins
/// (so a consolidated file, listed first, wins over parts that repeat its episodes).
pub fn collect<K: Ord, R>(
    files: &[PathBuf],
    mut read: impl FnMut(&Path) -> anyhow::Result<Vec<R>>,
    key: impl Fn(&R) -> K,
) -> anyhow::Result<BTreeMap<K, R>> {
    let mut all = BTreeMap::new();
    for f in files {
        for r in read(f)? {
            all.entry(key(&r)).or_insert(r);
        }
    }
    Ok(all)
}

/// Episodes finished and not yet committed, and how to commit them as parts.
pub trait Pending {
    /// Writes everything pending as new parts and forgets it; `seq` numbers the parts
    /// ([`Group::part_path`]), and is advanced past the ones written.
    fn commit(&mut self, seq: &mut usize) -> anyhow::Result<()>;
}

/// Commits a run's finished episodes as parts: at most every [`COMMIT_INTERVAL`] while the run
/// goes on ([`Committer::tick`], after each episode), and at the end ([`Committer::finish`]).
/// A failed commit does not stop the run; the first failure is kept and reported at the end.
pub struct Committer<P> {
    pub pending: P,
    last: Instant,
    seq: usize,
    failure: Option<anyhow::Error>,
}

impl<P: Pending> Committer<P> {
    pub fn new(pending: P) -> Self {
        Self {
            pending,
            last: Instant::now(),
            seq: 0,
            failure: None,
        }
    }

    fn commit(&mut self) -> anyhow::Result<()> {
        self.pending.commit(&mut self.seq)?;
        self.last = Instant::now();
        Ok(())
    }

    /// Commits if the last commit is [`COMMIT_INTERVAL`] old.
    pub fn tick(&mut self) {
        if self.last.elapsed() >= COMMIT_INTERVAL
            && let Err(e) = self.commit()
        {
            self.failure.get_or_insert(e);
        }
    }

    /// Commits what is left, then reports the first failure of the run, if any.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.commit()?;
        match self.failure {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
