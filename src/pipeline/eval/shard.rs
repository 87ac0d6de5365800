//! One of `n` disjoint parts of a test set (`ragdrive eval --shard i/n`), for evaluating on
//! several machines and merging the parts ([`super::merge`]).
//!
//! The rule: clip `id` belongs to shard `fnv1a64(id) mod n`, the 64-bit FNV-1a hash of the
//! id's UTF-8 bytes (`ragdrive_core::fnv`); shards count from 0, as a Slurm array
//! `--array=0-(n-1)` numbers its tasks. A clip's shard depends on its id and `n` only: not
//! on the manifest's line order, nor on its other clips, so adding clips to a manifest
//! moves none of the others to another shard. Shards hold about `1/n` of the clips each
//! (a small shard may hold none).

use std::fmt;
use std::str::FromStr;

use anyhow::{bail, Context};
use ragdrive_core::fnv::fnv1a64;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Shard `index` of `count` (`index < count`); written `index/count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    index: usize,
    count: usize,
}

impl Shard {
    pub fn new(index: usize, count: usize) -> anyhow::Result<Self> {
        if count == 0 {
            bail!("a test set splits into at least 1 shard, not 0");
        }
        if index >= count {
            bail!("shard {index}/{count} does not exist: shards count from 0, so the last of {count} is {}", count - 1);
        }
        Ok(Self { index, count })
    }

    pub fn index(&self) -> usize {
        self.index
    }

    pub fn count(&self) -> usize {
        self.count
    }

    /// The shard of `count` that clip `id` belongs to (see the module doc).
    pub fn of(id: &str, count: usize) -> Self {
        let index = (fnv1a64(id.as_bytes()) % count as u64) as usize;
        Self { index, count }
    }

    /// Whether clip `id` belongs to this shard.
    pub fn holds(&self, id: &str) -> bool {
        Self::of(id, self.count) == *self
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> anyhow::Result<Self> {
        let expected = || format!("expected I/N (shard I of N, counting from 0, e.g. 0/4), got {s:?}");
        let (index, count) = s.split_once('/').with_context(expected)?;
        let number = |part: &str| part.trim().parse::<usize>().with_context(expected);
        Self::new(number(index)?, number(count)?)
    }
}

/// As its `I/N` text (how `run.json` records it).
impl Serialize for Shard {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Shard {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(|e: anyhow::Error| serde::de::Error::custom(format!("{e:#}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_validates() {
        assert_eq!("2/4".parse::<Shard>().unwrap(), Shard::new(2, 4).unwrap());
        assert_eq!("0/1".parse::<Shard>().unwrap().to_string(), "0/1");
        let err = |s: &str| format!("{:#}", s.parse::<Shard>().unwrap_err());
        assert!(err("4/4").contains("shards count from 0, so the last of 4 is 3"), "{}", err("4/4"));
        assert!(err("0/0").contains("at least 1 shard"), "{}", err("0/0"));
        for bad in ["3", "a/4", "1/b", "-1/4", ""] {
            assert!(err(bad).contains("expected I/N"), "{bad}: {}", err(bad));
        }
    }

    #[test]
    fn a_clip_belongs_to_one_shard_by_its_id_alone() {
        // fnv1a64("suburb-9001-00000") mod 3 (see the module doc).
        assert_eq!(Shard::of("suburb-9001-00000", 3), Shard::new(1, 3).unwrap());
        let ids: Vec<String> = (0..200).map(|i| format!("clip-{i}")).collect();
        for id in &ids {
            let holders: Vec<usize> = (0..5).filter(|&i| Shard::new(i, 5).unwrap().holds(id)).collect();
            assert_eq!(holders, [Shard::of(id, 5).index()]);
        }
        // Every shard gets some of 200 clips.
        for i in 0..5 {
            assert!(ids.iter().any(|id| Shard::new(i, 5).unwrap().holds(id)));
        }
        assert!(ids.iter().all(|id| Shard::new(0, 1).unwrap().holds(id)));
    }

    #[test]
    fn stored_as_its_text() {
        let shard = Shard::new(1, 3).unwrap();
        assert_eq!(serde_json::to_string(&shard).unwrap(), "\"1/3\"");
        assert_eq!(serde_json::from_str::<Shard>("\"1/3\"").unwrap(), shard);
        assert!(serde_json::from_str::<Shard>("\"3/3\"").is_err());
    }
}
