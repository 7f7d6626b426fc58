"""Flatten a contact sheet onto white and save it as an optimised RGB PNG (a third of the
size of the transparent RGBA sheet `render` writes), for pictures kept in docs/.

    python tools/flatten_png.py SHEET.png OUT.png
"""

import sys

from PIL import Image  # Pillow comes with matplotlib, a dependency


def flatten(source, destination):
    image = Image.open(source).convert("RGBA")
    white = Image.new("RGBA", image.size, (255, 255, 255, 255))
    Image.alpha_composite(white, image).convert("RGB").save(destination, optimize=True)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    flatten(sys.argv[1], sys.argv[2])
