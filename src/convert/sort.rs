//! Sorting a chunk's records by (Morton code, record bytes), in buffers a
//! worker keeps from chunk to chunk.
//!
//! The sort keys (which then carry the node lists, [`super::index`]) live
//! in a [`Workspace`] a worker keeps from chunk to chunk, so they are not
//! faulted in again for every chunk; the radix sort's second half and the
//! sorted records are allocated a chunk, as before, so that a worker never
//! holds more than the gather needs (the records twice and 16 bytes a point).

use super::index::PointSet;
use crate::dataset::Grid;

/// Bits a radix pass sorts: 2048 counters (16 KiB) stay in L1.
const RADIX_BITS: u32 = 11;

/// Below this many keys a comparison sort is quicker than radix passes.
const RADIX_MIN: usize = 256;

/// One worker's sort keys.
#[derive(Default)]
pub struct Workspace {
    /// (Morton code, index) per point; sorted by [`sort_set`].
    pub(super) keys: Vec<(u64, u32)>,
}

/// Sorts `set`'s records by (Morton code, record bytes), leaving the sorted
/// codes in `work.keys` (the index half is then free for the caller).
pub(super) fn sort_set(set: &mut PointSet, grid: &Grid, work: &mut Workspace) {
    let keys = &mut work.keys;
    keys.clear();
    keys.extend((0..set.len()).map(|i| (grid.morton(set.rel(i)), i as u32)));
    radix_sort_by_code(keys);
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
    // Gathered into a new buffer: the writes stream, and the reads do not
    // wait on each other (moving records in place, cycle by cycle, chains
    // one cache miss to the next and took twice as long).
    let mut sorted = vec![0u8; set.records.len()];
    gather_records(&set.records, set.record_len, keys, &mut sorted);
    set.records = sorted;
}

/// Copies record `k.1` of `records` to slot `j` of `sorted` for every `keys[j] = k`.
fn gather_records(records: &[u8], len: usize, keys: &[(u64, u32)], sorted: &mut [u8]) {
    // A copy of a length known at compile time is a few moves; one of a
    // run-time length is a memcpy call, and was a fifth of the indexing.
    fn fixed<const N: usize>(records: &[u8], keys: &[(u64, u32)], sorted: &mut [u8]) {
        for (out, &(_, i)) in sorted.chunks_exact_mut(N).zip(keys) {
            let at = i as usize * N;
            out.copy_from_slice(&records[at..at + N]);
        }
    }
    macro_rules! by_length {
        ($($n:literal)*) => {
            match len {
                $($n => fixed::<$n>(records, keys, sorted),)*
                _ => {
                    for (out, &(_, i)) in sorted.chunks_exact_mut(len).zip(keys) {
                        out.copy_from_slice(&records[i as usize * len..(i as usize + 1) * len]);
                    }
                }
            }
        };
    }
    // Every length of the LAS point formats' records, and what attribute choices leave of them.
    by_length!(12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31 32 33 34 35 36 37 38 39 40 41 42 43 44 45 46 47 48 52 56 60 64 67 68);
}

/// Sorts `keys` by their code, stably (ties keep their order), in LSD radix
/// passes over only the bits that differ between codes: a chunk's codes
/// share the chunk's prefix, so a 1M-point chunk takes about five passes
/// where a comparison sort took twenty compares a point.
fn radix_sort_by_code(keys: &mut Vec<(u64, u32)>) {
    let Some(&(first, _)) = keys.first() else { return };
    if keys.len() < RADIX_MIN {
        keys.sort_by_key(|k| k.0);
        return;
    }
    let varying = keys.iter().fold(0u64, |acc, k| acc | (k.0 ^ first));
    let bits = 64 - varying.leading_zeros();
    // Freed on return: it would otherwise sit beside the records during the gather.
    let mut tmp = vec![(0u64, 0u32); keys.len()];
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
        std::mem::swap(keys, &mut tmp);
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
            let keys: Vec<(u64, u32)> =
                (0..n).map(|i| (0xabc << 40 | (rng.next_u64() % 5000) << 7, i as u32)).collect();
            let mut want = keys.clone();
            want.sort_by_key(|k| k.0);
            let mut got = keys;
            radix_sort_by_code(&mut got);
            assert_eq!(got, want, "{n} keys");
        }
    }
}
