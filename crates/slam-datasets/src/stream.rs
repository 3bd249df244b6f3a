//! Turning a file's records into a time-ordered [`SensorEvent`] stream.
//!
//! Some logs are written slightly out of time order (the Intel CARMEN log steps back in time
//! 631 times among its FLASER messages, by up to 0.9 s, because messages from two processes were
//! logged as they arrived). [`Reordered`] repairs that while streaming: it holds events in a
//! buffer until the newest time read is at least `window` past them, then releases them in
//! `(time, line)` order, the order a stable sort of the whole file by time gives. An event that
//! arrives after a later one was already released (more than `window` late) is an error
//! ([`DatasetError::OutOfOrder`]) naming its line; the stream goes on after it.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

use slam_core::{SensorEvent, TimeDelta, Timestamp};

use crate::error::DatasetError;

/// The default reordering window: twice the Intel log's worst step back.
pub const DEFAULT_REORDER_WINDOW: TimeDelta = TimeDelta::from_nanos(2_000_000_000);

struct Pending {
    t: Timestamp,
    seq: u64,
    line: usize,
    event: SensorEvent,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        (self.t, self.seq) == (other.t, other.seq)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    fn cmp(&self, other: &Self) -> Ordering {
        (self.t, self.seq).cmp(&(other.t, other.seq))
    }
}

/// A stream of `(line, event)` records released in time order within a bounded window (see
/// the module documentation).
pub struct Reordered<I> {
    inner: I,
    file: String,
    window: TimeDelta,
    heap: BinaryHeap<Reverse<Pending>>,
    seq: u64,
    newest: Option<Timestamp>,
    released: Option<Timestamp>,
    done: bool,
}

impl<I> Reordered<I>
where
    I: Iterator<Item = Result<(usize, SensorEvent), DatasetError>>,
{
    /// Wraps `inner` (records of `file`, for errors), holding events up to `window`.
    pub fn new(inner: I, file: impl Into<String>, window: TimeDelta) -> Self {
        Self {
            inner,
            file: file.into(),
            window,
            heap: BinaryHeap::new(),
            seq: 0,
            newest: None,
            released: None,
            done: false,
        }
    }

    fn pop_ready(&mut self, all: bool) -> Option<SensorEvent> {
        let Reverse(first) = self.heap.peek()?;
        let ready = all
            || self.newest.is_some_and(|newest| {
                newest.checked_since(first.t).is_none_or(|lag| lag >= self.window)
            });
        if !ready {
            return None;
        }
        let Reverse(p) = self.heap.pop()?;
        self.released = Some(p.t);
        Some(p.event)
    }
}

impl<I> Iterator for Reordered<I>
where
    I: Iterator<Item = Result<(usize, SensorEvent), DatasetError>>,
{
    type Item = Result<SensorEvent, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(event) = self.pop_ready(self.done) {
                return Some(Ok(event));
            }
            if self.done {
                return None;
            }
            match self.inner.next() {
                None => self.done = true,
                Some(Err(e)) => return Some(Err(e)),
                Some(Ok((line, event))) => {
                    let t = event.time();
                    if let Some(released) = self.released
                        && t < released
                    {
                        return Some(Err(DatasetError::OutOfOrder {
                            file: self.file.clone(),
                            line,
                            got: t,
                            released,
                            window: self.window,
                        }));
                    }
                    self.newest = Some(self.newest.map_or(t, |n| n.max(t)));
                    self.heap.push(Reverse(Pending { t, seq: self.seq, line, event }));
                    self.seq += 1;
                }
            }
        }
    }
}

/// Sorts `(line, event)` records by `(time, position)`: the in-memory counterpart of
/// [`Reordered`] (the same order whenever no record is more than the window late).
pub fn sort_events(mut records: Vec<(usize, SensorEvent)>) -> Vec<SensorEvent> {
    // A stable sort by time keeps the file order among equal times.
    records.sort_by_key(|(_, e)| e.time());
    records.into_iter().map(|(_, e)| e).collect()
}

impl std::fmt::Debug for Pending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Pending(line {}, t {})", self.line, self.t)
    }
}

/// A boxed stream of events, as [`Merged`] takes them.
pub type EventStream<'a> = Box<dyn Iterator<Item = Result<SensorEvent, DatasetError>> + Send + 'a>;

/// Merges streams that are each in time order into one: the earliest head first, ties to the
/// stream listed first (the order a stable sort of the concatenated streams gives). An error of
/// one stream is passed on as soon as it is that stream's head, and that stream goes on.
pub struct Merged<'a> {
    heads: Vec<Option<Result<SensorEvent, DatasetError>>>,
    sources: Vec<EventStream<'a>>,
}

impl<'a> Merged<'a> {
    /// Merges `sources`.
    pub fn new(mut sources: Vec<EventStream<'a>>) -> Self {
        let heads = sources.iter_mut().map(|s| s.next()).collect();
        Self { heads, sources }
    }
}

impl Iterator for Merged<'_> {
    type Item = Result<SensorEvent, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut best: Option<(usize, Option<Timestamp>)> = None;
        for (k, head) in self.heads.iter().enumerate() {
            let t = match head {
                None => continue,
                Some(Err(_)) => None,
                Some(Ok(e)) => Some(e.time()),
            };
            let better = match best {
                None => true,
                Some((_, None)) => false,
                Some((_, Some(b))) => t.is_none_or(|t| t < b),
            };
            if better {
                best = Some((k, t));
            }
        }
        let (k, _) = best?;
        let item = self.heads[k].take();
        self.heads[k] = self.sources[k].next();
        item
    }
}
