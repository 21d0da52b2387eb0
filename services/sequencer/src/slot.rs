//! One job at a time: the sequencer's rule for a run request that arrives
//! while a job runs.
//!
//! A request for another job is refused at once ([`Busy`], naming the job
//! that runs and its journal); a request to resume the running job's own
//! journal (a client that lost the sequencer's answer asks again), or the
//! running request itself delivered again (the same request id), waits for
//! it to end, then runs. A request delivered again after its run ended
//! (one of the last [`REMEMBERED_REQUESTS`] finished, same id and journal)
//! is told so too: it resumes that run's journal instead of starting the
//! job over.
//!
//! ## Entry points
//! - [`JobSlot::enter`]`(job, journal, resume, request_id)`: the slot while
//!   the returned [`Entered`] lives, or [`Busy`].
//! - [`JobSlot::drain`]: waits for the running job to end (shutdown).

use rfa_shared::ids::JobId;
use std::path::{Path, PathBuf};

/// How many finished requests (id and journal) a slot remembers, to know
/// one delivered again after its run ended: a second delivery comes within
/// seconds (a client's quick retry, a router's return), while other runs
/// take minutes.
pub const REMEMBERED_REQUESTS: usize = 16;

/// The job a sequencer runs now, if any.
#[derive(Debug, Default)]
pub struct JobSlot {
    /// Held by the running job for as long as it runs.
    turn: tokio::sync::Mutex<()>,
    /// Which job holds `turn`, readable without waiting for it.
    running: std::sync::Mutex<Option<Running>>,
    /// The last finished requests that named themselves, oldest first.
    finished: std::sync::Mutex<std::collections::VecDeque<(String, PathBuf)>>,
}

#[derive(Debug, Clone)]
struct Running {
    job: JobId,
    journal: PathBuf,
    request_id: Option<String>,
}

/// Why [`JobSlot::enter`] refuses: another job runs (or the same job on
/// another journal, or not resuming).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the sequencer is running job {job} (journal {}) and runs one job at a time", .journal.display())]
pub struct Busy {
    pub job: JobId,
    pub journal: PathBuf,
}

/// The slot, held until dropped.
#[must_use = "the slot is free again when this drops"]
pub struct Entered<'a> {
    slot: &'a JobSlot,
    _turn: tokio::sync::MutexGuard<'a, ()>,
}

impl Drop for Entered<'_> {
    fn drop(&mut self) {
        // Cleared before the turn is released (fields drop after this).
        let ended = self.slot.running.lock().unwrap_or_else(|poisoned| poisoned.into_inner()).take();
        if let Some(Running { request_id: Some(request), journal, .. }) = ended {
            let mut finished = self.slot.finished.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
            // A second delivery's run ends with the first's id: one entry.
            finished.retain(|(f, j)| !(*f == request && *j == journal));
            if finished.len() >= REMEMBERED_REQUESTS {
                finished.pop_front();
            }
            finished.push_back((request, journal));
        }
    }
}

impl JobSlot {
    /// Takes the slot for `job` writing `journal`, asked by the request
    /// named `request_id` (the client's, if it names its requests).
    ///
    /// Behavior: free: taken at once. Held by a job writing the same
    /// `journal` and `resume` asked, or by the same request (the same
    /// `request_id`, delivered again): waits until that job ends (or for a
    /// job just ending). Otherwise refused at once.
    ///
    /// Returns: the slot, and whether this request was delivered before:
    /// it is the running one, or one of the last [`REMEMBERED_REQUESTS`]
    /// finished with this `journal` (its caller then resumes the journal
    /// that run wrote rather than starting it over).
    ///
    /// Errors: [`Busy`] with the running job and its journal.
    pub async fn enter(
        &self,
        job: &JobId,
        journal: &Path,
        resume: bool,
        request_id: Option<&str>,
    ) -> Result<(Entered<'_>, bool), Busy> {
        let (turn, again) = match self.turn.try_lock() {
            Ok(free) => (free, false),
            Err(_) => {
                let running = self.running.lock().unwrap_or_else(|p| p.into_inner()).clone();
                let again =
                    running.as_ref().is_some_and(|r| request_id.is_some() && r.request_id.as_deref() == request_id);
                match running {
                    Some(r) if !again && !(resume && r.journal == journal) => {
                        return Err(Busy { job: r.job, journal: r.journal });
                    }
                    _ => (self.turn.lock().await, again),
                }
            }
        };
        let finished_before = request_id.is_some_and(|id| {
            let finished = self.finished.lock().unwrap_or_else(|p| p.into_inner());
            finished.iter().any(|(f, j)| f == id && j == journal)
        });
        let again = again || finished_before;
        *self.running.lock().unwrap_or_else(|p| p.into_inner()) = Some(Running {
            job: job.clone(),
            journal: journal.to_path_buf(),
            request_id: request_id.map(str::to_string),
        });
        Ok((Entered { slot: self, _turn: turn }, again))
    }

    /// Waits until no job runs and keeps the slot until the returned guard
    /// drops: a sequencer shutting down lets its running job finish.
    pub async fn drain(&self) -> tokio::sync::MutexGuard<'_, ()> {
        self.turn.lock().await
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::time::Duration;

    fn id(s: &str) -> JobId {
        JobId::new(s).unwrap()
    }

    #[tokio::test]
    async fn another_job_is_refused_while_one_runs_and_admitted_after() {
        let slot = JobSlot::default();
        let a = slot.enter(&id("a"), Path::new("out/a.jsonl"), false, Some("client-1")).await.unwrap();
        let refused = slot.enter(&id("b"), Path::new("out/b.jsonl"), false, Some("client-2")).await.err();
        assert_eq!(refused, Some(Busy { job: id("a"), journal: "out/a.jsonl".into() }));
        // The same journal without --resume is a new run: refused too, from
        // another request or from one that names none.
        assert!(slot.enter(&id("a"), Path::new("out/a.jsonl"), false, Some("client-3")).await.is_err());
        assert!(slot.enter(&id("a"), Path::new("out/a.jsonl"), false, None).await.is_err());
        drop(a);
        assert!(slot.enter(&id("b"), Path::new("out/b.jsonl"), false, None).await.is_ok());
    }

    #[tokio::test(flavor = "multi_thread")]
    async fn resuming_the_running_journal_waits_for_the_job_to_end() {
        let slot = Arc::new(JobSlot::default());
        let first = slot.enter(&id("a"), Path::new("out/a.jsonl"), false, None).await.unwrap();
        let again = {
            let slot = slot.clone();
            tokio::spawn(async move {
                let entered = slot.enter(&id("a"), Path::new("out/a.jsonl"), true, None).await.is_ok();
                entered
            })
        };
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert!(!again.is_finished(), "entered while the first run held the slot");
        drop(first);
        assert!(again.await.unwrap(), "refused once the first run had ended");
        // The resumed run has ended too: the slot is free.
        assert!(slot.enter(&id("b"), Path::new("out/b.jsonl"), false, None).await.is_ok());
    }

    /// The running request delivered again (its id) waits for the run, and
    /// is told it is the same request; the resume of another request is
    /// not.
    #[tokio::test(flavor = "multi_thread")]
    async fn the_running_request_delivered_again_waits_for_its_run() {
        let slot = Arc::new(JobSlot::default());
        let first = slot.enter(&id("a"), Path::new("out/a.jsonl"), false, Some("client-1")).await.unwrap();
        let again = {
            let slot = slot.clone();
            tokio::spawn(async move {
                slot.enter(&id("a"), Path::new("out/a.jsonl"), false, Some("client-1")).await.map(|(_, again)| again)
            })
        };
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert!(!again.is_finished(), "entered while the first run held the slot");
        drop(first);
        assert_eq!(again.await.unwrap(), Ok(true));
        let (held, again) = slot.enter(&id("a"), Path::new("out/a.jsonl"), false, Some("client-2")).await.unwrap();
        assert!(!again, "another request on a free slot is no second delivery");
        drop(held);
    }

    /// A request delivered again after its run ended is known by its id
    /// and journal (it resumes instead of starting over) while it is among
    /// the last finished; the same id with another journal, and requests
    /// without an id, are new runs.
    #[tokio::test]
    async fn a_finished_request_delivered_again_is_known_for_a_while() {
        async fn run(slot: &JobSlot, job: &str, journal: &str, request: Option<&str>) -> Result<bool, Busy> {
            slot.enter(&id(job), Path::new(journal), false, request).await.map(|(_, again)| again)
        }
        let slot = JobSlot::default();
        assert_eq!(run(&slot, "a", "out/a.jsonl", Some("client-1")).await, Ok(false));
        assert_eq!(run(&slot, "a", "out/a.jsonl", Some("client-1")).await, Ok(true));
        assert_eq!(run(&slot, "a", "out/other.jsonl", Some("client-1")).await, Ok(false));
        assert_eq!(run(&slot, "a", "out/a.jsonl", None).await, Ok(false));
        // Forgotten once as many other requests have finished since.
        for k in 0..REMEMBERED_REQUESTS {
            let request = format!("client-{}", k + 2);
            assert_eq!(run(&slot, "b", "out/b.jsonl", Some(&request)).await, Ok(false));
        }
        assert_eq!(run(&slot, "a", "out/a.jsonl", Some("client-1")).await, Ok(false));
    }

    /// A request whose second delivery ran too is remembered once: it
    /// takes no second place among the last finished, so the oldest other
    /// one is not forgotten early.
    #[tokio::test]
    async fn a_request_finished_twice_is_remembered_once() {
        async fn run(slot: &JobSlot, request: &str) -> bool {
            slot.enter(&id("a"), Path::new("out/a.jsonl"), false, Some(request)).await.map(|(_, again)| again).unwrap()
        }
        let slot = JobSlot::default();
        assert!(!run(&slot, "oldest").await);
        assert!(!run(&slot, "twice").await);
        // The slot full: the oldest, the twice-delivered and 14 others.
        for k in 0..REMEMBERED_REQUESTS - 2 {
            assert!(!run(&slot, &format!("other-{k}")).await);
        }
        assert!(run(&slot, "twice").await, "its second delivery is known");
        // Two entries for "twice" would have pushed out the oldest.
        assert!(run(&slot, "oldest").await, "the oldest is still remembered");
    }
}
