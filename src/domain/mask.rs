//! A binary object mask over the image grid.

/// Which pixels belong to the object. Row-major, row 0 at the top, pixel = [col, row].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub inside: Vec<bool>,
}

impl Mask {
    /// # Panics
    /// If `inside.len() != width * height` (a programming error, not an input error).
    pub fn new(width: usize, height: usize, inside: Vec<bool>) -> Self {
        assert_eq!(inside.len(), width * height, "mask buffer size");
        Mask {
            width,
            height,
            inside,
        }
    }

    /// A mask with every pixel inside.
    pub fn full(width: usize, height: usize) -> Self {
        Mask::new(width, height, vec![true; width * height])
    }

    /// Builds a mask from an ASCII picture: `#` inside, anything else outside; the first
    /// line is the top row. Handy in tests.
    pub fn from_ascii(picture: &str) -> Self {
        let rows: Vec<&str> = picture
            .lines()
            .map(str::trim_end)
            .filter(|l| !l.is_empty())
            .collect();
        let width = rows.iter().map(|r| r.len()).max().unwrap_or(0);
        let mut inside = vec![false; width * rows.len()];
        for (r, line) in rows.iter().enumerate() {
            for (c, ch) in line.chars().enumerate() {
                inside[r * width + c] = ch == '#';
            }
        }
        Mask::new(width, rows.len(), inside)
    }

    #[inline]
    pub fn get(&self, col: usize, row: usize) -> bool {
        self.inside[row * self.width + col]
    }

    pub fn count(&self) -> usize {
        self.inside.iter().filter(|&&b| b).count()
    }
}

/// The 4-neighbours of pixel `p` (row-major index) on a `width` x `height` grid, in the
/// fixed order right, left, below, above, so that breadth-first walks are deterministic.
pub fn grid_neighbours(p: usize, width: usize, height: usize) -> impl Iterator<Item = usize> {
    let (c, r) = (p % width, p / width);
    [
        (c + 1 < width).then(|| p + 1),
        (c > 0).then(|| p - 1),
        (r + 1 < height).then(|| p + width),
        (r > 0).then(|| p - width),
    ]
    .into_iter()
    .flatten()
}
