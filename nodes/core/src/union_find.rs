//! The one union-find: disjoint sets of `0..n` with path halving, whose representative is always
//! the smallest index of its set (so the result never depends on the order of unions). Used to
//! merge regions across deleted curves (thresholding), to find the optimizer's components and
//! to gather surface patches (line extraction).

/// Disjoint sets over `0..n`.
#[derive(Clone, Debug)]
pub struct UnionFind(Vec<u32>);

impl UnionFind {
    /// `n` singleton sets.
    pub fn new(n: usize) -> Self {
        Self((0..n as u32).collect())
    }

    /// The representative (smallest index) of `a`'s set.
    pub fn find(&mut self, mut a: u32) -> u32 {
        while self.0[a as usize] != a {
            self.0[a as usize] = self.0[self.0[a as usize] as usize];
            a = self.0[a as usize];
        }
        a
    }

    /// Merges the sets of `a` and `b`.
    pub fn union(&mut self, a: u32, b: u32) {
        let (a, b) = (self.find(a), self.find(b));
        let (lo, hi) = (a.min(b), a.max(b));
        self.0[hi as usize] = lo;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_smallest_index_represents_its_set() {
        let mut sets = UnionFind::new(6);
        sets.union(4, 2);
        sets.union(5, 4);
        sets.union(3, 1);
        assert_eq!([0, 1, 2, 3, 4, 5].map(|i| sets.find(i)), [0, 1, 2, 1, 2, 2]);
        sets.union(5, 3);
        assert_eq!([0, 1, 2, 3, 4, 5].map(|i| sets.find(i)), [0, 1, 1, 1, 1, 1]);
    }
}
