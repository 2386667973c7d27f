"""Runs bendfield on a sketch and its mask (PNG files read with matplotlib or imageio,
whichever is installed) and plots the normals (n * 0.5 + 0.5 as RGB) with matplotlib.

    python run_sketch.py SKETCH.png MASK.png [OUT.png]
"""

import sys

import numpy as np

import bendfield


def read_png(path):
    try:
        import imageio.v3 as iio

        a = iio.imread(path)
    except ImportError:
        import matplotlib.image as mpimg

        a = mpimg.imread(path)  # float32 in [0, 1] for PNGs
    a = np.asarray(a)
    if a.ndim == 3 and a.shape[2] == 4:
        a = a[:, :, :3]
    return a.astype(np.float32) if a.dtype != np.uint8 else a


def main():
    sketch, mask = read_png(sys.argv[1]), read_png(sys.argv[2])
    r = bendfield.run(sketch, mask)
    print(f"{r.record['masked_pixels']} masked pixels, {len(r.singularities)} singularities")
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    rgb = np.nan_to_num(r.normals * 0.5 + 0.5, nan=1.0)
    plt.imshow(rgb)
    plt.axis("off")
    if len(sys.argv) > 3:
        plt.savefig(sys.argv[3], bbox_inches="tight")
    else:
        plt.show()


if __name__ == "__main__":
    main()
