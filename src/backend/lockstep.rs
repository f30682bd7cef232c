//! The lockstep batcher: many episodes' evaluation requests in one batch.
//!
//! Every planner's evaluator in a batched run is a [`Client`] of one [`Lockstep`]: a call to
//! `evaluate` hands the requests over and blocks; when every episode in flight is blocked there
//! (or has finished), the last one to arrive evaluates everything handed over, grouped by model
//! (one batch per distinct evaluator model: one GPU dispatch for all the episodes of a scenario
//! and planner), and wakes the others with their results. Between evaluations the episodes' own
//! work (belief updates, steering QPs, the world step) runs in parallel on their threads.
//!
//! Each request's evaluation depends on the request only, never on the batch it went in, so a
//! batched run gives the records of an unbatched one. The batched runner
//! ([`crate::experiment::runner`]) drives it.

use super::{Backend, BackendError};
use crate::risk::{
    CpuEvaluator, Cvar, Entropy, Evaluation, Evaluator, Request, RequestKey, Snapshot,
};
use crate::vehicle::PathControl;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

/// A request handed to the batcher, owned (its episode thread waits until it is evaluated).
struct Owned {
    snapshot: Arc<Snapshot>,
    mode: usize,
    controls: Vec<PathControl>,
    key: RequestKey,
    cvar: Cvar,
    entropy: Entropy,
}

/// One evaluator call waiting in the current round.
struct Ticket {
    id: u64,
    model: usize,
    requests: Vec<Owned>,
}

#[derive(Default)]
struct State {
    /// Episodes in flight.
    active: usize,
    /// Of those, how many are blocked in `evaluate`.
    waiting: usize,
    next_ticket: u64,
    pending: Vec<Ticket>,
    done: Vec<(u64, Vec<Evaluation>)>,
    /// The distinct models seen and their evaluators on the real backend.
    models: Vec<(CpuEvaluator, Arc<dyn Evaluator>)>,
    /// Batches evaluated and requests in them (for the progress line and the tests).
    batches: u64,
    requests: u64,
}

/// The lockstep batcher (see the module docs): the backend of every planner in a batched run.
pub struct Lockstep {
    backend: Backend,
    state: Mutex<State>,
    wake: Condvar,
}

impl std::fmt::Debug for Lockstep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lockstep")
            .field("backend", &self.backend.name())
            .finish()
    }
}

impl Lockstep {
    /// A batcher over `backend` (the evaluator that does the work).
    pub fn new(backend: Backend) -> Arc<Self> {
        Arc::new(Self {
            backend,
            state: Mutex::new(State::default()),
            wake: Condvar::new(),
        })
    }

    /// The backend doing the work.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    /// (batches evaluated, requests evaluated) so far.
    pub fn counts(&self) -> (u64, u64) {
        let s = self.lock();
        (s.batches, s.requests)
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The client evaluator of `model` (the planner's `Box<dyn Evaluator>`).
    pub fn client(self: &Arc<Self>, model: CpuEvaluator) -> Result<Client, BackendError> {
        let mut s = self.lock();
        let index = match s.models.iter().position(|(m, _)| *m == model) {
            Some(i) => i,
            None => {
                let ev: Arc<dyn Evaluator> = Arc::from(self.backend.evaluator(model.clone())?);
                s.models.push((model, ev));
                s.models.len() - 1
            }
        };
        let name = s.models[index].1.name().to_string();
        Ok(Client {
            batcher: self.clone(),
            model: index,
            name,
        })
    }

    /// An episode starts: call before building its planner, from the thread that runs it
    /// (which then evaluates through the planner, and calls [`Lockstep::leave`] when the
    /// episode ends). [`crate::experiment::runner::run_jobs`] does this itself; callers that run episodes on their own
    /// threads do it by hand.
    pub fn enter(&self) {
        self.lock().active += 1;
    }

    /// An episode ended (see [`Lockstep::enter`]).
    pub fn leave(&self) {
        let mut s = self.lock();
        s.active -= 1;
        if s.active > 0 && s.waiting == s.active {
            self.flush(&mut s);
        }
    }

    /// Evaluates every pending ticket, grouped by model, in ticket order.
    fn flush(&self, s: &mut State) {
        let tickets = std::mem::take(&mut s.pending);
        let mut models: Vec<usize> = tickets.iter().map(|t| t.model).collect();
        models.sort_unstable();
        models.dedup();
        for m in models {
            let group: Vec<&Ticket> = tickets.iter().filter(|t| t.model == m).collect();
            let requests: Vec<Request<'_>> = group
                .iter()
                .flat_map(|t| {
                    t.requests.iter().map(|o| Request {
                        snapshot: &o.snapshot,
                        mode: o.mode,
                        controls: &o.controls,
                        key: o.key,
                        cvar: o.cvar,
                        entropy: o.entropy,
                    })
                })
                .collect();
            let mut out = Vec::with_capacity(requests.len());
            s.models[m].1.evaluate(&requests, &mut out);
            s.batches += 1;
            s.requests += requests.len() as u64;
            let mut rest = out.into_iter();
            for t in &group {
                let mine: Vec<Evaluation> = rest.by_ref().take(t.requests.len()).collect();
                s.done.push((t.id, mine));
            }
        }
        s.waiting = 0;
        self.wake.notify_all();
    }

    fn evaluate(&self, model: usize, requests: &[Request<'_>], out: &mut Vec<Evaluation>) {
        // Requests of one call usually share one snapshot: copy it once.
        let mut snapshots: Vec<(*const Snapshot, Arc<Snapshot>)> = Vec::new();
        let owned: Vec<Owned> = requests
            .iter()
            .map(|r| {
                let ptr = r.snapshot as *const Snapshot;
                let snapshot = match snapshots.iter().find(|(p, _)| *p == ptr) {
                    Some((_, a)) => a.clone(),
                    None => {
                        let a = Arc::new(r.snapshot.clone());
                        snapshots.push((ptr, a.clone()));
                        a
                    }
                };
                Owned {
                    snapshot,
                    mode: r.mode,
                    controls: r.controls.to_vec(),
                    key: r.key,
                    cvar: r.cvar,
                    entropy: r.entropy,
                }
            })
            .collect();
        let mut s = self.lock();
        let id = s.next_ticket;
        s.next_ticket += 1;
        s.pending.push(Ticket {
            id,
            model,
            requests: owned,
        });
        s.waiting += 1;
        if s.waiting >= s.active {
            self.flush(&mut s);
        }
        loop {
            if let Some(i) = s.done.iter().position(|(t, _)| *t == id) {
                *out = s.done.swap_remove(i).1;
                return;
            }
            s = self.wake.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }
}

/// A planner's evaluator in a batched run: hands its requests to the [`Lockstep`] batcher.
pub struct Client {
    batcher: Arc<Lockstep>,
    model: usize,
    name: String,
}

impl Evaluator for Client {
    fn name(&self) -> &str {
        &self.name
    }

    fn evaluate(&self, requests: &[Request<'_>], out: &mut Vec<Evaluation>) {
        self.batcher.evaluate(self.model, requests, out);
    }
}
