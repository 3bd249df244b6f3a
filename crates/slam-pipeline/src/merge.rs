//! Merging several time-ordered sensor streams into one.
//!
//! [`merge_streams`] is a k-way merge by [`SensorEvent::time`]. **Stability**: events of equal
//! time come out in the order of the streams as given (stream 0 first), and within one stream
//! in their own order, so the merged order is a pure function of the inputs. Each input is
//! checked with slam-core's [`TimeOrdered`]: an event that goes back in time within its
//! stream is reported as an error naming the stream and the event's index there, and the merge
//! goes on. A source error is passed on as soon as the merge reaches it.

use slam_core::event::{StreamError, TimeOrdered};
use slam_core::{SensorEvent, Timestamp};

/// An error of one of the merged streams.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("stream {stream}: {source}")]
pub struct MergeError<E: std::error::Error + 'static> {
    /// Which input (0-based, in the order given to [`merge_streams`]).
    pub stream: usize,
    /// The stream's error (its source's own, or an event going back in time).
    #[source]
    pub source: StreamError<E>,
}

/// The merged stream (see the module documentation).
#[derive(Debug)]
pub struct Merged<I, E> {
    streams: Vec<TimeOrdered<I>>,
    heads: Vec<Option<Result<SensorEvent, StreamError<E>>>>,
    done: Vec<bool>,
}

/// Merges `streams` into one time-ordered stream, stable for equal times.
pub fn merge_streams<I, E>(streams: impl IntoIterator<Item = I>) -> Merged<I, E>
where
    I: Iterator<Item = Result<SensorEvent, E>>,
{
    let streams: Vec<_> = streams.into_iter().map(TimeOrdered::new).collect();
    let n = streams.len();
    Merged { streams, heads: (0..n).map(|_| None).collect(), done: vec![false; n] }
}

impl<I, E> Iterator for Merged<I, E>
where
    I: Iterator<Item = Result<SensorEvent, E>>,
    E: std::error::Error + 'static,
{
    type Item = Result<SensorEvent, MergeError<E>>;

    fn next(&mut self) -> Option<Self::Item> {
        // Fill the heads.
        for i in 0..self.streams.len() {
            if self.heads[i].is_none() && !self.done[i] {
                match self.streams[i].next() {
                    Some(item) => self.heads[i] = Some(item),
                    None => self.done[i] = true,
                }
            }
        }
        // An error is passed on first (lowest stream index); else the earliest event, the
        // lowest stream index among equal times.
        let mut best: Option<(usize, Timestamp)> = None;
        for (i, head) in self.heads.iter().enumerate() {
            match head {
                Some(Err(_)) => {
                    best = Some((i, Timestamp::MIN));
                    break;
                }
                Some(Ok(e)) => {
                    let t = e.time();
                    if best.is_none_or(|(_, bt)| t < bt) {
                        best = Some((i, t));
                    }
                }
                None => {}
            }
        }
        let (i, _) = best?;
        let head = self.heads[i].take()?;
        Some(head.map_err(|source| MergeError { stream: i, source }))
    }
}
