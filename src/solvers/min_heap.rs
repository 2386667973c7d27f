//! A 4-ary min-heap for the greedy solver's queue of edge activation costs.
//!
//! The queue holds an entry per push (fresh costs are pushed, stale ones skipped when
//! popped), several per edge on a large drawing, and popping it was a fifth of the
//! cross_field stage's time with `std::collections::BinaryHeap`. Four children per node
//! halve the levels a pop walks down and keep the children in one cache line. Entries are
//! totally ordered and equal entries are identical, so every min-heap pops the same
//! sequence: the greedy order (and the bits of its result) do not depend on the heap.

/// Children per node.
const ARITY: usize = 4;

/// A min-heap: [`Self::pop`] returns the smallest entry.
#[derive(Debug, Clone, Default)]
pub struct MinHeap<T> {
    data: Vec<T>,
}

impl<T: Ord + Copy> MinHeap<T> {
    pub fn new() -> Self {
        MinHeap { data: Vec::new() }
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The smallest entry.
    pub fn peek(&self) -> Option<&T> {
        self.data.first()
    }

    pub fn push(&mut self, x: T) {
        let mut i = self.data.len();
        self.data.push(x);
        while i > 0 {
            let parent = (i - 1) / ARITY;
            if x < self.data[parent] {
                self.data[i] = self.data[parent];
                i = parent;
            } else {
                break;
            }
        }
        self.data[i] = x;
    }

    /// Removes and returns the smallest entry: the last entry takes the root's place and
    /// sinks below every smaller child.
    pub fn pop(&mut self) -> Option<T> {
        let last = self.data.pop()?;
        let Some(&top) = self.data.first() else {
            return Some(last);
        };
        let n = self.data.len();
        let mut i = 0;
        loop {
            let first = ARITY * i + 1;
            if first >= n {
                break;
            }
            let mut smallest = first;
            for c in first + 1..(first + ARITY).min(n) {
                if self.data[c] < self.data[smallest] {
                    smallest = c;
                }
            }
            if self.data[smallest] < last {
                self.data[i] = self.data[smallest];
                i = smallest;
            } else {
                break;
            }
        }
        self.data[i] = last;
        Some(top)
    }
}

#[cfg(test)]
mod tests {
    use super::MinHeap;
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    #[test]
    fn pops_the_same_sequence_as_the_standard_heap() {
        // Pushes and pops interleaved, with repeated keys, as the greedy solver does.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (mut ours, mut std_heap) = (MinHeap::new(), BinaryHeap::new());
        let mut popped = 0;
        for step in 0..200_000 {
            let r = next();
            if r % 3 == 0 && !ours.is_empty() {
                let a = ours.pop();
                let b = std_heap.pop().map(|Reverse(x)| x);
                assert_eq!(a, b, "pop {step}");
                popped += 1;
            } else {
                let entry = (r % 1000, (r >> 32) as u32 % 64);
                ours.push(entry);
                std_heap.push(Reverse(entry));
            }
            assert_eq!(ours.len(), std_heap.len());
            assert_eq!(ours.peek(), std_heap.peek().map(|Reverse(x)| x));
        }
        while let Some(a) = ours.pop() {
            assert_eq!(Some(a), std_heap.pop().map(|Reverse(x)| x));
            popped += 1;
        }
        assert!(std_heap.is_empty() && popped > 60_000);
    }
}
