//! `--shard K/N`: the K-th of N deterministic shares of a batch's captures, so that N
//! machines (a Slurm job array, a Kubernetes Indexed Job, GNU parallel) split a batch with
//! no coordinator: each computes the same sorted capture list and keeps its own share.
//!
//! The rule: with the captures sorted by their key (the path relative to the batch root,
//! [`super::discover`]), the capture at 0-based position `i` belongs to share `i mod N + 1`.
//! Round robin rather than contiguous blocks, because neighbouring captures (one subject's
//! takes, one day's recordings) tend to be alike in length: dealing them out keeps the shares'
//! work even. `K` is 1-based (`1 ≤ K ≤ N`, "the first of three" is `1/3`): Slurm arrays
//! declared `--array=1-N` pass `SLURM_ARRAY_TASK_ID` as it is; Kubernetes'
//! `JOB_COMPLETION_INDEX` is 0-based, so its manifest passes `$((JOB_COMPLETION_INDEX + 1))`
//! (`scripts/`).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// One of N shares, `k` in `1..=n`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Shard {
    /// Which share, 1-based.
    pub k: usize,
    /// How many shares.
    pub n: usize,
}

/// A malformed `K/N`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--shard {text:?}: {why} (expected K/N with 1 ≤ K ≤ N, e.g. 2/5)")]
pub struct ShardParseError {
    text: String,
    why: &'static str,
}

impl Shard {
    /// The share `k` of `n`; `None` unless `1 ≤ k ≤ n`.
    pub fn new(k: usize, n: usize) -> Option<Shard> {
        (k >= 1 && k <= n).then_some(Shard { k, n })
    }

    /// Whether the item at 0-based position `i` of the sorted list is in this share.
    pub fn owns(&self, i: usize) -> bool {
        i % self.n == self.k - 1
    }

    /// This share of `items` (already in the canonical order), order kept.
    pub fn select<T: Clone>(&self, items: &[T]) -> Vec<T> {
        items
            .iter()
            .enumerate()
            .filter(|(i, _)| self.owns(*i))
            .map(|(_, t)| t.clone())
            .collect()
    }

    /// How many of `total` items this share holds.
    pub fn len_of(&self, total: usize) -> usize {
        (0..total).filter(|&i| self.owns(i)).count()
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl FromStr for Shard {
    type Err = ShardParseError;
    fn from_str(s: &str) -> Result<Shard, ShardParseError> {
        let err = |why| ShardParseError {
            text: s.to_string(),
            why,
        };
        let (k, n) = s.trim().split_once('/').ok_or_else(|| err("no '/'"))?;
        let k: usize = k.trim().parse().map_err(|_| err("K is not a number"))?;
        let n: usize = n.trim().parse().map_err(|_| err("N is not a number"))?;
        if n == 0 {
            return Err(err("N must be at least 1"));
        }
        if k == 0 {
            return Err(err("K is 1-based: the first share is 1"));
        }
        Shard::new(k, n).ok_or_else(|| err("K must not exceed N"))
    }
}

impl Serialize for Shard {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Shard {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Shard, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        assert_eq!("2/5".parse::<Shard>().unwrap(), Shard { k: 2, n: 5 });
        assert_eq!("1/1".parse::<Shard>().unwrap().to_string(), "1/1");
        for bad in ["0/3", "4/3", "1/0", "3", "a/b", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn round_robin() {
        let items: Vec<u32> = (0..7).collect();
        assert_eq!(Shard { k: 1, n: 3 }.select(&items), vec![0, 3, 6]);
        assert_eq!(Shard { k: 3, n: 3 }.select(&items), vec![2, 5]);
        assert_eq!(Shard { k: 2, n: 3 }.len_of(7), 2);
    }
}
