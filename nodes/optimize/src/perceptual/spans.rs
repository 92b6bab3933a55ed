//! Columns per row of a plane as sorted, disjoint spans, and the span arithmetic the passes share.

use std::ops::Range;

/// Per row of a plane, the columns to compute.
#[derive(Clone, PartialEq)]
pub(super) struct RowSpans {
    pub(super) spans: Vec<Range<usize>>,
    pub(super) index: Vec<(u32, u32)>,
}

impl RowSpans {
    pub(super) fn empty() -> Self {
        Self { spans: Vec::new(), index: Vec::new() }
    }

    pub(super) fn row(&self, y: usize) -> &[Range<usize>] {
        match self.index.get(y) {
            Some(&(a, b)) => &self.spans[a as usize..b as usize],
            None => &[],
        }
    }
}

/// Sorted spans merged where they overlap or touch, in place: the number of merged spans, at the front.
pub(super) fn merge_spans(spans: &mut [Range<usize>]) -> usize {
    let mut k = 0;
    for i in 0..spans.len() {
        if k > 0 && spans[i].start <= spans[k - 1].end {
            spans[k - 1].end = spans[k - 1].end.max(spans[i].end);
        } else {
            spans[k] = spans[i].clone();
            k += 1;
        }
    }
    k
}

/// `spans` (in order, disjoint) in pieces, each with whether it lies in `within` (in order, disjoint).
pub(super) fn split_spans(spans: &[Range<usize>], within: &[Range<usize>], mut f: impl FnMut(Range<usize>, bool)) {
    let mut k = 0;
    for s in spans {
        let mut x = s.start;
        while x < s.end {
            while within.get(k).is_some_and(|o| o.end <= x) {
                k += 1;
            }
            let (piece, inside) = match within.get(k) {
                Some(o) if o.start <= x => (x..o.end.min(s.end), true),
                Some(o) => (x..o.start.min(s.end), false),
                None => (x..s.end, false),
            };
            x = piece.end;
            f(piece, inside);
        }
    }
}

/// The columns `0..width` outside `spans` (in order, disjoint), in runs.
pub(super) fn gaps(spans: &[Range<usize>], width: usize, mut f: impl FnMut(Range<usize>)) {
    let mut x = 0;
    for s in spans {
        if s.start > x {
            f(x..s.start);
        }
        x = x.max(s.end);
    }
    if x < width {
        f(x..width);
    }
}
