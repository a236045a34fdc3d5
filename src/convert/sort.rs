//! Sorting a chunk's records by (Morton code, record bytes), in buffers a
//! worker keeps from chunk to chunk.
//!
//! Each worker indexes a dozen or more chunks of up to a million points. With
//! buffers allocated for each chunk (and handed back to the OS between
//! chunks, which keeps the allocator from fragmenting) every one was faulted
//! in page by page again, which cost more than the sort itself; so the sort
//! keys, the radix sort's second half and the record buffer live in a
//! [`Workspace`] for the worker's lifetime, and the records are permuted in
//! place rather than gathered into a second copy. That is less than a chunk
//! took before (records once and 32 bytes a point, where the gather held the
//! records twice), within what the memory plan gives a worker ([`super::budget`]).

use super::index::PointSet;
use crate::dataset::Grid;

/// Bits a radix pass sorts: 2048 counters (16 KiB) stay in L1.
const RADIX_BITS: u32 = 11;

/// Below this many keys a comparison sort is quicker than radix passes.
const RADIX_MIN: usize = 256;

/// One worker's sort buffers.
#[derive(Default)]
pub struct Workspace {
    /// (Morton code, index) per point; sorted by [`sort_set`].
    pub(super) keys: Vec<(u64, u32)>,
    /// The radix sort's other half.
    tmp: Vec<(u64, u32)>,
    /// The record buffer of the last point set, for the next ([`Workspace::records`]).
    next: Vec<u8>,
}

impl Workspace {
    /// An empty buffer for the next point set's records, with the capacity an earlier one had.
    pub fn records(&mut self) -> Vec<u8> {
        let mut v = std::mem::take(&mut self.next);
        v.clear();
        v
    }

    /// Takes back a point set's records once indexed.
    pub(super) fn give_back(&mut self, records: Vec<u8>) {
        if records.capacity() > self.next.capacity() {
            self.next = records;
        }
    }
}

/// Sorts `set`'s records by (Morton code, record bytes), leaving the sorted
/// codes in `work.keys` (the index half is then free for the caller).
pub(super) fn sort_set(set: &mut PointSet, grid: &Grid, work: &mut Workspace) {
    let keys = &mut work.keys;
    keys.clear();
    keys.extend((0..set.len()).map(|i| (grid.morton(set.rel(i)), i as u32)));
    radix_sort_by_code(keys, &mut work.tmp);
    // Break ties by the records themselves, so the order never depends on the input order.
    let mut start = 0;
    while start < keys.len() {
        let code = keys[start].0;
        let end = start + 1 + keys[start + 1..].iter().take_while(|k| k.0 == code).count();
        if end - start > 1 {
            keys[start..end].sort_unstable_by(|a, b| set.record(a.1 as usize).cmp(set.record(b.1 as usize)));
        }
        start = end;
    }
    permute_in_place(&mut set.records, set.record_len, keys);
}

/// Moves record `keys[j].1` to slot `j` for every `j`, cycle by cycle, so
/// that sorting needs no second copy of the records; marks the index half
/// of `keys` as it goes (the caller overwrites it).
fn permute_in_place(records: &mut [u8], len: usize, keys: &mut [(u64, u32)]) {
    const DONE: u32 = u32::MAX;
    let mut held = vec![0u8; len];
    for start in 0..keys.len() {
        if keys[start].1 == DONE || keys[start].1 as usize == start {
            keys[start].1 = DONE;
            continue;
        }
        held.copy_from_slice(&records[start * len..(start + 1) * len]);
        let mut to = start;
        loop {
            let from = keys[to].1 as usize;
            keys[to].1 = DONE;
            if from == start {
                records[to * len..(to + 1) * len].copy_from_slice(&held);
                break;
            }
            records.copy_within(from * len..(from + 1) * len, to * len);
            to = from;
        }
    }
}

/// Sorts `keys` by their code, stably (ties keep their order), in LSD radix
/// passes over only the bits that differ between codes: a chunk's codes
/// share the chunk's prefix, so a 1M-point chunk takes about five passes
/// where a comparison sort took twenty compares a point.
fn radix_sort_by_code(keys: &mut Vec<(u64, u32)>, tmp: &mut Vec<(u64, u32)>) {
    let Some(&(first, _)) = keys.first() else { return };
    if keys.len() < RADIX_MIN {
        keys.sort_by_key(|k| k.0);
        return;
    }
    let varying = keys.iter().fold(0u64, |acc, k| acc | (k.0 ^ first));
    let bits = 64 - varying.leading_zeros();
    tmp.clear();
    tmp.resize(keys.len(), (0, 0));
    let mut counts = vec![0usize; 1 << RADIX_BITS];
    let mut shift = 0;
    while shift < bits {
        let digit = |k: &(u64, u32)| (k.0 >> shift) as usize & ((1 << RADIX_BITS) - 1);
        counts.fill(0);
        for k in keys.iter() {
            counts[digit(k)] += 1;
        }
        let mut at = 0;
        for c in counts.iter_mut() {
            let n = *c;
            *c = at;
            at += n;
        }
        for k in keys.iter() {
            let d = digit(k);
            tmp[counts[d]] = *k;
            counts[d] += 1;
        }
        std::mem::swap(keys, tmp);
        shift += RADIX_BITS;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splitmix::SplitMix64;

    #[test]
    fn radix_sort_matches_a_stable_comparison_sort() {
        let mut rng = SplitMix64::new(3);
        for n in [0, 1, 5, 255, 256, 10_000] {
            // Codes with a shared prefix (as in a chunk) and many ties.
            let keys: Vec<(u64, u32)> = (0..n).map(|i| (0xabc << 40 | rng.next_u64() % 5000 << 7, i as u32)).collect();
            let mut want = keys.clone();
            want.sort_by_key(|k| k.0);
            let (mut got, mut tmp) = (keys, Vec::new());
            radix_sort_by_code(&mut got, &mut tmp);
            assert_eq!(got, want, "{n} keys");
        }
    }

    #[test]
    fn permuting_in_place_gathers_the_records_in_key_order() {
        let mut rng = SplitMix64::new(9);
        let n = 1000;
        let mut order: Vec<u32> = (0..n).collect();
        for i in (1..n as usize).rev() {
            order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        // 3-byte records holding their own index.
        let mut records: Vec<u8> = (0..n).flat_map(|i| [i as u8, (i >> 8) as u8, 7]).collect();
        let want: Vec<u8> = order.iter().flat_map(|&i| [i as u8, (i >> 8) as u8, 7]).collect();
        let mut keys: Vec<(u64, u32)> = order.iter().map(|&i| (0, i)).collect();
        permute_in_place(&mut records, 3, &mut keys);
        assert_eq!(records, want);
    }
}
